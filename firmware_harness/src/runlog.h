/* Run log: the CSV streamed to disk while the run goes on, plus the JSON sidecar
 * <log>.json.
 *
 * The loop puts each row into a fixed ring of RUNLOG_RING_ROWS rows (allocated and
 * pre-faulted before the loop; no stdio, no allocation, no lock, no system call on the
 * loop's side). A writer thread, started at open with normal scheduling and every signal
 * blocked, formats the rows and writes them to the temporary file. Memory is bounded by
 * the ring whatever the run's length, and a stop at any time (signal, fault, end) keeps
 * every row logged so far: runlog_finish drains the ring, syncs and renames.
 *
 * Both files appear under their final names only complete: written to <name>.tmp.<pid>
 * beside them, then renamed. On every path through runlog_finish/runlog_free the
 * temporary file is either renamed or removed. */
#ifndef LFJC_FW_RUNLOG_H
#define LFJC_FW_RUNLOG_H

#include <pthread.h>
#include <stddef.h>
#include <stdio.h>

#include "lfjc_api.h"
#include "lfjc_log_schema.h"

/* The schema's fixed columns (generated_c/lfjc_log_schema.h): t,r,y_x_c,y_x_jc,y_v_c,y_v_jc,u,
 * measured values; then the controller's diagnostics. */
#define RUNLOG_FIXED_COLS LFJC_LOG_NFIXED
/* About 16 s at 1 kHz: the writer may stall that long (a slow disk) before the loop notices. */
#define RUNLOG_RING_ROWS 16384L

typedef struct {
    double *ring;     /* RUNLOG_RING_ROWS x ncols */
    long cap;         /* rows the run may log at most */
    long n;           /* rows handed out to the loop (row i lives in slot i % RUNLOG_RING_ROWS) */
    int ncols;
    int ndiag;
    const char *const *diag_names;
    /* When the ring is full: 1 (default) waits for the writer (unpaced runs); 0 drops the
     * row and marks the log failed, so that a paced loop never blocks on the disk. */
    int wait_when_full;
    int discard;      /* opened without a path: rows overwrite the ring, nothing is written */
    int full_precision; /* 1: every column %.17g (round-trips doubles); 0: the schema's formats */
    FILE *tmp;
    char *iobuf;      /* stdio buffer of tmp */
    char *path, *tmp_path;
    /* Shared with the writer thread; accessed with atomic builtins only. */
    long published;   /* rows complete and handed to the writer */
    long consumed;    /* rows the writer is done with (slots free again) */
    int closing;      /* set by finish/free: write what is published, then exit */
    int write_errno;  /* first I/O error of the writer, or 0 */
    int dropped;      /* a row was lost because the ring was full */
    pthread_t writer;
    int writer_running;
} runlog;

/* Creates the temporary CSV file (with the header), the ring and the writer thread.
 * Returns 0, or -1 with err set (and nothing left on disk). With path NULL the rows are
 * discarded: no file, no thread (the benchmark, which times the loop, not the disk). */
int runlog_open(runlog *l, const char *path, long cap, int ndiag, const char *const *diag_names,
                char *err, size_t errlen);
/* Same, with full_precision as above (runlog_open: the schema's formats). */
int runlog_open_ex(runlog *l, const char *path, long cap, int ndiag, const char *const *diag_names,
                   int full_precision, char *err, size_t errlen);
/* The next row to fill (ncols doubles), or NULL when the row cannot be logged (cap
 * reached, or the ring full with wait_when_full 0). The row must be filled before the
 * next call: it is handed to the writer then (or at finish). */
double *runlog_next_row(runlog *l);
/* Non-zero once the log can no longer be complete (a row dropped or a write failed):
 * the loop stops the run on it. Cheap: two atomic loads. */
int runlog_failed(const runlog *l);
/* Hands over the last row, waits for the writer, syncs and renames. Returns 0, or -1
 * with err set (the temporary file removed). */
int runlog_finish(runlog *l, char *err, size_t errlen);
/* Stops the writer if finish was not called and removes the temporary file; frees. */
void runlog_free(runlog *l);

typedef struct {
    const char *config_sha256;
    const char *manifest_sha256; /* NULL: unknown */
    const char *backend;
    const char *board; /* NULL for backends without boards */
    const char *io_mode; /* [rig].io_mode of a board run ("split": the measured latency is the
                          * delay; "read_write", "board_clocked": one sample), NULL otherwise */
    const char *controller;
    const char *sensor;
    const char *reference;
    double frequency_hz, amplitude_m, offset_m;
    const char *fault; /* "KIND@STEP" or NULL */
    double T_s, duration_s;
    long steps, overruns;
    long stop_step; /* sample of a stop cause, or -1 */
    long long worst_latency_ns;
    int paced;
    const char *realtime;
    double wall_time_s;
    double last_voltage;
    const char *exit_reason;
    int exit_code;
    const char *detail; /* backend error text, or NULL */
    int ndiag;          /* diagnostics after the fixed columns, named by diag_names */
    const char *const *diag_names;
    int full_precision; /* the log's number format: %.17g everywhere, else the schema's */
    const char *scenario_name;   /* --scenario: its name, else NULL */
    long skipped_periods, max_consecutive_overruns, max_overruns;
    /* Live gains used (np of them, named by param_names), or NULL: the built-in ones. */
    const lfjc_real *gains;
    int np;
    const char *const *param_names;
    const char *structure_sha256;
    long gains_reloads, gains_reload_errors, last_reload_step;
    long latency_samples;
    double latency_p50_us, latency_p99_us, latency_max_us;
    const char *scenario_sha256; /* and the scenario TOML's SHA-256 */
} run_summary;

/* s as a JSON string (quotes, backslashes escaped, control characters as \u00XX; NULL as
 * null): the one JSON string writer of the harness (the sidecar, the rig reports). */
void runlog_json_string(FILE *f, const char *s);

/* A temporary file beside a target: ``tmpl`` ends in XXXXXX, replaced in place (mkstemp:
 * O_EXCL, never follows a planted name); mode 0666 less the umask. NULL and errno on failure. */
FILE *runlog_open_tmp(char *tmpl);

/* Writes <csv_path>.json. Returns 0, or -1 with err set. */
int runlog_write_summary(const char *csv_path, const run_summary *s, char *err, size_t errlen);

#endif
