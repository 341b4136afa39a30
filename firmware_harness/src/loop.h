/* The fixed-rate control loop: read -> convert -> filter -> supervise -> control ->
 * write -> reload, once per sample, with nothing but arithmetic and DAQ calls inside
 * the cycle. Whatever ends it, its last DAQ write is 0 V. */
#ifndef LFJC_FW_LOOP_H
#define LFJC_FW_LOOP_H

#include "controllers.h"
#include "daq.h"
#include "refsig.h"
#include "runlog.h"
#include "supervisor.h"


typedef struct {
    const daq_ops *ops;
    daq_handle *daq;
    const ctrl_adapter *ctrl;
    void *ctrl_state;
    ref_config ref;
    int ideal;            /* read_state instead of encoders + velocity filter */
    long n_steps;
    double T_s;           /* control period the generated code was built for */
    int paced;
    long long period_ns;  /* wall-clock pacing period; T_s except in the benchmark */
    double watchdog_timeout_s;
    runlog *log;
    /* Overrun policy (paced runs): stop at 0 V after this many overruns in a row, or this
     * many in all (values < 1: no limit). */
    long max_consecutive_overruns;
    long max_overruns;
    /* Live gains: non-NULL runs the controller's _init_p/_step_p with these (ctrl->np). */
    lfjc_real *gains;
    /* With gains: between two samples, take_gains() copies gains a reload has made ready
     * (1) or has none (0); it never blocks and never reads a file (gains_reloader_take).
     * NULL: no reloading. */
    int (*take_gains)(void *ctx, lfjc_real *p);
    void *reload_ctx;
} loop_config;

/* Read-compute-write latency histogram: 0.1 us bins up to 10 ms, the last one open-ended. */
#define LOOP_LATENCY_BINS 100000L
#define LOOP_LATENCY_BIN_US 0.1

typedef struct {
    fw_cause cause;
    int daq_err;          /* backend error code behind a DAQ cause, else 0 */
    long steps;           /* samples executed (each has a log row) */
    long stop_step;       /* sample at which a stop cause was raised, or -1 */
    long overruns;
    long skipped_periods;  /* periods skipped after overruns (no sample, no row) */
    long long worst_latency_ns;
    /* Read-compute-write time per sample (from before the read to after the write), us:
     * median and 99th percentile (upper edges of 0.1 us bins; the largest value when the
 * quantile is beyond 10 ms), the largest exactly. */
    long gains_reloads, gains_reload_errors;
    long last_reload_step;   /* the first sample run with the reloaded gains, or -1 */
    long latency_samples;
    double latency_p50_us, latency_p99_us, latency_max_us;
    double last_voltage;  /* argument of the last successful write */
    double wall_time_s;
} loop_result;

void loop_run(const loop_config *c, loop_result *res);

#endif
