/* Live gains (`lfjc run --gains FILE.toml`): the flat file lfjc/hardware/harness.py writes,
 *
 *     lfjc_fw_gains 1
 *     controller NAME
 *     structure_sha256 HEX      LFJC_<NAME>_STRUCTURE_SHA256 of the law the gains are for
 *     gain NAME VALUE           one line per gain, in lfjc_<name>_param_names order, all of them
 *
 * read at start and again on SIGUSR1; the loop then runs lfjc_<name>_init_p/_step_p with them.
 * Gains for another controller or another structure (the hash, the names, their number or
 * order) are refused, and so are gains that break the config's rules for them (its bounds,
 * C_hat0 <= C_hat_max, c2 = c1^2/4 with critical damping: ctrl_gains_check); p is written
 * only when the whole file is taken. */
#ifndef LFJC_FW_GAINS_H
#define LFJC_FW_GAINS_H

#include <pthread.h>
#include <stddef.h>

#include "controllers.h"

/* Fills p[ctrl->np]; returns 0, or -1 with a one-line message in err (p unchanged). */
int gains_load(const char *path, const ctrl_adapter *ctrl, lfjc_real *p, char *err, size_t errlen);

/* The SIGUSR1 reload, kept out of the loop thread: a loader thread at normal priority
 * (rt_start_helper_thread) waits for the request (rt_wait_reload), reads and checks the
 * file, and hands the gains over through one slot; the loop thread only copies them
 * between two samples (gains_reloader_take), so no file I/O or parsing runs inside the
 * real-time loop. A newer file read before the loop took the last one replaces it. */
typedef struct {
    const char *path;
    const ctrl_adapter *ctrl;
    pthread_t thread;
    int running, stopping;
    int full;                  /* the slot holds gains the loop has not taken yet */
    pthread_mutex_t lock;      /* guards slot and full; the loop only ever trylocks it */
    lfjc_real slot[CTRL_MAX_NP];
    long errors;               /* files refused (the old gains stay); atomic */
    char err[512];             /* the last refusal's message, read after gains_reloader_stop */
} gains_reloader;

/* Installs the SIGUSR1 handler and starts the thread; 0 or -1. */
int gains_reloader_start(gains_reloader *r, const char *path, const ctrl_adapter *ctrl);
/* 1 with p[ctrl->np] filled when new gains are ready, else 0; never blocks. */
int gains_reloader_take(gains_reloader *r, lfjc_real *p);
/* Ends the thread; afterwards r->errors and r->err hold the refusals. */
void gains_reloader_stop(gains_reloader *r);

#endif
