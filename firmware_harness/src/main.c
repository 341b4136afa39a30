/* lfjc_fw: the generated controller in a fixed-rate loop against a DAQ backend.
 * Order: parse -> pick backend and controller -> create the log (and its writer thread)
 * -> real-time set-up -> open DAQ -> loop -> 0 V and close -> finish the log, write the
 * summary. A stop signal (SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR2, SIGPIPE) ends the loop at the next cycle and
 * takes the same path, so the log and the summary are still written. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "controllers.h"
#include "daq.h"
#include "fatal.h"
#include "daq_sim.h"
#include "gains_reload.h"
#include "lfjc_api.h"
#include "loop.h"
#include "rt.h"
#include "runlog.h"
#include "rig_check.h"
#include "rig_profile.h"
#include "supervisor.h"

#ifndef LFJC_MANIFEST_SHA256
#define LFJC_MANIFEST_SHA256 NULL /* no manifest.json in the generated tree at configure time */
#endif

#define FW_RT_PRIORITY 80
/* The watchdog must outlast a late cycle but stop the motor well before the cart
 * can cross the track (about 0.5 s at full speed). */
#define FW_WATCHDOG_MIN_S 0.05
#define FW_WATCHDOG_PERIODS 10.0
/* The log is streamed to disk (memory does not grow with the run); this only keeps the
 * sample count a sane long: 1e9 samples is 11.6 days at 1 kHz. */
#define FW_MAX_STEPS 1e9

static int usage_error(const char *msg)
{
    fprintf(stderr, "lfjc_fw: %s\n", msg);
    return FW_EXIT_USAGE;
}

/* The supervisor's E-stop hook: the backend's input as of the last read. */
static struct {
    const daq_ops *ops;
    daq_handle *h;
} estop_src;

static int estop_hook(void *ctx)
{
    (void)ctx;
    return estop_src.ops->estop_tripped(estop_src.h);
}

/* SIGUSR1 reload of --gains: read by the loader thread, taken by the loop between samples
 * (the loop keeps the old gains when a file is refused). */
static gains_reloader reloader;

static int take_gains(void *ctx, lfjc_real *p)
{
    return gains_reloader_take(ctx, p);
}

static int board_known(const daq_ops *ops, const char *board)
{
    const char *const *b;
    for (b = ops->boards; b != NULL && *b != NULL; b++)
        if (strcmp(*b, board) == 0)
            return 1;
    return 0;
}

