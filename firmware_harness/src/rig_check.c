/* Bring-up checks against the generated plant model. See rig_check.h and the README's
 * "Bring-up on the rig". Paced at T_s with the same watchdog as a run; every path closes
 * the board (0 V, watchdog stopped) before the report is written. */
#define _POSIX_C_SOURCE 200809L
#include "rig_check.h"

#include <errno.h>
#include <stdarg.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "lfjc_api.h"
#include "lfjc_plant.h"
#include "rt.h"
#include "runlog.h"
#include "supervisor.h"

#define RC_MAX_CHECKS 8
#define RC_REST_S 0.1        /* before the pulse: carts must not move */
#define RC_SETTLE_S 0.5      /* after the pulse at 0 V: the spring settles, the carts stop */
#define RC_REST_COUNTS 2     /* spread allowed at rest (one count of dither each way) */
#define RC_MIN_MOVE_COUNTS 20 /* less than this for the pulse: the cart did not move */
#define RC_JOINT_RATIO_MIN 0.5 /* joint / cart displacement after settling (model: ~1) */
#define RC_JOINT_RATIO_MAX 2.0
#define RC_WD_WAIT_PERIODS 3.0 /* reloads withheld for this many watchdog timeouts */
#define RC_MIN_GAIN_SAMPLES 20 /* the two pulses compared over at least this many samples */

typedef struct {
    const char *name;
    int ok;
    char message[320];
} rc_check;

typedef struct {
    const daq_ops *ops;
    daq_handle *h;
    rt_period per;
    int32_t counts[2];
    int err;          /* backend error of the last failed call */
    const char *what; /* which call failed */
    long refused;     /* reads refused (watchdog phase) */
    long first_refused; /* cycle of the first refused read, -1 */
} rc_io;

/* One paced cycle: read, write u, reload unless told not to. Returns 0, or -1 with the
 * failed call in io->what (a refused read in the watchdog phase is counted instead). */
static int cycle(rc_io *io, double u, int reload, int refuse_ok, long k)
{
    int32_t c[2];
    int r;
    if (rt_wait(&io->per) != 0) {
        io->what = "stopped by a signal";
        io->err = 0;
        return -1;
    }
    r = io->ops->read_encoders(io->h, c);
    if (r != 0) {
        if (!refuse_ok) {
            io->what = "encoder read";
            io->err = r;
            return -1;
        }
        if (io->refused++ == 0)
            io->first_refused = k;
    } else {
        io->counts[0] = c[0];
        io->counts[1] = c[1];
        if ((r = io->ops->write_volts(io->h, u)) != 0) {
            if (!refuse_ok) {
                io->what = "analog write";
                io->err = r;
                return -1;
            }
        }
    }
    if (reload) {
        r = io->ops->watchdog_reload(io->h);
        if (r != 0) {
            io->what = r > 0 ? "watchdog expired during the check (a cycle took longer than its timeout)"
                             : "watchdog reload";
            io->err = r < 0 ? r : 0;
            return -1;
        }
    }
    rt_end_cycle(&io->per);
    return 0;
}

/* The model's displacement of both carts for a voltage sequence from rest. */
static void model_run(double volts, long n_on, long n_off, double out[2])
{
    lfjc_real x[4] = {0, 0, 0, 0}, next[4];
    long k;
    for (k = 0; k < n_on + n_off; k++) {
        lfjc_plant_step(x, (lfjc_real)(k < n_on ? volts : 0.0), next);
        memcpy(x, next, sizeof next);
    }
    out[0] = (double)x[0];
    out[1] = (double)x[1];
}

static int write_report(const char *path, const char *body_tmp_text, char *err, size_t errlen)
{
    char tmp[4200];
    FILE *f;
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld.XXXXXX", path, (long)getpid());
    f = runlog_open_tmp(tmp);
    if (f == NULL) {
        snprintf(err, errlen, "--report: cannot write '%s': %s", path, strerror(errno));
        return -1;
    }
    fputs(body_tmp_text, f);
    if (fflush(f) != 0 || fsync(fileno(f)) != 0 || fclose(f) != 0 || rename(tmp, path) != 0) {
        snprintf(err, errlen, "--report: cannot write '%s': %s", path, strerror(errno));
        remove(tmp);
        return -1;
    }
    return 0;
}

