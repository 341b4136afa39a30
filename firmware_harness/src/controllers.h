/* Adapters over the generated controllers lfjc_<name>_init/step, so the loop can pick
 * one by name and hold its state in one fixed-size buffer. */
#ifndef LFJC_FW_CONTROLLERS_H
#define LFJC_FW_CONTROLLERS_H

#include "lfjc_api.h"

#define CTRL_MAX_NDIAG 64

typedef struct {
    const char *name;
    int ndiag;
    const char *const *diag_names;
    int (*init)(const lfjc_meas *y0, const lfjc_ref *r0, void *state);
    int (*step)(const lfjc_meas *y, const lfjc_ref *r, void *state, lfjc_real *u, lfjc_real *diag);
} ctrl_adapter;

/* Storage large and aligned enough for any generated controller state. */
typedef union ctrl_state ctrl_state;

const ctrl_adapter *ctrl_lookup(const char *name);
const char *ctrl_names(void);
ctrl_state *ctrl_state_storage(void);

#endif
