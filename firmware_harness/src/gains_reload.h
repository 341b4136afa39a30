/* Live gains reloaded on SIGUSR1 (`lfjc run --gains FILE.toml`, gains.h for the file). */
#ifndef LFJC_FW_GAINS_RELOAD_H
#define LFJC_FW_GAINS_RELOAD_H

#include <pthread.h>

#include "gains.h"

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