/* Renders into a memory buffer (open_memstream is POSIX 2008). */
typedef struct {
    char *buf;
    size_t len;
    FILE *f;
} membuf;

static int mb_open(membuf *m)
{
    m->buf = NULL;
    m->len = 0;
    m->f = open_memstream(&m->buf, &m->len);
    return m->f != NULL ? 0 : -1;
}

static void rc_add(rc_check *c, int *n, const char *name, int ok, const char *fmt, ...)
{
    va_list ap;
    if (*n >= RC_MAX_CHECKS)
        return;
    c[*n].name = name;
    c[*n].ok = ok;
    va_start(ap, fmt);
    vsnprintf(c[*n].message, sizeof c[*n].message, fmt, ap);
    va_end(ap);
    (*n)++;
}

static int open_board(const fw_options *o, const daq_ops *ops, const rig_profile *rig, daq_handle **h,
                      char *detail, size_t dlen)
{
    daq_config dcfg;
    int rc;
    memset(&dcfg, 0, sizeof dcfg);
    dcfg.board = o->board;
    dcfg.rig = rig;
    rc = ops->open(&dcfg, h);
    if (rc != 0) {
        ops->describe_error(NULL, rc, detail, dlen);
        return -1;
    }
    return 0;
}

/* A JSON number, or null when the check could not compute it. */
static const char *num_or_null(char *buf, size_t len, double v)
{
    if (isfinite(v))
        snprintf(buf, len, "%.6g", v);
    else
        snprintf(buf, len, "null");
    return buf;
}

static double watchdog_timeout(void)
{
    return 10.0 * LFJC_T_S > 0.05 ? 10.0 * LFJC_T_S : 0.05;
}

/* Drives the cart slowly towards -x until it stalls against the end stop (no more than
 * RC_REST_COUNTS in RC_REST_S while driven), then 0 V and RC_SETTLE_S to settle. Returns
 * 0, 1 when no stall came within travel (2 half-travels) or RC_END_STOP_MAX_S, -1 on an
 * I/O error. */
#define RC_END_STOP_MAX_S 20.0
static int drive_to_end_stop(rc_io *io, double volts, double half_travel_m, long *k)
{
    const long win = (long)ceil(RC_REST_S / LFJC_T_S);
    const long n_max = (long)ceil(RC_END_STOP_MAX_S / LFJC_T_S);
    static int32_t hist[20000];
    long j, start = 0;
    int32_t c0 = 0;
    const long cap = (long)(sizeof hist / sizeof hist[0]);
    for (j = 0; j < n_max; j++, (*k)++) {
        if (cycle(io, -volts, 1, 0, *k) != 0)
            return -1;
        if (j == 0)
            c0 = io->counts[0];
        hist[j % cap] = io->counts[0];
        if (j >= win && labs((long)io->counts[0] - (long)hist[(j - win) % cap]) <= RC_REST_COUNTS) {
            start = j;
            break;
        }
        if (fabs((double)(io->counts[0] - c0) * LFJC_ENCODER_M_PER_COUNT) > 2.0 * half_travel_m)
            return 1;
    }
    if (start == 0)
        return 1;
    for (j = 0; j < (long)ceil(RC_SETTLE_S / LFJC_T_S); j++, (*k)++)
        if (cycle(io, 0.0, 1, 0, *k) != 0)
            return -1;
    return 0;
}

