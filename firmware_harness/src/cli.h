/* Command line of lfjc_fw. Parsing checks syntax and ranges only; whether a backend
 * supports an option is checked against its ops table afterwards (main.c). */
#ifndef LFJC_FW_CLI_H
#define LFJC_FW_CLI_H

#include <stddef.h>

#include "daq.h"
#include "loop.h"

typedef struct {
    const char *daq;
    const char *board;      /* NULL: backend default */
    const char *controller;
    const char *reference;  /* "square" | "sine" */
    ref_shape shape;
    double frequency_hz;    /* default LFJC_REF_FREQUENCY */
    double amplitude_m;     /* default LFJC_REF_AMPLITUDE */
    double duration_s;
    const char *log_path;
    int fast;
    int ideal;              /* --sensor ideal */
    daq_fault fault;
    const char *fault_text; /* as given, for the summary */
    const char *manifest_sha256;
    int full_precision;     /* --log-precision full: %.17g in every column */
    const char *scenario_path; /* --scenario FILE (sim only), or NULL */
    long max_consecutive_overruns; /* --max-consecutive-overruns N (0: no limit) */
    long max_overruns;             /* --max-overruns M (0: no limit) */
    /* --fault latency@STEP:US[:EVERY] (sim only): each write of sample STEP, STEP + EVERY, ...
     * takes US microseconds more. latency_us 0: none. */
    long latency_step, latency_us, latency_every;
    const char *gains_path;        /* --gains FILE, or NULL */
    long parent_pid;               /* --stop-with-parent PID (0: not given) */
    int help;
    /* Rig bring-up and profile (rig_check.c, rig_profile.h) */
    const char *rig_path;   /* --rig FILE: wiring, I/O mode, calibration; NULL: defaults */
    int mode;               /* FW_MODE_RUN | FW_MODE_CHECK (--check) | FW_MODE_HOME (--home) */
    const char *report_path; /* --report FILE.json (check, home) */
    double pulse_volts;     /* --pulse-volts, default 1 (the gain pulse is twice it) */
    double pulse_s;         /* --pulse-duration, default 0.2 */
    double max_displacement_m; /* --max-displacement, default 0.05 */
    double scale_tolerance; /* --scale-tolerance, default 3 */
    double gain_tolerance;  /* --gain-tolerance, default 0.2: |gain ratio - 1| allowed */
    int home_end_stop;      /* --home-method end_stop (default centre) */
    double half_travel_m;   /* --half-travel: end stop to centre, m (required with end_stop) */
    double home_volts;      /* --home-volts: drive towards the end stop, V (default 0.6) */
} fw_options;

enum { FW_MODE_RUN = 0, FW_MODE_CHECK, FW_MODE_HOME };
/* Defaults of the overrun policy: 10 in a row is the watchdog's window (10 periods) without
 * a sample on time; 1000 in all, 1 s of lost samples at 1 kHz. */
#define FW_DEFAULT_MAX_CONSECUTIVE_OVERRUNS 10
#define FW_DEFAULT_MAX_OVERRUNS 1000

/* Returns 0, or -1 with a one-line message (naming the option) in err. */
int cli_parse(int argc, char **argv, fw_options *o, char *err, size_t errlen);
void cli_usage(void);

#endif
