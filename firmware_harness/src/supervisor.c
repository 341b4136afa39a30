#include "supervisor.h"

#include <math.h>
#include <string.h>

#include "lfjc_plant.h"

/* Free-running speed at 10 V is about 1.4 m/s; 5 m/s leaves room for the joint cart's
 * spring oscillation and still flags a slipped encoder within one sample. */
#define SUP_MAX_SPEED_M_S 5.0
/* At 0.5 V a free cart moves about 0.07 m/s, three counts per millisecond: no count
 * change for 0.1 s while driven means a dead encoder or a blocked cart. */
#define SUP_STALL_VOLTS 0.5
#define SUP_STALL_TIME_S 0.1

static const struct {
    int code;
    const char *name;
    const char *message;
} causes[FW_N_CAUSES] = {
#define X(e, name, code, message) {code, name, message},
    LFJC_STOP_CAUSES
#undef X
};

static sup_extras extras;
static int have_extras;

void sup_configure(const sup_extras *e)
{
    have_extras = e != NULL;
    if (e != NULL)
        extras = *e;
    else
        memset(&extras, 0, sizeof extras);
}

double sup_coast_m_per_mps(void)
{
    static double cached = -1.0;
    if (cached < 0.0) {
        lfjc_real x[4] = {0, 0, 1, 1}, next[4];
        double worst = 0.0;
        long k;
        /* 5 s at T_s: the cart's mechanical time constant is ~0.06 s (IP02). */
        for (k = 0; k < (long)ceil(5.0 / LFJC_T_S); k++) {
            lfjc_plant_step(x, (lfjc_real)0, next);
            memcpy(x, next, sizeof next);
            if (fabs((double)x[0]) > worst)
                worst = fabs((double)x[0]);
            if (fabs((double)x[1]) > worst)
                worst = fabs((double)x[1]);
        }
        cached = worst;
    }
    return cached;
}

int sup_reference_fits(double offset_m, double amplitude_m, double limit_m)
{
    return fabs(offset_m) + amplitude_m < limit_m;
}

int fw_cause_exit_code(fw_cause c) { return causes[c].code; }
const char *fw_cause_name(fw_cause c) { return causes[c].name; }
const char *fw_cause_message(fw_cause c) { return causes[c].message; }

void sup_init(supervisor *s, double T_s)
{
    long n = (long)ceil(SUP_STALL_TIME_S / T_s);
    s->position_limit_m = LFJC_POSITION_LIMIT;
    s->voltage_limit_v = LFJC_VOLTAGE_LIMIT;
    s->max_step_m = SUP_MAX_SPEED_M_S * T_s + 2.0 * LFJC_ENCODER_M_PER_COUNT;
    s->stall_volts = SUP_STALL_VOLTS;
    s->stall_samples = n < 2 ? 2 : n;
    s->have_prev = 0;
    s->gap = 1;
    s->prev_pos[0] = s->prev_pos[1] = 0.0;
    s->prev_u = 0.0;
    s->frozen = 0;
    s->frozen_sign = 0;
    memset(&s->x, 0, sizeof s->x);
    s->coast_m_per_mps = 0.0;
    s->rms_alpha = 0.0;
    s->mean_square = 0.0;
    if (have_extras) {
        s->x = extras;
        if (s->x.braking_zone)
            s->coast_m_per_mps = sup_coast_m_per_mps() * s->x.braking_margin;
        if (s->x.rms_limit_v > 0.0)
            s->rms_alpha = 1.0 - exp(-T_s / s->x.rms_window_s);
    }
}

void sup_note_skipped(supervisor *s, long periods)
{
    if (periods > 0)
        s->gap += periods;
}

fw_cause sup_check_measurement(supervisor *s, const lfjc_meas *y)
{
    const double pos[2] = {y->x_c, y->x_jc};
    int i;
    if (!isfinite(y->x_c) || !isfinite(y->x_jc) || !isfinite(y->v_c) || !isfinite(y->v_jc))
        return FW_SENSOR_NONFINITE;
    if (s->have_prev) {
        const double max_step = s->max_step_m * (double)s->gap;
        s->gap = 1;
        for (i = 0; i < 2; i++)
            if (fabs(pos[i] - s->prev_pos[i]) > max_step)
                return FW_SENSOR_JUMP;
        /* The previous command is what moved (or failed to move) the cart. Only a
         * drive of one sign counts: chattering about a point can hold the count. */
        if (fabs(s->prev_u) >= s->stall_volts && pos[0] == s->prev_pos[0]) {
            int sign = s->prev_u > 0.0 ? 1 : -1;
            if (s->frozen > 0 && sign != s->frozen_sign)
                s->frozen = 0;
            s->frozen_sign = sign;
            if (++s->frozen >= s->stall_samples)
                return FW_SENSOR_STUCK;
        } else {
            s->frozen = 0;
        }
    }
    for (i = 0; i < 2; i++)
        if (fabs(pos[i]) > s->position_limit_m)
            return FW_POSITION_LIMIT;
    if (s->x.estop != NULL && s->x.estop(s->x.estop_ctx) == 1)
        return FW_ESTOP;
    if (s->x.braking_zone) {
        /* Moving outward, a cart must be able to coast to rest at 0 V before the limit. */
        const double vel[2] = {y->v_c, y->v_jc};
        const double speed = fabs(vel[0]) > fabs(vel[1]) ? fabs(vel[0]) : fabs(vel[1]);
        for (i = 0; i < 2; i++)
            if (pos[i] * vel[i] > 0.0 && fabs(pos[i]) + s->coast_m_per_mps * speed > s->position_limit_m)
                return FW_BRAKING_ZONE;
    }
    s->prev_pos[0] = pos[0];
    s->prev_pos[1] = pos[1];
    s->have_prev = 1;
    return FW_RUNNING;
}

fw_cause sup_check_command(supervisor *s, int ctrl_rc, double u, double *u_out)
{
    *u_out = 0.0;
    if (ctrl_rc == LFJC_ERR_NONFINITE)
        return FW_CONTROLLER_NONFINITE;
    if (ctrl_rc != 0)
        return FW_CONTROLLER_ERROR;
    if (!isfinite(u))
        return FW_CONTROLLER_NONFINITE;
    /* The generated step already clamps; clamping again keeps the limit true even
     * for a controller that does not. */
    if (u > s->voltage_limit_v)
        u = s->voltage_limit_v;
    if (u < -s->voltage_limit_v)
        u = -s->voltage_limit_v;
    if (s->rms_alpha > 0.0) {
        /* Thermal limit: the running mean square of the motor voltage over rms_window_s. */
        s->mean_square += s->rms_alpha * (u * u - s->mean_square);
        if (s->mean_square > s->x.rms_limit_v * s->x.rms_limit_v) {
            s->prev_u = 0.0;
            return FW_VOLTAGE_RMS;
        }
    }
    *u_out = u;
    s->prev_u = u;
    return FW_RUNNING;
}
