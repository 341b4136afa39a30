/* io_mode = board_clocked over the HIL test double (whole program): the loop runs on the
 * board's clock (a reader-writer task on HARDWARE_CLOCK_0 at 1/T_s, one
 * hil_task_read_write per sample, no host sleep), a late reader's lost samples drive the
 * overrun policy, and every exit (completed, overrun, DAQ fault, SIGTERM, SIGSEGV) stops and
 * deletes the task before the 0 V write. Reads the double's call trace. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "lfjc_api.h"
#include "test_util.h"

static const char *fw, *tmp;
static int passed;

typedef struct {
    long calls, host_reads;       /* host_reads: hil_read_encoder, hil_read, hil_read_write */
    long task_rw, task_starts;
    double start_freq;
    int clock, task_running, task_exists;
    long overflows, samples, underflows;
    double output_volts, last_written;
    /* the calls from hil_task_stop on (at most 16) */
    char tail[16][64];
    double tail_arg[16];
    int ntail;
    int write_while_running; /* a hil_write_analog between hil_task_start and hil_task_stop */
} trace;

static int read_trace(const char *path, trace *t)
{
    FILE *f = fopen(path, "r");
    char line[256], name[64];
    double arg;
    int running = 0, stopped = 0;
    memset(t, 0, sizeof *t);
    if (f == NULL)
        return -1;
    while (fgets(line, sizeof line, f) != NULL) {
        if (line[0] == '#') {
            char key[64];
            double v;
            if (sscanf(line, "# %63s %lf", key, &v) == 2) {
                if (strcmp(key, "task_clock") == 0) t->clock = (int)v;
                else if (strcmp(key, "task_running_at_close") == 0) t->task_running = (int)v;
                else if (strcmp(key, "task_exists_at_close") == 0) t->task_exists = (int)v;
                else if (strcmp(key, "task_overflows") == 0) t->overflows = (long)v;
                else if (strcmp(key, "task_samples") == 0) t->samples = (long)v;
                else if (strcmp(key, "task_output_underflows") == 0) t->underflows = (long)v;
                else if (strcmp(key, "output_volts") == 0) t->output_volts = v;
                else if (strcmp(key, "last_written_volts") == 0) t->last_written = v;
            }
            continue;
        }
        if (sscanf(line, "%63s %lf", name, &arg) != 2)
            continue;
        t->calls++;
        if (strcmp(name, "hil_read_encoder") == 0 || strcmp(name, "hil_read") == 0 ||
            strcmp(name, "hil_read_write") == 0)
            t->host_reads++;
        if (strcmp(name, "hil_task_read_write") == 0)
            t->task_rw++;
        if (strcmp(name, "hil_task_start") == 0) {
            t->task_starts++;
            t->start_freq = arg;
            running = 1;
        }
        if (strcmp(name, "hil_task_stop") == 0) {
            running = 0;
            stopped = 1;
        }
        if (running && strcmp(name, "hil_write_analog") == 0)
            t->write_while_running = 1;
        if (stopped && t->ntail < 16) {
            strcpy(t->tail[t->ntail], name);
            t->tail_arg[t->ntail] = arg;
            t->ntail++;
        }
    }
    fclose(f);
    return 0;
}

/* The end every exit must have: task stopped, deleted, 0 V, watchdog stopped, closed. */
static int ends_stop_delete_zero(const trace *t)
{
    static const char *const want[5] = {"hil_task_stop", "hil_task_delete", "hil_write_analog",
                                        "hil_watchdog_stop", "hil_close"};
    int i;
    if (t->ntail != 5)
        return 0;
    for (i = 0; i < 5; i++)
        if (strcmp(t->tail[i], want[i]) != 0)
            return 0;
    return t->tail_arg[2] == 0.0 && t->output_volts == 0.0 && !t->task_running && !t->task_exists;
}

static const char *profile_path(void)
{
    static char path[2048];
    FILE *f;
    tu_path(path, sizeof path, tmp, "board_clocked.rig");
    f = fopen(path, "w");
    if (f == NULL)
        return NULL;
    fprintf(f, "board=q8_usb\nio_mode=board_clocked\nencoder_offsets=0,0\n");
    fclose(f);
    return path;
}

typedef struct {
    int rc;
    trace t;
    char *json, *err;
    long rows;
    double *data;
    int ncols;
    char *header;
} result;

