/* Run log: CSV rows kept in a buffer allocated (and pre-faulted) before the loop and
 * written after it, plus the JSON sidecar <log>.json. Both files appear under their
 * final names only complete: written to a temporary name, then renamed. */
#ifndef LFJC_FW_RUNLOG_H
#define LFJC_FW_RUNLOG_H

#include <stddef.h>
#include <stdio.h>

#define RUNLOG_FIXED_COLS 7 /* t,r,x_c,x_jc,v_c,v_jc,u */

typedef struct {
    double *rows;
    long cap, n;
    int ncols;
    int ndiag;
    const char *const *diag_names;
    FILE *tmp;
    char *path, *tmp_path;
} runlog;

/* Creates the temporary CSV file and the row buffer. Returns 0, or -1 with err set. */
int runlog_open(runlog *l, const char *path, long cap, int ndiag, const char *const *diag_names,
                char *err, size_t errlen);
/* The next row to fill (ncols doubles), or NULL when full; no stdio, no allocation. */
double *runlog_next_row(runlog *l);
/* Writes the header and the rows, syncs and renames. Returns 0, or -1 with err set. */
int runlog_finish(runlog *l, char *err, size_t errlen);
void runlog_free(runlog *l);

typedef struct {
    const char *config_sha256;
    const char *manifest_sha256; /* NULL: unknown */
    const char *backend;
    const char *board; /* NULL for backends without boards */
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
} run_summary;

/* Writes <csv_path>.json. Returns 0, or -1 with err set. */
int runlog_write_summary(const char *csv_path, const run_summary *s, char *err, size_t errlen);

#endif
