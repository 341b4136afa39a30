#define _POSIX_C_SOURCE 200809L
#include "loop.h"

#include <math.h>
#include <signal.h>
#include <string.h>

#include "lfjc_api.h"
#include "lfjc_vfilter.h"
#include "rt.h"
#include "sample.h"

/* One log row in the schema's harness layout (lfjc_log_schema.h): measured values. */
static void fill_row(double *row, double t, const lfjc_ref *r, const lfjc_meas *y, double u,
                     const lfjc_real *diag, int ndiag, long late, double latency_us)
{
    int j;
    if (row == NULL)
        return;
    row[LFJC_LOG_LATE] = (double)late;
    row[LFJC_LOG_LATENCY_US] = latency_us;
    row[LFJC_LOG_T] = t;
    row[LFJC_LOG_R] = r->r;
    row[LFJC_LOG_Y_X_C] = y->x_c;
    row[LFJC_LOG_Y_X_JC] = y->x_jc;
    row[LFJC_LOG_Y_V_C] = y->v_c;
    row[LFJC_LOG_Y_V_JC] = y->v_jc;
    row[LFJC_LOG_U] = u;
    for (j = 0; j < ndiag; j++)
        row[RUNLOG_FIXED_COLS + j] = diag != NULL ? diag[j] : NAN;
}

static long latency_hist[LOOP_LATENCY_BINS];

static void latency_record(double us)
{
    const double x = us / LOOP_LATENCY_BIN_US;
    long b = x <= 0.0 ? 0 : x >= (double)(LOOP_LATENCY_BINS - 1) ? LOOP_LATENCY_BINS - 1 : (long)x;
    latency_hist[b]++;
}

/* Upper edge (us) of the bin holding the q-quantile of n samples (max_us in the open bin). */
static double latency_quantile(long n, double q, double max_us)
{
    long need = (long)ceil(q * (double)n), cum = 0, b;
    if (need < 1)
        need = 1;
    for (b = 0; b < LOOP_LATENCY_BINS; b++) {
        cum += latency_hist[b];
        if (cum >= need) {
            const double edge = (double)(b + 1) * LOOP_LATENCY_BIN_US;
            return b == LOOP_LATENCY_BINS - 1 || edge > max_us ? max_us : edge;
        }
    }
    return max_us;
}

static fw_cause signal_cause(int sig)
{
    switch (sig) {
    case SIGINT: return FW_SIGINT;
    case SIGHUP: return FW_SIGHUP;
    case SIGQUIT: return FW_SIGQUIT;
    case SIGUSR2: return FW_SIGUSR2;
    case SIGPIPE: return FW_SIGPIPE;
    case SIGUSR1: return FW_SIGUSR1;
    case SIGALRM: return FW_SIGALRM;
    case SIGVTALRM: return FW_SIGVTALRM;
    case SIGPROF: return FW_SIGPROF;
    case SIGXCPU: return FW_SIGXCPU;
    case SIGXFSZ: return FW_SIGXFSZ;
    case RT_SIGNAL_PARENT: return FW_SIGPARENT;
    default: return FW_SIGTERM;
    }
}

/* The overrun policy's stop: N overruns in a row or M in all (0: no limit). */
static int overrun_limit_reached(const loop_config *c, const rt_period *per)
{
    return (c->max_consecutive_overruns > 0 && per->consecutive >= c->max_consecutive_overruns) ||
           (c->max_overruns > 0 && per->overruns >= c->max_overruns);
}