static int home(const fw_options *o, const daq_ops *ops, const rig_profile *rig_in)
{
    rig_profile rig = *rig_in;
    rc_io io;
    char detail[512], err[512];
    long n = (long)ceil(RC_REST_S / LFJC_T_S), k = 0, j;
    long lo[2] = {0, 0}, hi[2] = {0, 0}, offset[2];
    double sum[2] = {0, 0};
    const int end_stop = o->home_end_stop;
    membuf m;
    int at_rest, rc = 0, i;

    /* Raw counts: no offsets, so that the offsets found are in the counter's own units. */
    rig.encoder_offset[0] = rig.encoder_offset[1] = 0;
    memset(&io, 0, sizeof io);
    io.ops = ops;
    io.first_refused = -1;
    if (open_board(o, ops, &rig, &io.h, detail, sizeof detail) != 0) {
        fprintf(stderr, "lfjc_fw: --home: cannot open the DAQ: %s\n", detail);
        return 4;
    }
    if ((rc = ops->watchdog_arm(io.h, watchdog_timeout(), 0.0)) != 0) {
        ops->describe_error(io.h, rc, detail, sizeof detail);
        ops->close(io.h);
        fprintf(stderr, "lfjc_fw: --home: watchdog: %s\n", detail);
        return 19;
    }
    rt_period_start(&io.per, (long long)(LFJC_T_S * 1e9 + 0.5), 1);
    rc = end_stop ? drive_to_end_stop(&io, o->home_volts, o->half_travel_m, &k) : 0;
    if (rc == 1) {
        ops->close(io.h);
        fprintf(stderr, "lfjc_fw: --home: no end stop: the cart did not stall within %.2f m or %.0f s at "
                        "-%g V; no calibration written, 0 V written\n", 2.0 * o->half_travel_m,
                RC_END_STOP_MAX_S, o->home_volts);
        return FW_EXIT_NO_END_STOP;
    }
    for (j = 0; j < n && rc == 0; j++, k++) {
        if (cycle(&io, 0.0, 1, 0, k) != 0) {
            rc = -1;
            break;
        }
        for (i = 0; i < 2; i++) {
            /* raw = sign * reading, as the offsets are subtracted before the sign */
            long raw = (long)rig.encoder_sign[i] * io.counts[i];
            if (j == 0 || raw < lo[i]) lo[i] = raw;
            if (j == 0 || raw > hi[i]) hi[i] = raw;
            sum[i] += (double)raw;
        }
    }
    if (rc != 0) {
        if (io.err != 0)
            ops->describe_error(io.h, io.err, detail, sizeof detail);
        else
            detail[0] = '\0';
        ops->close(io.h);
        fprintf(stderr, "lfjc_fw: --home: %s%s%s; 0 V written\n", io.what, detail[0] ? ": " : "", detail);
        return 16;
    }
    ops->close(io.h);
    at_rest = hi[0] - lo[0] <= RC_REST_COUNTS && hi[1] - lo[1] <= RC_REST_COUNTS;
    for (i = 0; i < 2; i++) {
        offset[i] = (long)floor(sum[i] / (double)n + 0.5);
        /* At the end stop both carts rest at x = -half_travel (the spring relaxed): a
         * reading sign (raw - offset) must then be -half_travel / K. */
        if (end_stop)
            offset[i] += (long)rig.encoder_sign[i] * (long)floor(o->half_travel_m / LFJC_ENCODER_M_PER_COUNT + 0.5);
    }
    if (mb_open(&m) != 0)
        return FW_EXIT_REPORT_ERROR;
    fprintf(m.f, "{\n  \"mode\": \"home\",\n  \"method\": \"%s\",\n  \"half_travel_m\": %.17g,\n  \"board\": ",
            end_stop ? "end_stop" : "centre", end_stop ? o->half_travel_m : 0.0);
    runlog_json_string(m.f, o->board != NULL ? o->board : rig.board);
    fprintf(m.f, ",\n  \"card_id\": ");
    runlog_json_string(m.f, rig.card_id);
    fprintf(m.f, ",\n  \"encoder_channels\": [%u, %u],\n  \"encoder_offsets\": [%ld, %ld],\n"
                 "  \"counts_spread\": [%ld, %ld],\n  \"samples\": %ld,\n  \"at_rest\": %s,\n"
                 "  \"encoder_m_per_count\": %.17g\n}\n",
            rig.encoder_channel[0], rig.encoder_channel[1], offset[0], offset[1], hi[0] - lo[0], hi[1] - lo[1], n,
            at_rest ? "true" : "false", (double)LFJC_ENCODER_M_PER_COUNT);
    fclose(m.f);
    if (!at_rest) {
        free(m.buf);
        fprintf(stderr, "lfjc_fw: --home: the carts moved while being zeroed (spread %ld and %ld counts in "
                        "%.2f s): %s; no calibration written\n",
                hi[0] - lo[0], hi[1] - lo[1], RC_REST_S,
                end_stop ? "they did not settle at the end stop" : "hold them still at the centre");
        return FW_EXIT_NOT_AT_REST;
    }
    rc = write_report(o->report_path, m.buf, err, sizeof err);
    free(m.buf);
    if (rc != 0) {
        fprintf(stderr, "lfjc_fw: %s\n", err);
        return FW_EXIT_REPORT_ERROR;
    }
    fprintf(stderr, "lfjc_fw: --home: centre at counts %ld, %ld (%s); 0 V written\n", offset[0], offset[1],
            end_stop ? "end stop + half travel" : "held at the centre");
    return 0;
}

