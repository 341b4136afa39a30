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

#include <stddef.h>

#include "controllers.h"

/* Fills p[ctrl->np]; returns 0, or -1 with a one-line message in err (p unchanged). */
int gains_load(const char *path, const ctrl_adapter *ctrl, lfjc_real *p, char *err, size_t errlen);

#endif
