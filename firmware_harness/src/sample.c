#include "sample.h"

#include <math.h>
#include <stddef.h>

#include "lfjc_api.h"
#include "lfjc_vfilter.h"

fw_cause sample_compute(sample_ctx *c, long k, const lfjc_real pos[2], const lfjc_real *vel, const lfjc_ref *r,
                        lfjc_meas *y, sup_real *u, lfjc_real *diag)
{
    fw_cause cause = FW_RUNNING;
    lfjc_real v[2] = {0, 0}, u_ctrl = 0;
    int rc;
    if (c->ideal) {
        v[0] = vel[0];
        v[1] = vel[1];
    } else if (k == 0 && lfjc_vfilter_init(pos, c->filter_z) != 0) {
        cause = FW_FILTER_ERROR;
    } else if (lfjc_vfilter_step(pos, c->filter_z, v) != 0) {
        cause = FW_FILTER_ERROR;
    }
    y->x_c = pos[0];
    y->x_jc = pos[1];
    y->v_c = cause == FW_RUNNING ? v[0] : (lfjc_real)NAN;
    y->v_jc = cause == FW_RUNNING ? v[1] : (lfjc_real)NAN;
    if (cause == FW_RUNNING)
        cause = sup_check_measurement(c->sup, y);
    if (cause == FW_RUNNING && k == 0) {
        /* On the rig the first sample has no velocity information: the law starts from rest
         * at the first positions (as the Python simulator does), while its first step sees
         * the filter's output. */
        lfjc_meas y0 = *y;
        if (!c->ideal)
            y0.v_c = y0.v_jc = 0;
        rc = c->gains != NULL ? c->ctrl->init_p(&y0, r, c->state, c->gains) : c->ctrl->init(&y0, r, c->state);
        if (rc == LFJC_ERR_NONFINITE)
            cause = FW_CONTROLLER_NONFINITE;
        else if (rc != 0)
            cause = FW_CONTROLLER_INIT_ERROR;
    }
    if (cause != FW_RUNNING)
        return cause;
    {
        /* LFJC_ERR_NONFINITE (a non-finite input, state or result the measurement checks
         * cannot see, e.g. an overflowing law state) stops as controller_nonfinite. */
        const uint32_t t0 = c->stamp != NULL ? c->stamp() : 0u;
        rc = c->gains != NULL ? c->ctrl->step_p(y, r, c->state, &u_ctrl, diag, c->gains)
                              : c->ctrl->step(y, r, c->state, &u_ctrl, diag);
        if (c->stamp != NULL) {
            const uint32_t dt = c->stamp() - t0;
            if (dt > c->worst_step)
                c->worst_step = dt;
        }
    }
    return sup_check_command(c->sup, rc, (sup_real)u_ctrl, u);
}