static int check(const fw_options *o, const daq_ops *ops, const rig_profile *rig)
{
    const double K = LFJC_ENCODER_M_PER_COUNT, T = LFJC_T_S;
    const double wd_timeout = watchdog_timeout();
    const long n_rest = (long)ceil(RC_REST_S / T), n_pulse = (long)ceil(o->pulse_s / T);
    const long n_settle = (long)ceil(RC_SETTLE_S / T);
    const long n_wd = (long)ceil(RC_WD_WAIT_PERIODS * wd_timeout / T);
    rc_io io;
    rc_check checks[RC_MAX_CHECKS];
    int nc = 0, all_ok, rc, i, aborted = 0, aborted2 = 0, wd_expired = 0, failed_io = 0;
    char detail[512], err[512];
    int32_t rest_lo[2], rest_hi[2], c0[2], c1[2], cw0[2], cw1[2];
    double model[2], model_wd_held[2], model_wd_expired[2], meas[2], wd_meas = 0.0;
    double scale_ratio = NAN, joint_ratio = NAN, gain_ratio = NAN;
    double gain_meas[2] = {NAN, NAN}, gain_model[2] = {NAN, NAN}, gain_window_s = 0.0;
    const double gain_volts = 2.0 * o->pulse_volts;
    long k = 0, j, pulse_ran = 0, pulse2_ran = 0, k_wd = 0;
    /* the cart's displacement during each pulse, per sample (m): the gain estimate compares
     * the two pulses over their common length */
    double *traj1 = malloc((size_t)(n_pulse + 1) * sizeof *traj1);
    double *traj2 = malloc((size_t)(n_pulse + 1) * sizeof *traj2);
    membuf m;
    char sr[32], jr[32], gr[32], g0[32], g1[32], g2[32], g3[32];

    memset(&io, 0, sizeof io);
    io.ops = ops;
    io.first_refused = -1;
    if (traj1 == NULL || traj2 == NULL) {
        free(traj1);
        free(traj2);
        fprintf(stderr, "lfjc_fw: --check: out of memory\n");
        return 4;
    }
    if (open_board(o, ops, rig, &io.h, detail, sizeof detail) != 0) {
        free(traj1);
        free(traj2);
        fprintf(stderr, "lfjc_fw: --check: cannot open the DAQ: %s\n", detail);
        return 4;
    }
    if ((rc = ops->watchdog_arm(io.h, wd_timeout, 0.0)) != 0) {
        ops->describe_error(io.h, rc, detail, sizeof detail);
        ops->close(io.h);
        free(traj1);
        free(traj2);
        fprintf(stderr, "lfjc_fw: --check: watchdog: %s\n", detail);
        return 19;
    }
    rt_period_start(&io.per, (long long)(T * 1e9 + 0.5), 1);
    detail[0] = '\0';

    /* 1. At rest: both encoders read and steady. */
    for (j = 0; j < n_rest && !failed_io; j++, k++) {
        if (cycle(&io, 0.0, 1, 0, k) != 0)
            failed_io = 1;
        for (i = 0; i < 2 && !failed_io; i++) {
            if (j == 0 || io.counts[i] < rest_lo[i]) rest_lo[i] = io.counts[i];
            if (j == 0 || io.counts[i] > rest_hi[i]) rest_hi[i] = io.counts[i];
        }
    }
    c0[0] = io.counts[0];
    c0[1] = io.counts[1];
    /* 2. The pulse, cut short when the cart travels max_displacement. */
    for (j = 0; j < n_pulse && !failed_io; j++, k++) {
        if (cycle(&io, o->pulse_volts, 1, 0, k) != 0)
            failed_io = 1;
        traj1[pulse_ran++] = (double)(io.counts[0] - c0[0]) * K;
        if (fabs((double)(io.counts[0] - c0[0]) * K) > o->max_displacement_m ||
            fabs((double)(io.counts[1] - c0[1]) * K) > o->max_displacement_m) {
            aborted = 1;
            break;
        }
    }
    /* 3. 0 V until the carts settle. */
    for (j = 0; j < n_settle && !failed_io; j++, k++)
        if (cycle(&io, 0.0, 1, 0, k) != 0)
            failed_io = 1;
    c1[0] = io.counts[0];
    c1[1] = io.counts[1];
    /* 3b. A second pulse at twice the voltage, as long as the first, then 0 V until the
     * carts settle: while a cart moves one way its Coulomb friction is a constant force, so
     * the difference of the two pulses' displacements is the friction-free plant's to that
     * of twice the voltage minus once: the amplifier gain, with friction left out. */
    /* Not after a first pulse cut short, and cut short itself where either cart is
     * max_displacement from where the check started: the two pulses together stay within it. */
    for (j = 0; j < pulse_ran && !aborted && !failed_io; j++, k++) {
        if (cycle(&io, gain_volts, 1, 0, k) != 0)
            failed_io = 1;
        traj2[pulse2_ran++] = (double)(io.counts[0] - c1[0]) * K;
        if (fabs((double)(io.counts[0] - c0[0]) * K) > o->max_displacement_m ||
            fabs((double)(io.counts[1] - c0[1]) * K) > o->max_displacement_m) {
            aborted2 = 1;
            break;
        }
    }
    for (j = 0; j < n_settle && !failed_io; j++, k++)
        if (cycle(&io, 0.0, 1, 0, k) != 0)
            failed_io = 1;
    /* 4. Watchdog: the pulse voltage held, reloads withheld for RC_WD_WAIT_PERIODS
     * timeouts; then one reload must report the expiry, and the motion over the phase
     * tells whether the output went to its 0 V expiration state. */
    cw0[0] = io.counts[0];
    cw0[1] = io.counts[1];
    k_wd = k;
    for (j = 0; j < n_wd && !failed_io; j++, k++)
        if (cycle(&io, o->pulse_volts, 0, 1, k) != 0)
            failed_io = 1;
    if (!failed_io) {
        rc = ops->watchdog_reload(io.h);
        wd_expired = rc == 1;
        if (rc < 0) {
            io.what = "watchdog reload";
            io.err = rc;
            failed_io = 1;
        }
        /* The stop's 0 V clears an expired watchdog (backend); then settle and read. */
        if (ops->write_volts(io.h, 0.0) != 0 && !failed_io) {
            io.what = "0 V write after the watchdog test";
            failed_io = 1;
        }
        if (!failed_io && ops->watchdog_arm(io.h, wd_timeout, 0.0) != 0) {
            io.what = "watchdog restart";
            failed_io = 1;
        }
        rt_period_start(&io.per, (long long)(T * 1e9 + 0.5), 1);
        for (j = 0; j < n_settle && !failed_io; j++, k++)
            if (cycle(&io, 0.0, 1, 0, k) != 0)
                failed_io = 1;
    }
    cw1[0] = io.counts[0];
    cw1[1] = io.counts[1];
    if (failed_io && io.err != 0)
        ops->describe_error(io.h, io.err, detail, sizeof detail);
    ops->close(io.h);

    if (failed_io) {
        free(traj1);
        free(traj2);
        fprintf(stderr, "lfjc_fw: --check: %s%s%s (t = %.3f s into the check); 0 V written\n", io.what,
                detail[0] ? ": " : "", detail, (double)k * T);
        return io.err != 0 ? 16 : FW_EXIT_CHECK_FAILED;
    }

    /* Verdicts against the model. */
    model_run(o->pulse_volts, pulse_ran, n_settle, model);
    meas[0] = (double)(c1[0] - c0[0]) * K;
    meas[1] = (double)(c1[1] - c0[1]) * K;
    rc_add(checks, &nc, "at_rest", rest_hi[0] - rest_lo[0] <= RC_REST_COUNTS && rest_hi[1] - rest_lo[1] <= RC_REST_COUNTS,
           "before the pulse the encoders spread %ld (cart) and %ld (joint cart) counts over %.2f s at 0 V",
           (long)(rest_hi[0] - rest_lo[0]), (long)(rest_hi[1] - rest_lo[1]), RC_REST_S);
    {
        const long dc = (long)(c1[0] - c0[0]), dj = (long)(c1[1] - c0[1]);
        const int moved = labs(dc) >= RC_MIN_MOVE_COUNTS || labs(dj) >= RC_MIN_MOVE_COUNTS;
        if (!moved)
            rc_add(checks, &nc, "motion", 0,
                   "neither cart moved for +%g V over %.3f s (%ld and %ld counts; the model expects %.4f m): "
                   "amplifier off, not enabled or its gain too low, wrong motor_channel, the cart is blocked, or "
                   "friction holds it (a larger --pulse-volts moves it through)",
                   o->pulse_volts, (double)pulse_ran * T, dc, dj, model[0]);
        else if (dc < 0 && dj < 0)
            rc_add(checks, &nc, "motor_sign", 0,
                   "both carts moved negative (%.4f m, %.4f m) for +%g V: the motor is reversed (set motor_sign "
                   "to %d, or swap the motor leads)", meas[0], meas[1], o->pulse_volts, -rig->motor_sign);
        else if (dc < 0)
            rc_add(checks, &nc, "cart_encoder_sign", 0,
                   "the cart reads %.4f m but the joint cart %.4f m for +%g V: the cart encoder's sign is "
                   "swapped (set encoder_signs to %d,%d)", meas[0], meas[1], o->pulse_volts,
                   -rig->encoder_sign[0], rig->encoder_sign[1]);
        else if (dj < 0)
            rc_add(checks, &nc, "joint_encoder_sign", 0,
                   "the joint cart reads %.4f m against the cart's %.4f m for +%g V: the joint cart encoder's "
                   "sign is swapped (set encoder_signs to %d,%d)", meas[1], meas[0], o->pulse_volts,
                   rig->encoder_sign[0], -rig->encoder_sign[1]);
        else
            rc_add(checks, &nc, "signs", 1, "+%g V moved the cart %+.4f m and the joint cart %+.4f m",
                   o->pulse_volts, meas[0], meas[1]);
        if (moved && dc > 0 && dj > 0) {
            /* The response to the voltage, with Coulomb friction left out: the two pulses
             * compared over their common length, against the friction-free model. */
            const long n = pulse2_ran < pulse_ran ? pulse2_ran : pulse_ran;
            double m1[2], m2[2];
            scale_ratio = meas[0] / model[0];
            if (n < RC_MIN_GAIN_SAMPLES) {
                /* No room for the second pulse: the single pulse decides the gross scale (with
                 * friction it reads low), and the gain is not measured. */
                rc_add(checks, &nc, "cart_scale",
                       scale_ratio >= 1.0 / o->scale_tolerance && scale_ratio <= o->scale_tolerance,
                       "the cart moved %.4f m by its encoder, the model %.4f m: ratio %.3g (allowed %.3g..%.3g; "
                       "outside it the counts-to-metres scale, the quadrature mode or the amplifier gain is "
                       "wrong)", meas[0], model[0], scale_ratio, 1.0 / o->scale_tolerance, o->scale_tolerance);
                rc_add(checks, &nc, "amplifier_gain", 0,
                       "not measured: %s, the second pulse (+%g V) had %ld samples within --max-displacement "
                       "%.3f m of the start (%d needed): a response larger than the model's; lower "
                       "--pulse-volts or raise --max-displacement",
                       aborted ? "the first pulse was cut short" : "after the first pulse", gain_volts, n,
                       o->max_displacement_m, RC_MIN_GAIN_SAMPLES);
            } else {
                model_run(o->pulse_volts, n, 0, m1);
                model_run(gain_volts, n, 0, m2);
                gain_window_s = (double)n * T;
                gain_meas[0] = traj1[n - 1];
                gain_meas[1] = traj2[n - 1];
                gain_model[0] = m1[0];
                gain_model[1] = m2[0];
                gain_ratio = (gain_meas[1] - gain_meas[0]) / (gain_model[1] - gain_model[0]);
                /* The single pulse against the model (friction included in the measurement, not in
                 * the model: informative only); the gross check uses the friction-free ratio. */
                rc_add(checks, &nc, "cart_scale",
                       gain_ratio >= 1.0 / o->scale_tolerance && gain_ratio <= o->scale_tolerance,
                       "the cart's response to the voltage is %.3g times the model's (friction left out; a single "
                       "pulse: %.4f m against the model's %.4f m) (allowed %.3g..%.3g; outside it the counts-to-metres "
                       "scale, the quadrature mode or the amplifier gain is wrong)",
                       gain_ratio, meas[0], model[0], 1.0 / o->scale_tolerance, o->scale_tolerance);
                rc_add(checks, &nc, "amplifier_gain", fabs(gain_ratio - 1.0) <= o->gain_tolerance,
                       "in %.3f s +%g V moved the cart %.4f m and +%g V %.4f m, the friction-free model %.4f m "
                       "and %.4f m: the difference, which Coulomb friction leaves out, is %.3g times the "
                       "model's (allowed %.3g..%.3g; outside it the amplifier's gain is not [rig].amplifier_gain "
                       "= %g: check its gain switch; or the counts-to-metres scale is wrong)",
                       gain_window_s, o->pulse_volts, gain_meas[0], gain_volts, gain_meas[1], gain_model[0],
                       gain_model[1], gain_ratio, 1.0 - o->gain_tolerance, 1.0 + o->gain_tolerance,
                       rig->amplifier_gain);
            }
            joint_ratio = meas[1] / meas[0];
            rc_add(checks, &nc, "joint_follows", joint_ratio >= RC_JOINT_RATIO_MIN && joint_ratio <= RC_JOINT_RATIO_MAX,
                   "after settling the joint cart moved %.3g times the cart (model %.3g; allowed %.3g..%.3g: "
                   "outside it the joint cart's channel or scale is wrong, or the spring is off)",
                   joint_ratio, model[1] / model[0], RC_JOINT_RATIO_MIN, RC_JOINT_RATIO_MAX);
        }
    }
    {
        /* The watchdog phase in the model: the voltage held throughout, or dropped to 0 V at
         * the timeout. The measured motion must be nearer the second. */
        const long n_to = (long)ceil(wd_timeout / T);
        model_run(o->pulse_volts, n_wd, n_settle, model_wd_held);
        model_run(o->pulse_volts, n_to < n_wd ? n_to : n_wd, n_wd + n_settle - (n_to < n_wd ? n_to : n_wd),
                  model_wd_expired);
        /* divided by the measured response (the friction-free ratio, else the single pulse's) */
        const double resp = gain_ratio > 0 ? gain_ratio : scale_ratio > 0 ? scale_ratio : 1.0;
        wd_meas = (double)(cw1[0] - cw0[0]) * K / resp;
        if (!wd_expired)
            rc_add(checks, &nc, "watchdog", 0,
                   "reloads withheld for %.3f s (timeout %.3f s) but the reload did not report an expiry: the "
                   "board watchdog does not protect the motor", (double)n_wd * T, wd_timeout);
        else if (fabs(wd_meas - model_wd_expired[0]) > fabs(wd_meas - model_wd_held[0]))
            rc_add(checks, &nc, "watchdog", 0,
                   "the watchdog expired (first refused read after %.3f s) but the cart moved %.4f m, like "
                   "the model with the voltage held (%.4f m), not dropped to 0 V (%.4f m): the expiration "
                   "state does not reach the amplifier", io.first_refused >= 0 ? (double)(io.first_refused - k_wd) * T : -1.0, wd_meas, model_wd_held[0],
                   model_wd_expired[0]);
        else
            rc_add(checks, &nc, "watchdog", 1,
                   "expired after reloads stopped (timeout %.3f s); the cart moved %.4f m (model: %.4f m with "
                   "the output at 0 V on expiry, %.4f m had it been held)",
                   wd_timeout, wd_meas, model_wd_expired[0], model_wd_held[0]);
    }
    free(traj1);
    free(traj2);
    all_ok = 1;
    for (i = 0; i < nc; i++)
        all_ok &= checks[i].ok;

    if (mb_open(&m) != 0)
        return FW_EXIT_REPORT_ERROR;
    fprintf(m.f, "{\n  \"mode\": \"check\",\n  \"board\": ");
    runlog_json_string(m.f, o->board != NULL ? o->board : rig->board);
    fprintf(m.f, ",\n  \"io_mode\": \"%s\",\n  \"T_s\": %.17g,\n  \"encoder_m_per_count\": %.17g,\n"
                 "  \"pulse_volts\": %.17g,\n  \"pulse_s\": %.17g,\n  \"pulse_cut_short\": %s,\n"
                 "  \"displacement_m\": [%.17g, %.17g],\n  \"model_displacement_m\": [%.17g, %.17g],\n"
                 "  \"scale_ratio\": %s,\n  \"joint_ratio\": %s,\n"
                 "  \"gain_pulse_volts\": [%.17g, %.17g],\n  \"gain_pulse_cut_short\": %s,\n"
                 "  \"gain_window_s\": %.17g,\n"
                 "  \"gain_displacement_m\": [%s, %s],\n  \"gain_model_displacement_m\": [%s, %s],\n"
                 "  \"gain_ratio\": %s,\n  \"gain_tolerance\": %.17g,\n  \"watchdog_timeout_s\": %.17g,\n"
                 "  \"watchdog_expired\": %s,\n  \"watchdog_displacement_m\": %.17g,\n"
                 "  \"coast_m_per_mps\": %.17g,\n  \"checks\": [\n",
            rig_io_mode_name(rig->io_mode), T, K, o->pulse_volts,
            (double)pulse_ran * T, aborted ? "true" : "false", meas[0], meas[1], model[0], model[1],
            num_or_null(sr, sizeof sr, scale_ratio), num_or_null(jr, sizeof jr, joint_ratio),
            o->pulse_volts, gain_volts, aborted2 ? "true" : "false", gain_window_s, num_or_null(g0, sizeof g0, gain_meas[0]),
            num_or_null(g1, sizeof g1, gain_meas[1]), num_or_null(g2, sizeof g2, gain_model[0]),
            num_or_null(g3, sizeof g3, gain_model[1]), num_or_null(gr, sizeof gr, gain_ratio), o->gain_tolerance,
            wd_timeout, wd_expired ? "true" : "false", wd_meas, sup_coast_m_per_mps());
    for (i = 0; i < nc; i++) {
        fprintf(m.f, "    {\"name\": \"%s\", \"ok\": %s, \"message\": ", checks[i].name, checks[i].ok ? "true" : "false");
        runlog_json_string(m.f, checks[i].message);
        fprintf(m.f, "}%s\n", i + 1 < nc ? "," : "");
    }
    fprintf(m.f, "  ],\n  \"ok\": %s,\n  \"last_voltage\": 0\n}\n", all_ok ? "true" : "false");
    fclose(m.f);
    rc = write_report(o->report_path, m.buf, err, sizeof err);
    free(m.buf);
    if (rc != 0) {
        fprintf(stderr, "lfjc_fw: %s\n", err);
        return FW_EXIT_REPORT_ERROR;
    }
    for (i = 0; i < nc; i++)
        if (!checks[i].ok) {
            fprintf(stderr, "lfjc_fw: --check: %s: %s; 0 V written\n", checks[i].name, checks[i].message);
            return FW_EXIT_CHECK_FAILED;
        }
    fprintf(stderr, "lfjc_fw: --check: passed (%d checks); 0 V written\n", nc);
    return 0;
}

int rig_check_main(const fw_options *o, const daq_ops *ops, const rig_profile *rig)
{
    return o->mode == FW_MODE_HOME ? home(o, ops, rig) : check(o, ops, rig);
}