static void build_argv(char **a, const char *name, const char *duration, char *const extra[], char *log_path,
                       size_t len)
{
    int n, i;
    tu_path(log_path, len, tmp, name);
    tu_remove_run(log_path);
    n = tu_fw_argv(a, fw, "quanser", "lqr", "square", duration, log_path);
    a[n++] = "--rig";
    a[n++] = (char *)profile_path();
    for (i = 0; extra != NULL && extra[i] != NULL; i++)
        a[n++] = extra[i];
    a[n] = NULL;
}

static void collect(result *r, const char *log_path)
{
    char p[2200];
    snprintf(p, sizeof p, "%s.json", log_path);
    r->json = tu_read_file(p);
    snprintf(p, sizeof p, "%s.stderr", log_path);
    r->err = tu_read_file(p);
    snprintf(p, sizeof p, "%s.trace", log_path);
    if (read_trace(p, &r->t) != 0)
        r->t.calls = -1;
    r->rows = tu_read_csv(log_path, &r->header, &r->data, &r->ncols);
}

static void run(result *r, const char *name, const char *duration, char *const extra[], const char *rig_env,
                const char *fail_env)
{
    char log_path[2048], err_path[2100], env_trace[2200], env_rig[600], env_fail[600];
    char *a[40], *env[4];
    int ne = 0;
    memset(r, 0, sizeof *r);
    build_argv(a, name, duration, extra, log_path, sizeof log_path);
    snprintf(err_path, sizeof err_path, "%s.stderr", log_path);
    snprintf(env_trace, sizeof env_trace, "LFJC_HIL_TEST_DOUBLE_TRACE=%s.trace", log_path);
    env[ne++] = env_trace;
    if (rig_env != NULL) {
        snprintf(env_rig, sizeof env_rig, "LFJC_HIL_TEST_DOUBLE_RIG=%s", rig_env);
        env[ne++] = env_rig;
    }
    if (fail_env != NULL) {
        snprintf(env_fail, sizeof env_fail, "LFJC_HIL_TEST_DOUBLE_FAIL=%s", fail_env);
        env[ne++] = env_fail;
    }
    env[ne] = NULL;
    r->rc = tu_run(a, env, err_path);
    collect(r, log_path);
}

static void free_result(result *r)
{
    free(r->json);
    free(r->err);
    free(r->data);
    free(r->header);
}

static double num(const result *r, const char *key)
{
    double v = NAN;
    if (tu_json_number(r->json, key, &v) != 0)
        return NAN;
    return v;
}

static int reason_is(const result *r, const char *want)
{
    char s[64] = "";
    return tu_json_string(r->json, "exit_reason", s, sizeof s) == 0 && strcmp(s, want) == 0;
}

static int late_column(const result *r)
{
    /* the "late" column: periods skipped before the row */
    const char *h = r->header;
    int col = 0;
    const char *p;
    if (h == NULL)
        return -1;
    for (p = h; *p; p++) {
        if (strncmp(p, "late", 4) == 0 && (p == h || p[-1] == ',') && (p[4] == ',' || p[4] == '\0' || p[4] == '\n'))
            return col;
        if (*p == ',')
            col++;
    }
    return -1;
}