void loop_run(const loop_config *c, loop_result *res)
{
    const daq_ops *ops = c->ops;
    const int ndiag = c->ctrl->ndiag;
    supervisor sup;
    sample_ctx sc;
    rt_period per;
    lfjc_real z[LFJC_VFILTER_NZ];
    lfjc_real diag[CTRL_MAX_NDIAG];
    fw_cause cause = FW_RUNNING;
    long long t0, t_io = 0;
    long k, late = 0;
    double latency_us = NAN, latency_max = 0.0;
    int rc, sig, device_paced;

    memset(res, 0, sizeof *res);
    memset(latency_hist, 0, sizeof latency_hist); /* also pre-faults it */
    res->stop_step = -1;
    res->last_reload_step = -1;
    res->last_voltage = 0.0; /* open() leaves the output at 0 V */
    sup_init(&sup, c->T_s);
    sc.ctrl = c->ctrl;
    sc.state = c->ctrl_state;
    sc.gains = c->gains;
    sc.filter_z = z;
    sc.ideal = c->ideal;
    sc.sup = &sup;
    sc.stamp = NULL;
    sc.worst_step = 0;

    rc = ops->watchdog_arm(c->daq, c->watchdog_timeout_s, 0.0);
    if (rc < 0) {
        cause = FW_WATCHDOG_ERROR;
        res->daq_err = rc;
    }

    /* A device that paces itself (a board-clocked task: each read blocks until the board
     * takes the next sample) is not paced by the host as well: no sleep, and the overruns
     * are the samples the device reports lost (missed_samples), not late wake-ups. */
    device_paced = c->paced && ops->paced_by_device != NULL && ops->paced_by_device(c->daq) &&
                   ops->missed_samples != NULL;
    t0 = rt_now_ns();
    rt_period_start(&per, c->period_ns, c->paced && !device_paced);
    for (k = 0; cause == FW_RUNNING && k < c->n_steps; k++) {
        double t = (double)k * c->T_s;
        lfjc_ref r;
        lfjc_meas y;
        double pos_m[2];               /* DAQ side: double whatever the precision */
        lfjc_real pos[2], vel[2] = {0, 0};
        double u = 0.0;

        if ((sig = rt_wait(&per)) != 0) {
            cause = signal_cause(sig);
            break;
        }
        if (c->gains != NULL && c->take_gains != NULL) {
            /* Between samples: the new gains take effect from this sample on. */
            lfjc_real p_new[CTRL_MAX_NP];
            if (c->take_gains(c->reload_ctx, p_new)) {
                memcpy(c->gains, p_new, (size_t)c->ctrl->np * sizeof p_new[0]);
                res->gains_reloads++;
                res->last_reload_step = k;
            }
        }
        if (runlog_failed(c->log)) { /* the log would have a gap or is not being written */
            cause = FW_LOG_ERROR;
            res->stop_step = k;
            break;
        }

        /* Measurement path as on the rig: counts -> metres -> filtered velocity. */
        t_io = rt_now_ns();
        if (c->ideal) {
            double x[4];
            rc = ops->read_state(c->daq, x);
            pos_m[0] = x[0];
            pos_m[1] = x[1];
            vel[0] = (lfjc_real)x[2];
            vel[1] = (lfjc_real)x[3];
        } else {
            int32_t counts[2];
            rc = ops->read_encoders(c->daq, counts);
            pos_m[0] = (double)counts[0] * LFJC_ENCODER_M_PER_COUNT;
            pos_m[1] = (double)counts[1] * LFJC_ENCODER_M_PER_COUNT;
        }
        if (rc != 0) {
            cause = FW_DAQ_READ_ERROR;
            res->daq_err = rc;
            res->stop_step = k;
            break;
        }
        if (device_paced) {
            /* The read returned when the board took the sample: the read-compute-write
             * time starts here. Samples lost before it are the periods this loop missed:
             * the same overrun policy as host pacing, with the skip known at the read. */
            const long missed = k > 0 ? ops->missed_samples(c->daq) : 0;
            t_io = rt_now_ns();
            if (missed > c->n_steps - 1 - k)
                break; /* the sample read is past the run's end: the run is complete */
            late = rt_count_missed(&per, missed);
            if (late > 0) {
                if (overrun_limit_reached(c, &per)) {
                    cause = FW_OVERRUN;
                    res->stop_step = k;
                    break;
                }
                sup_note_skipped(&sup, late);
                k += late;
                t = (double)k * c->T_s;
            }
        }
        if (ops->tap_positions != NULL)
            ops->tap_positions(c->daq, k, pos_m);
        pos[0] = (lfjc_real)pos_m[0];
        pos[1] = (lfjc_real)pos_m[1];
        r = ref_sample(&c->ref, k);
        sc.gains = c->gains;
        cause = sample_compute(&sc, k, pos, vel, &r, &y, &u, diag);
        if (cause != FW_RUNNING) {
            /* The stop's 0 V is this sample's command; diagnostics were not computed. A
             * non-finite measurement is left out: log readers reject non-finite data, and
             * the summary names the cause and the step. */
            if (cause != FW_SENSOR_NONFINITE && cause != FW_FILTER_ERROR)
                fill_row(runlog_next_row(c->log), t, &r, &y, 0.0, NULL, ndiag, late, NAN);
            res->stop_step = k;
            break;
        }

        rc = ops->write_volts(c->daq, u);
        latency_us = (double)(rt_now_ns() - t_io) * 1e-3;
        latency_record(latency_us);
        res->latency_samples++;
        if (latency_us > latency_max)
            latency_max = latency_us;
        if (rc != 0) {
            cause = FW_DAQ_WRITE_ERROR;
            res->daq_err = rc;
        } else {
            res->last_voltage = u;
            rc = ops->watchdog_reload(c->daq);
            if (rc != 0) {
                cause = rc > 0 ? FW_WATCHDOG_EXPIRED : FW_WATCHDOG_ERROR;
                res->daq_err = rc < 0 ? rc : 0;
            }
        }
        fill_row(runlog_next_row(c->log), t, &r, &y, u, diag, ndiag, late, latency_us);
        if (cause != FW_RUNNING) {
            res->stop_step = k;
            break;
        }
        /* Overrun policy: the missed periods are skipped (no sample, no row; the next row's
         * late column counts them), and too many overruns stop the run at 0 V. */
        late = rt_end_cycle(&per);
        if (late > c->n_steps - 1 - k) { /* periods past the run's end are not skipped samples */
            per.skipped -= late - (c->n_steps - 1 - k);
            late = c->n_steps - 1 - k;
        }
        if (late > 0) {
            if (overrun_limit_reached(c, &per)) {
                cause = FW_OVERRUN;
                res->stop_step = k;
                break;
            }
            sup_note_skipped(&sup, late);
            k += late;
        }
    }
    res->steps = c->log->n;

    /* End always drives 0 V, whatever happened above. A failed write is retried
     * once; close() tries again. If neither succeeds the run cannot count as
     * completed: report it as a write error (last_voltage keeps the value that
     * may still be on the output). */
    if (ops->write_volts(c->daq, 0.0) == 0 || ops->write_volts(c->daq, 0.0) == 0)
        res->last_voltage = 0.0;
    else if (cause == FW_RUNNING)
        cause = FW_DAQ_WRITE_ERROR;

    res->wall_time_s = (double)(rt_now_ns() - t0) * 1e-9;
    res->overruns = per.overruns;
    res->skipped_periods = per.skipped;
    if (res->latency_samples > 0) {
        res->latency_p50_us = latency_quantile(res->latency_samples, 0.5, latency_max);
        res->latency_p99_us = latency_quantile(res->latency_samples, 0.99, latency_max);
        res->latency_max_us = latency_max;
    }
    res->worst_latency_ns = per.worst_latency_ns;
    res->cause = cause == FW_RUNNING ? FW_COMPLETED : cause;
}
