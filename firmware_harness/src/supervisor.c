#include "supervisor.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "lfjc_plant.h"

/* Free-running speed at 10 V is about 1.4 m/s; 5 m/s leaves room for the joint cart's
 * spring oscillation and still flags a slipped encoder within one sample. */
#define SUP_MAX_SPEED_M_S 5.0
/* At 0.5 V a free cart moves about 0.07 m/s, three counts per millisecond: no count
 * change for 0.1 s while driven means a dead encoder or a blocked cart. */
#define SUP_STALL_VOLTS 0.5
#define SUP_STALL_TIME_S 0.1

/* sup_real (supervisor.h). In float, a comparison of a float value with a limit gives the
 * double comparison's answer when the limit is rounded the right way (x > L is x > the
 * largest float <= L; x >= L is x >= the smallest float >= L). The two sums whose float
 * rounding could move them across their limit, |pos - prev_pos| (jump) and
 * |pos| + coast * speed (braking zone), are computed in float with a relative error of at
 * most 3 * 2^-24 (and the double sums with at most 2^-52); where the float sum is within
 * SUP_BAND (2^-18) of the limit, the double sum decides, so the decision is the double one
 * for every input. */
#ifdef LFJC_SUP_SINGLE
#define SUP_FABS fabsf
#define SUP_NEXTAFTER nextafterf
#define SUP_BAND 0x1p-18
/* The measurements are converted to sup_real unchanged only if they are floats. */
typedef char sup_single_needs_float_measurements[sizeof(lfjc_real) == sizeof(sup_real) ? 1 : -1];
/* p * v > 0 in double (exact for floats: no underflow) */
#define SUP_OUTWARD(p, v) (((p) > 0.0f && (v) > 0.0f) || ((p) < 0.0f && (v) < 0.0f))
#else
#define SUP_FABS fabs
#define SUP_NEXTAFTER nextafter
#define SUP_BAND 0.0   /* double: the band is empty, every check is the plain double one */
#define SUP_OUTWARD(p, v) ((p) * (v) > 0.0)
#endif

#ifdef LFJC_SUP_SINGLE
/* (double)u * (double)u for a finite float u, from the bits: the square of a 24-bit
 * significand has at most 48 bits, so the double product is exact and this is it (the
 * M4F multiplies doubles in software). Zero and subnormal u take the double product. */
static double sup_square(float u)
{
    uint32_t w, e;
    uint64_t m, sq, bits;
    double r;
    memcpy(&w, &u, sizeof w);
    e = (w >> 23) & 0xFFu;
    if (e == 0u || e == 0xFFu)
        return (double)u * (double)u;
    m = (uint64_t)((w & 0x7FFFFFu) | 0x800000u);   /* |u| = m 2^(e - 150) */
    sq = m * m;                                     /* 2^46 <= sq < 2^48 */
    if (sq >> 47)                                   /* u^2 = 1.f 2^(2e - 253) */
        bits = ((uint64_t)(2u * e - 253u + 1023u) << 52) | ((sq << 5) & 0xFFFFFFFFFFFFFull);
    else                                            /* u^2 = 1.f 2^(2e - 254) */
        bits = ((uint64_t)(2u * e - 254u + 1023u) << 52) | ((sq << 6) & 0xFFFFFFFFFFFFFull);
    memcpy(&r, &bits, sizeof r);
    return r;
}

/* a > b for doubles a, b >= +0 (neither NaN nor -0): their bit patterns order as integers. */
static int sup_greater_nonneg(double a, double b)
{
    uint64_t x, y;
    memcpy(&x, &a, sizeof x);
    memcpy(&y, &b, sizeof y);
    return x > y;
}
#else
#define sup_square(u) ((u) * (u))
#define sup_greater_nonneg(a, b) ((a) > (b))
#endif

/* The largest sup_real <= x and the smallest >= x (x finite). */
static sup_real sup_below(double x)
{
    sup_real r = (sup_real)x;
    if ((double)r > x)
        r = SUP_NEXTAFTER(r, (sup_real)-INFINITY);
    return r;
}

static sup_real sup_above(double x)
{
    sup_real r = (sup_real)x;
    if ((double)r < x)
        r = SUP_NEXTAFTER(r, (sup_real)INFINITY);
    return r;
}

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
    s->rms_limit_sq = 0.0;
    s->mean_square = 0.0;
    if (have_extras) {
        s->x = extras;
        if (s->x.braking_zone)
            s->coast_m_per_mps = sup_coast_m_per_mps() * s->x.braking_margin;
        if (s->x.rms_limit_v > 0.0)
            s->rms_alpha = 1.0 - exp(-T_s / s->x.rms_window_s);
        s->rms_limit_sq = s->x.rms_limit_v * s->x.rms_limit_v;
    }
    s->rms_on = s->rms_alpha > 0.0;
    s->position_limit = sup_below(s->position_limit_m);
    s->voltage_limit = (sup_real)s->voltage_limit_v;
    s->stall_above = sup_above(s->stall_volts);
    s->jump_lo = sup_below(s->max_step_m * (1.0 - SUP_BAND));
    s->jump_hi = sup_above(s->max_step_m * (1.0 + SUP_BAND));
    s->brake_lo = sup_below(s->position_limit_m * (1.0 - SUP_BAND));
    s->brake_hi = sup_above(s->position_limit_m * (1.0 + SUP_BAND));
    s->coast = (sup_real)s->coast_m_per_mps;
}