static void test_paced_by_the_task(void)
{
    result r;
    const double duration = 1.0;
    double wall, steps, skipped;
    run(&r, "bc_normal.csv", "1.0", NULL, NULL, NULL);
    steps = num(&r, "steps");
    skipped = num(&r, "skipped_periods");
    wall = num(&r, "wall_time_s");
    CHECK(r.rc == 0 && reason_is(&r, "completed"), "normal: exit %d: %s", r.rc, r.err ? r.err : "");
    CHECK(r.t.calls > 0, "normal: no trace");
    CHECK(r.t.task_starts == 1 && r.t.clock == 0, "normal: %ld task starts on clock %d (HARDWARE_CLOCK_0 = 0)",
          r.t.task_starts, r.t.clock);
    CHECK(fabs(r.t.start_freq - 1.0 / LFJC_T_S) < 1e-9, "normal: task at %g Hz, T_s says %g", r.t.start_freq,
          1.0 / LFJC_T_S);
    CHECK(r.t.host_reads == 0, "normal: %ld immediate reads besides the task", r.t.host_reads);
    CHECK(r.t.task_rw == (long)steps && r.rows == (long)steps, "normal: %ld task reads, %g steps, %ld rows",
          r.t.task_rw, steps, r.rows);
    /* Every sample was read or counted as skipped (a loss past the end is not a skip). */
    CHECK(steps + skipped <= duration / LFJC_T_S && steps + skipped >= duration / LFJC_T_S - 5, "normal: %g steps + %g skipped != %g samples", steps, skipped,
          duration / LFJC_T_S);
    /* Paced by the board: the run lasts the duration, and the host never slept to a deadline. */
    CHECK(wall > 0.95 * duration && wall < 1.5 * duration, "normal: wall time %g s for %g s", wall, duration);
    CHECK(num(&r, "worst_latency_ns") == 0.0, "normal: host wake-up latency %g ns: the host paced too",
          num(&r, "worst_latency_ns"));
    CHECK(num(&r, "samples") == steps && num(&r, "p50") > 0.0 && num(&r, "max") >= num(&r, "p99"),
          "normal: latency summary samples %g p50 %g p99 %g max %g", num(&r, "samples"), num(&r, "p50"),
          num(&r, "p99"), num(&r, "max"));
    CHECK(!r.t.write_while_running, "normal: an immediate analog write while the task ran");
    /* Primed with 0 V before the start, the first sample has a command to write; later a
     * sample finds none only when the loop missed the period before it. */
    CHECK(r.t.underflows <= (long)skipped, "normal: %ld samples without a command, %g skipped", r.t.underflows,
          skipped);
    CHECK(ends_stop_delete_zero(&r.t), "normal: does not end task stop -> delete -> 0 V -> close");
    CHECK(num(&r, "last_voltage") == 0.0, "normal: last_voltage %g", num(&r, "last_voltage"));
    passed++;
    free_result(&r);
}

static void test_late_reader_stops_at_the_count(void)
{
    /* From sample 200 on, every read returns 3 periods late: each cycle loses samples. */
    char rig[128];
    char *consec[] = {"--max-consecutive-overruns", "5", "--max-overruns", "0", NULL};
    char *total[] = {"--max-consecutive-overruns", "0", "--max-overruns", "7", NULL};
    result r;
    int col, i, flagged = 0;
    snprintf(rig, sizeof rig, "latency_us=%ld,late_from=200", (long)(3.0 * LFJC_T_S * 1e6));
    run(&r, "bc_late_consec.csv", "2.0", consec, rig, NULL);
    CHECK(reason_is(&r, "overrun"), "late: exit %d, %s", r.rc, r.err ? r.err : "");
    /* 5 in a row from sample 200; a host late by itself before that adds to the total only */
    CHECK(num(&r, "overruns") >= 5.0 && num(&r, "overruns") < 10.0, "late: stopped after %g overruns, policy says 5 in a row",
          num(&r, "overruns"));
    CHECK(num(&r, "skipped_periods") >= 5.0, "late: %g skipped periods", num(&r, "skipped_periods"));
    CHECK(num(&r, "stop_step") > 200.0 && num(&r, "stop_step") < 240.0, "late: stop at step %g",
          num(&r, "stop_step"));
    CHECK(num(&r, "last_voltage") == 0.0, "late: last_voltage %g", num(&r, "last_voltage"));
    CHECK(ends_stop_delete_zero(&r.t), "late: does not end task stop -> delete -> 0 V -> close");
    col = late_column(&r);
    for (i = 0; col >= 0 && i < r.rows; i++)
        if (r.data[(long)i * r.ncols + col] > 0)
            flagged++;
    CHECK(col >= 0 && flagged == (int)num(&r, "overruns") - 1,
          "late: %d rows flagged late for %g overruns (the last one stops before its row)", flagged, num(&r, "overruns"));
    passed++;
    free_result(&r);

    run(&r, "bc_late_total.csv", "2.0", total, rig, NULL);
    CHECK(reason_is(&r, "overrun") && num(&r, "overruns") == 7.0, "late total: %g overruns, exit %d: %s",
          num(&r, "overruns"), r.rc, r.err ? r.err : "");
    CHECK(ends_stop_delete_zero(&r.t), "late total: does not end task stop -> delete -> 0 V -> close");
    passed++;
    free_result(&r);
}

