/* One sample's computation, the same on every target: the host harness's loop (loop.c) and
 * the STM32F4 image's timer interrupt (stm32f4/fw.c) call it between their own read of the
 * encoders and their own write of the output, logging and timing.
 *
 *   positions -> velocity filter (or the velocities given) -> sup_check_measurement
 *   -> the law's init at k = 0 (from rest at the first positions) -> its step
 *   -> sup_check_command (non-finite result, clamp, RMS limit)
 *
 * Plain C99, no OS headers. */
#ifndef LFJC_FW_SAMPLE_H
#define LFJC_FW_SAMPLE_H

#include <stdint.h>

#include "controllers.h"
#include "supervisor.h"

typedef struct {
    const ctrl_adapter *ctrl;
    void *state;                /* the law's state */
    const lfjc_real *gains;     /* NULL: the baked gains (init/step); else init_p/step_p with these */
    lfjc_real *filter_z;        /* the velocity filter's state (lfjc_vfilter) */
    int ideal;                  /* velocities given by the caller, no filter */
    supervisor *sup;
    uint32_t (*stamp)(void);    /* NULL, or a time stamp: worst_step is then the law's longest step */
    uint32_t worst_step;
} sample_ctx;

/* Sample k from the positions pos (m; NaN passes to the checks) and, when c->ideal, the
 * velocities vel (m/s; else NULL). *y is the measurement as logged (velocities NaN when the
 * filter failed). FW_RUNNING: *u is the command to write and diag[ctrl->ndiag] the law's
 * diagnostics. Any other cause: the run stops at this sample with 0 V (u and diag undefined).
 * A non-finite result of the law's init or step is FW_CONTROLLER_NONFINITE, another error of
 * init FW_CONTROLLER_INIT_ERROR, of step FW_CONTROLLER_ERROR. */
fw_cause sample_compute(sample_ctx *c, long k, const lfjc_real pos[2], const lfjc_real *vel, const lfjc_ref *r,
                        lfjc_meas *y, sup_real *u, lfjc_real *diag);

#endif