int main(int argc, char **argv)
{
    fw_options o;
    char err[512], detail[512];
    const daq_ops *ops;
    const char *why;
    const ctrl_adapter *ctrl;
    daq_config dcfg;
    daq_handle *daq = NULL;
    runlog log;
    rig_profile rig;
    sup_extras extras;
    loop_config lc;
    loop_result res;
    run_summary sum;
    long n_steps;
    const char *realtime = "none";
    static sim_scenario scenario;
    static lfjc_real gains[CTRL_MAX_NP];
    int exit_code, rc;

    if (rt_install_signal_handlers() != 0) {
        fprintf(stderr, "lfjc_fw: cannot install signal handlers\n");
        return 1;
    }
    if (cli_parse(argc, argv, &o, err, sizeof err) != 0)
        return usage_error(err);
    if (o.parent_pid > 0)
        rt_watch_parent(o.parent_pid);
    if (o.help) {
        cli_usage();
        return 0;
    }

    switch (daq_lookup(o.daq, &ops, &why)) {
    case DAQ_FOUND:
        break;
    case DAQ_NOT_BUILT:
        fprintf(stderr, "lfjc_fw: --daq %s: %s\n", o.daq, why);
        return FW_EXIT_BACKEND_NOT_BUILT;
    default:
        snprintf(err, sizeof err, "--daq: unknown backend '%s' (%s)", o.daq, daq_names());
        return usage_error(err);
    }
    if (o.fast && !(ops->caps & DAQ_CAP_UNPACED)) {
        snprintf(err, sizeof err, "--fast: backend '%s' runs in real time only", ops->name);
        return usage_error(err);
    }
    if (o.ideal && ops->read_state == NULL) {
        snprintf(err, sizeof err, "--sensor ideal: backend '%s' has no true state to read", ops->name);
        return usage_error(err);
    }
    if (o.fault.kind != DAQ_FAULT_NONE && !(ops->caps & DAQ_CAP_FAULTS)) {
        snprintf(err, sizeof err, "--fault: backend '%s' cannot inject faults", ops->name);
        return usage_error(err);
    }
    if (o.board != NULL && !(ops->caps & DAQ_CAP_BOARD)) {
        snprintf(err, sizeof err, "--board: backend '%s' has no boards to choose", ops->name);
        return usage_error(err);
    }
    if (o.board != NULL && !board_known(ops, o.board)) {
        snprintf(err, sizeof err, "--board: '%s' is not a board of backend '%s'", o.board, ops->name);
        return usage_error(err);
    }
    rig_profile_defaults(&rig);
    if (o.rig_path != NULL && (rig_profile_load(o.rig_path, &rig, err, sizeof err) != 0 ||
                               rig_profile_check(&rig, LFJC_VOLTAGE_LIMIT, err, sizeof err) != 0))
        return usage_error(err);
    if (o.rig_path != NULL && o.board == NULL && (ops->caps & DAQ_CAP_BOARD))
        o.board = rig.board; /* the profile's board, unless --board says otherwise */
    if (o.mode != FW_MODE_RUN) {
        if (!(ops->caps & DAQ_CAP_BOARD)) {
            snprintf(err, sizeof err, "%s: backend '%s' has no board to bring up",
                     o.mode == FW_MODE_CHECK ? "--check" : "--home", ops->name);
            return usage_error(err);
        }
        (void)fatal_arm(ops, NULL); /* the backend's open handle is used */
        (void)rt_enter_realtime(FW_RT_PRIORITY); /* paced like a run: the watchdog is as short */
        rt_prefault_stack();
        return rig_check_main(&o, ops, &rig);
    }
    /* A rig profile turns on the rig's supervision, and the reference must fit inside it. */
    if (o.rig_path != NULL) {
        if (!sup_reference_fits(LFJC_REF_OFFSET, o.amplitude_m, LFJC_POSITION_LIMIT)) {
            snprintf(err, sizeof err, "--amplitude: the reference reaches %g m from centre, at or beyond "
                     "the %g m position limit", fabs((double)LFJC_REF_OFFSET) + o.amplitude_m,
                     (double)LFJC_POSITION_LIMIT);
            return usage_error(err);
        }
        memset(&extras, 0, sizeof extras);
        extras.braking_zone = rig.braking_zone;
        extras.braking_margin = rig.braking_margin;
        extras.rms_limit_v = rig.rms_limit_v;
        extras.rms_window_s = rig.rms_window_s;
        sup_configure(&extras);
    }
    if (o.scenario_path != NULL && ops != &daq_sim_ops) {
        snprintf(err, sizeof err, "--scenario: backend '%s' is not simulated (sim only)", ops->name);
        return usage_error(err);
    }
    if (o.scenario_path != NULL) {
        if (scenario_load(o.scenario_path, &scenario, err, sizeof err) != 0)
            return usage_error(err);
        if (o.ideal && scenario.noise_std > 0.0)
            return usage_error("--scenario: position noise needs --sensor rig");
        daq_sim_set_scenario(&scenario);
    }
    if (o.latency_us > 0 && ops != &daq_sim_ops) {
        snprintf(err, sizeof err, "--fault: backend '%s' cannot inject latency (sim only)", ops->name);
        return usage_error(err);
    }
    ctrl = ctrl_lookup(o.controller);
    if (ctrl == NULL) {
        snprintf(err, sizeof err, "--controller: unknown controller '%s' (%s)", o.controller,
                 ctrl_names());
        return usage_error(err);
    }
    if (o.gains_path != NULL && gains_load(o.gains_path, ctrl, gains, err, sizeof err) != 0)
        return usage_error(err);
    if (o.gains_path != NULL) {
        if (gains_reloader_start(&reloader, o.gains_path, ctrl) != 0) {
            fprintf(stderr, "lfjc_fw: cannot install the SIGUSR1 gains reload\n");
            return 1;
        }
    }
    /* n = round(duration / T_s), ties to even as Python's round(); checked as a double
     * first so that a huge duration cannot overflow the cast. */
    if (nearbyint(o.duration_s / LFJC_T_S) < 1.0 || nearbyint(o.duration_s / LFJC_T_S) > FW_MAX_STEPS) {
        snprintf(err, sizeof err, "--duration: %g s is outside 1 sample .. %g samples", o.duration_s,
                 FW_MAX_STEPS);
        return usage_error(err);
    }
    n_steps = (long)nearbyint(o.duration_s / LFJC_T_S);
    if (o.fault.kind != DAQ_FAULT_NONE && o.fault.step >= n_steps) {
        snprintf(err, sizeof err, "--fault: step %ld is past the last sample (%ld)", o.fault.step,
                 n_steps - 1);
        return usage_error(err);
    }
    if (o.latency_us > 0 && o.latency_step >= n_steps) {
        snprintf(err, sizeof err, "--fault: step %ld is past the last sample (%ld)", o.latency_step,
                 n_steps - 1);
        return usage_error(err);
    }
    if (o.latency_us > 0)
        daq_sim_set_latency(o.latency_step, o.latency_us, o.latency_every);
    if (runlog_open_ex(&log, o.log_path, n_steps, ctrl->ndiag, ctrl->diag_names, o.full_precision, err,
                       sizeof err) != 0)
        return usage_error(err);
    /* Unpaced, the loop may wait for the log writer; paced, it must not wait on the disk:
     * a row that finds the ring full stops the run (log_error) instead. */
    log.wait_when_full = o.fast;

    /* From here on every path writes 0 V (if the DAQ opened), the log and the summary. */
    if (!o.fast) {
        realtime = rt_enter_realtime(FW_RT_PRIORITY);
        rt_prefault_stack();
    }

    memset(&dcfg, 0, sizeof dcfg);
    dcfg.board = o.board;
    dcfg.fault = o.fault;
    dcfg.ideal_sensing = o.ideal;
    dcfg.rig = o.rig_path != NULL ? &rig : NULL;
    detail[0] = '\0';
    memset(&res, 0, sizeof res);
    res.stop_step = -1;
    rc = ops->open(&dcfg, &daq);
    if (rc != 0) {
        ops->describe_error(NULL, rc, detail, sizeof detail);
        res.cause = FW_DAQ_OPEN_ERROR;
    } else {
        (void)fatal_arm(ops, daq);
        if (o.rig_path != NULL && rig.estop_line >= 0 && ops->estop_tripped != NULL) {
            estop_src.ops = ops;
            estop_src.h = daq;
            extras.estop = estop_hook;
            sup_configure(&extras);
        }
        memset(&lc, 0, sizeof lc);
        lc.ops = ops;
        lc.daq = daq;
        lc.ctrl = ctrl;
        lc.ctrl_state = ctrl_state_storage();
        lc.ref.shape = o.shape;
        lc.ref.frequency_hz = o.frequency_hz;
        lc.ref.amplitude_m = o.amplitude_m;
        lc.ref.offset_m = LFJC_REF_OFFSET;
        lc.ref.T_s = LFJC_T_S;
        lc.ideal = o.ideal;
        lc.n_steps = n_steps;
        lc.T_s = LFJC_T_S;
        lc.paced = !o.fast;
        lc.period_ns = (long long)(LFJC_T_S * 1e9 + 0.5);
        lc.watchdog_timeout_s = FW_WATCHDOG_PERIODS * LFJC_T_S > FW_WATCHDOG_MIN_S
                                    ? FW_WATCHDOG_PERIODS * LFJC_T_S
                                    : FW_WATCHDOG_MIN_S;
        lc.log = &log;
        lc.max_consecutive_overruns = o.max_consecutive_overruns;
        lc.max_overruns = o.max_overruns;
        lc.gains = o.gains_path != NULL ? gains : NULL;
        lc.take_gains = o.gains_path != NULL ? take_gains : NULL;
        lc.reload_ctx = &reloader;
        loop_run(&lc, &res);
        if (res.daq_err != 0)
            ops->describe_error(daq, res.daq_err, detail, sizeof detail);
        else if (res.cause == FW_LOG_ERROR && __atomic_load_n(&log.write_errno, __ATOMIC_ACQUIRE) != 0)
            snprintf(detail, sizeof detail, "%s", strerror(__atomic_load_n(&log.write_errno, __ATOMIC_ACQUIRE)));
        else if (res.cause == FW_LOG_ERROR)
            snprintf(detail, sizeof detail, "the log writer fell %ld rows behind", RUNLOG_RING_ROWS);
        ops->close(daq);
        (void)fatal_arm(NULL, NULL);
    }

    gains_reloader_stop(&reloader);
    res.gains_reload_errors = __atomic_load_n(&reloader.errors, __ATOMIC_ACQUIRE);
    if (res.gains_reload_errors > 0)
        fprintf(stderr, "lfjc_fw: note: %ld gains reload(s) on SIGUSR1 failed, the gains before were kept: %s\n",
                res.gains_reload_errors, reloader.err);
    exit_code = fw_cause_exit_code(res.cause);
    if (res.cause == FW_COMPLETED || res.cause == FW_SIGINT || res.cause == FW_SIGTERM ||
        res.cause == FW_SIGHUP || (res.cause >= FW_SIGQUIT && res.cause <= FW_SIGPARENT))
        fprintf(stderr, "lfjc_fw: %s after %ld steps; overruns %ld, worst latency %lld ns\n",
                fw_cause_message(res.cause), res.steps, res.overruns, res.worst_latency_ns);
    else if (res.stop_step >= 0 && res.last_voltage == 0.0)
        fprintf(stderr, "lfjc_fw: stopped at step %ld (t = %.6f s): %s%s%s; 0 V written\n",
                res.stop_step, (double)res.stop_step * LFJC_T_S, fw_cause_message(res.cause),
                detail[0] ? ": " : "", detail);
    else if (res.stop_step >= 0)
        fprintf(stderr, "lfjc_fw: stopped at step %ld (t = %.6f s): %s%s%s; the 0 V write failed, the "
                "output may still be at %.4g V\n",
                res.stop_step, (double)res.stop_step * LFJC_T_S, fw_cause_message(res.cause),
                detail[0] ? ": " : "", detail, res.last_voltage);
    else
        fprintf(stderr, "lfjc_fw: %s%s%s%s\n", fw_cause_message(res.cause), detail[0] ? ": " : "",
                detail, res.last_voltage == 0.0 ? "" : "; the 0 V write failed");

    if (runlog_finish(&log, err, sizeof err) != 0) {
        fprintf(stderr, "lfjc_fw: %s\n", err);
        if (exit_code == 0)
            exit_code = fw_cause_exit_code(FW_LOG_ERROR);
    }
    memset(&sum, 0, sizeof sum);
    sum.config_sha256 = LFJC_CONFIG_SHA256;
    sum.manifest_sha256 = o.manifest_sha256 != NULL ? o.manifest_sha256 : LFJC_MANIFEST_SHA256;
    sum.backend = ops->name;
    sum.board = (ops->caps & DAQ_CAP_BOARD) ? (o.board != NULL ? o.board : ops->boards[0]) : NULL;
    sum.io_mode = (ops->caps & DAQ_CAP_BOARD) ? rig_io_mode_name(rig.io_mode) : NULL; /* the defaults without a profile */
    sum.controller = ctrl->name;
    sum.sensor = o.ideal ? "ideal" : "rig";
    sum.reference = o.reference;
    sum.frequency_hz = o.frequency_hz;
    sum.amplitude_m = o.amplitude_m;
    sum.offset_m = LFJC_REF_OFFSET;
    sum.fault = o.fault_text;
    sum.T_s = LFJC_T_S;
    sum.duration_s = o.duration_s;
    sum.steps = res.steps;
    sum.stop_step = res.stop_step;
    sum.overruns = res.overruns;
    sum.worst_latency_ns = res.worst_latency_ns;
    sum.paced = !o.fast;
    sum.realtime = realtime;
    sum.wall_time_s = res.wall_time_s;
    sum.last_voltage = res.last_voltage;
    sum.exit_reason = fw_cause_name(res.cause);
    sum.exit_code = exit_code;
    sum.detail = detail[0] ? detail : NULL;
    sum.ndiag = ctrl->ndiag;
    sum.diag_names = ctrl->diag_names;
    sum.full_precision = o.full_precision;
    sum.skipped_periods = res.skipped_periods;
    sum.gains = o.gains_path != NULL ? gains : NULL;
    sum.np = ctrl->np;
    sum.gains_reloads = res.gains_reloads;
    sum.gains_reload_errors = res.gains_reload_errors;
    sum.last_reload_step = res.last_reload_step;
    sum.param_names = ctrl->param_names;
    sum.structure_sha256 = ctrl->structure_sha256;
    sum.max_consecutive_overruns = o.max_consecutive_overruns;
    sum.max_overruns = o.max_overruns;
    sum.latency_samples = res.latency_samples;
    sum.latency_p50_us = res.latency_p50_us;
    sum.latency_p99_us = res.latency_p99_us;
    sum.latency_max_us = res.latency_max_us;
    sum.scenario_name = o.scenario_path != NULL ? scenario.name : NULL;
    sum.scenario_sha256 = o.scenario_path != NULL && scenario.sha256[0] ? scenario.sha256 : NULL;
    if (runlog_write_summary(o.log_path, &sum, err, sizeof err) != 0) {
        fprintf(stderr, "lfjc_fw: %s\n", err);
        if (exit_code == 0)
            exit_code = fw_cause_exit_code(FW_LOG_ERROR);
    }
    runlog_free(&log);
    return exit_code;
}