static void test_error_mode_fallback(void)
{
    /* A card that refuses the overwrite mode: the first lost sample fails the read. */
    char rig[128];
    result r;
    snprintf(rig, sizeof rig, "latency_us=%ld,late_from=200", (long)(3.0 * LFJC_T_S * 1e6));
    run(&r, "bc_errmode.csv", "2.0", NULL, rig, "hil_task_set_buffer_overflow_mode@0");
    CHECK(reason_is(&r, "daq_read_error") && r.err != NULL && strstr(r.err, "task buffer overflow") != NULL,
          "error mode: exit %d: %s", r.rc, r.err ? r.err : "");
    CHECK(num(&r, "stop_step") < 210.0 && num(&r, "overruns") == 0.0, /* a host late by itself may stop it earlier */
          "error mode: stop at %g with %g overruns", num(&r, "stop_step"), num(&r, "overruns"));
    CHECK(ends_stop_delete_zero(&r.t), "error mode: does not end task stop -> delete -> 0 V -> close");
    passed++;
    free_result(&r);
}

static void test_fault_ends_at_zero(void)
{
    result r;
    run(&r, "bc_fault.csv", "1.0", NULL, NULL, "hil_task_read_write@100");
    /* the 100th task read fails; periods the host itself missed before it move the step on */
    CHECK(reason_is(&r, "daq_read_error") && num(&r, "stop_step") == 100.0 + num(&r, "skipped_periods"),
          "fault: exit %d: %s (skipped %g)", r.rc, r.err ? r.err : "", num(&r, "skipped_periods"));
    CHECK(ends_stop_delete_zero(&r.t), "fault: does not end task stop -> delete -> 0 V -> close");
    passed++;
    free_result(&r);
    /* A task the card cannot create: the open fails, the card is still closed at 0 V. */
    run(&r, "bc_create.csv", "1.0", NULL, NULL, "hil_task_create_reader_writer@0");
    CHECK(reason_is(&r, "daq_open_error"), "create: exit %d: %s", r.rc, r.err ? r.err : "");
    CHECK(r.t.calls > 0 && r.t.output_volts == 0.0 && r.t.last_written == 0.0 && r.t.task_starts == 0,
          "create: card not left at 0 V");
    passed++;
    free_result(&r);
}

static void test_sigterm_ends_at_zero(void)
{
    char log_path[2048], err_path[2100], env_trace[2200];
    char *a[40], *env[2];
    struct timespec d = {0, 400000000L};
    result r;
    pid_t pid;
    memset(&r, 0, sizeof r);
    build_argv(a, "bc_sigterm.csv", "10.0", NULL, log_path, sizeof log_path);
    snprintf(err_path, sizeof err_path, "%s.stderr", log_path);
    snprintf(env_trace, sizeof env_trace, "LFJC_HIL_TEST_DOUBLE_TRACE=%s.trace", log_path);
    env[0] = env_trace;
    env[1] = NULL;
    pid = tu_spawn(a, env, err_path);
    CHECK(pid > 0, "sigterm: could not start");
    if (pid <= 0)
        return;
    nanosleep(&d, NULL);
    kill(pid, SIGTERM);
    r.rc = tu_wait(pid);
    collect(&r, log_path);
    CHECK(r.rc == 143 && reason_is(&r, "sigterm"), "sigterm: exit %d: %s", r.rc, r.err ? r.err : "");
    CHECK(num(&r, "steps") > 50 && num(&r, "steps") < 5000, "sigterm: %g steps before the signal", num(&r, "steps"));
    CHECK(ends_stop_delete_zero(&r.t), "sigterm: does not end task stop -> delete -> 0 V -> close");
    passed++;
    free_result(&r);
}

static void test_crash_stops_the_task_first(void)
{
    result r;
    run(&r, "bc_crash.csv", "1.0", NULL, "crash_at=300", NULL);
    /* The fatal-signal path: task stopped, then its one 0 V write (which writes the trace). */
    CHECK(r.t.calls > 0 && r.t.ntail >= 2 && strcmp(r.t.tail[0], "hil_task_stop") == 0 &&
              strcmp(r.t.tail[1], "hil_write_analog") == 0 && r.t.tail_arg[1] == 0.0 && r.t.output_volts == 0.0,
          "crash: the fatal-signal path did not stop the task and write 0 V (rc %d)", r.rc);
    passed++;
    free_result(&r);
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s LFJC_FW_HIL_DOUBLE TMPDIR\n", argv[0]);
        return 2;
    }
    fw = argv[1];
    tmp = argv[2];
    test_paced_by_the_task();
    test_late_reader_stops_at_the_count();
    test_fault_ends_at_zero();
    test_error_mode_fallback();
    test_sigterm_ends_at_zero();
    test_crash_stops_the_task_first();
    return tu_finish("test_board_clocked", passed);
}