void sup_limit_voltage(supervisor *s, double limit_v)
{
    if (limit_v < s->voltage_limit_v) {
        s->voltage_limit_v = limit_v;
        s->voltage_limit = sup_below(limit_v);
    }
}

/* |a - b| > max_step_m * gap, in double (a, b are sup_real values) */
static int sup_jump_double(const supervisor *s, sup_real a, sup_real b, long gap)
{
    return fabs((double)a - (double)b) > s->max_step_m * (double)gap;
}

/* |a - b| > max_step_m * gap: the double answer (see SUP_BAND) */
static int sup_jump(const supervisor *s, sup_real a, sup_real b, long gap)
{
    const sup_real d = SUP_FABS(a - b);
    if (gap != 1)
        return sup_jump_double(s, a, b, gap);
    if (d > s->jump_hi)
        return 1;
    if (d < s->jump_lo)
        return 0;
    return sup_jump_double(s, a, b, 1);
}

/* ap + coast_m_per_mps * speed > position_limit_m (ap = |pos|, speed >= 0): the double
 * answer (see SUP_BAND) */
static int sup_past_braking(const supervisor *s, sup_real ap, sup_real speed)
{
    const sup_real v = ap + s->coast * speed;
    if (v > s->brake_hi)
        return 1;
    if (v < s->brake_lo)
        return 0;
    return (double)ap + s->coast_m_per_mps * (double)speed > s->position_limit_m;
}

void sup_note_skipped(supervisor *s, long periods)
{
    if (periods > 0)
        s->gap += periods;
}

fw_cause sup_check_measurement(supervisor *s, const lfjc_meas *y)
{
    const sup_real pos[2] = {(sup_real)y->x_c, (sup_real)y->x_jc};
    int i;
    if (!isfinite(y->x_c) || !isfinite(y->x_jc) || !isfinite(y->v_c) || !isfinite(y->v_jc))
        return FW_SENSOR_NONFINITE;
    if (s->have_prev) {
        const long gap = s->gap;
        s->gap = 1;
        for (i = 0; i < 2; i++)
            if (sup_jump(s, pos[i], s->prev_pos[i], gap))
                return FW_SENSOR_JUMP;
        /* The previous command is what moved (or failed to move) the cart. Only a
         * drive of one sign counts: chattering about a point can hold the count. */
        if (SUP_FABS(s->prev_u) >= s->stall_above && pos[0] == s->prev_pos[0]) {
            int sign = s->prev_u > 0 ? 1 : -1;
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
        if (SUP_FABS(pos[i]) > s->position_limit)
            return FW_POSITION_LIMIT;
    if (s->x.estop != NULL && s->x.estop(s->x.estop_ctx) == 1)
        return FW_ESTOP;
    if (s->x.braking_zone) {
        /* Moving outward, a cart must be able to coast to rest at 0 V before the limit. */
        const sup_real vel[2] = {(sup_real)y->v_c, (sup_real)y->v_jc};
        const sup_real speed = SUP_FABS(vel[0]) > SUP_FABS(vel[1]) ? SUP_FABS(vel[0]) : SUP_FABS(vel[1]);
        for (i = 0; i < 2; i++)
            if (SUP_OUTWARD(pos[i], vel[i]) && sup_past_braking(s, SUP_FABS(pos[i]), speed))
                return FW_BRAKING_ZONE;
    }
    s->prev_pos[0] = pos[0];
    s->prev_pos[1] = pos[1];
    s->have_prev = 1;
    return FW_RUNNING;
}

fw_cause sup_check_command(supervisor *s, int ctrl_rc, sup_real u, sup_real *u_out)
{
    *u_out = 0;
    if (ctrl_rc == LFJC_ERR_NONFINITE)
        return FW_CONTROLLER_NONFINITE;
    if (ctrl_rc != 0)
        return FW_CONTROLLER_ERROR;
    if (!isfinite(u))
        return FW_CONTROLLER_NONFINITE;
    /* The generated step already clamps; clamping again keeps the limit true even
     * for a controller that does not. */
    if (u > s->voltage_limit)
        u = s->voltage_limit;
    if (u < -s->voltage_limit)
        u = -s->voltage_limit;
    if (s->rms_on) {
        /* Thermal limit: the running mean square of the motor voltage over rms_window_s. */
        /* mean_square stays >= +0: it starts at +0 and moves by alpha (0 < alpha < 1) of the
         * way towards u^2 >= 0, the roundings included; rms_limit_sq >= +0. */
        s->mean_square += s->rms_alpha * (sup_square(u) - s->mean_square);
        if (sup_greater_nonneg(s->mean_square, s->rms_limit_sq)) {
            s->prev_u = 0;
            return FW_VOLTAGE_RMS;
        }
    }
    *u_out = u;
    s->prev_u = u;
    return FW_RUNNING;
}
