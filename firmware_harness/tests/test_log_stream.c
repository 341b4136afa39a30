/* The run log is streamed to disk while the run goes on, with memory bounded whatever
 * the duration; a stop signal at any time keeps every row so far as a complete CSV, the
 * summary says so, and no temporary file is left.
 *
 * 1. An unpaced run of 1e8 samples (a log of ~60 GB, far beyond any in-memory buffer):
 *    rows reach the temporary file while it runs, its peak resident memory stays small,
 *    and SIGTERM ends it with a complete log of every sample run.
 * 2. A paced run: rows reach the disk during the run (the file grows), SIGINT keeps them.
 * 3. Two stop signals in a row (a Ctrl-C the process group got, then a forwarded copy of
 *    another signal): the first is the one reported, and the stop is still clean. */
#define _POSIX_C_SOURCE 200809L
#include <glob.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "test_util.h"

#define MAX_PEAK_KB 32768L /* 32 MB; the ring is ~3.5 MB for agdi */

static long file_size(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 ? (long)st.st_size : -1;
}

static void sleep_ms(long ms)
{
    struct timespec d;
    d.tv_sec = ms / 1000;
    d.tv_nsec = (ms % 1000) * 1000000L;
    nanosleep(&d, NULL);
}

/* Polls (every 10 ms, up to 20 s) until path holds at least min_bytes. */
/* Size of the first file matching the glob pattern ``pat`` (-1: none). */
static long pattern_size(const char *pat)
{
    glob_t g;
    long n = -1;
    if (glob(pat, 0, NULL, &g) == 0) {
        n = file_size(g.gl_pathv[0]);
        globfree(&g);
    }
    return n;
}

/* Waits until a file matching ``pat`` holds min_bytes (the harness's temporary log,
 * <log>.tmp.<pid>.XXXXXX: its random part is not known beforehand). */
static int wait_for_bytes(const char *pat, long min_bytes)
{
    int i;
    for (i = 0; i < 2000; i++) {
        if (pattern_size(pat) >= min_bytes)
            return 0;
        sleep_ms(10);
    }
    return -1;
}

static long peak_rss_kb(pid_t pid)
{
    char path[64], line[256];
    long kb = -1;
    FILE *f;
    snprintf(path, sizeof path, "/proc/%ld/status", (long)pid);
    f = fopen(path, "r");
    if (f == NULL)
        return -1;
    while (fgets(line, sizeof line, f) != NULL)
        if (strncmp(line, "VmHWM:", 6) == 0)
            kb = strtol(line + 6, NULL, 10);
    fclose(f);
    return kb;
}

/* The 0-based field of `name` in a CSV header line (up to its '\n'), or -1. */
static int header_field(const char *line, const char *nl, const char *name)
{
    size_t n = strlen(name);
    const char *q = line;
    int f = 0;
    while (q < nl) {
        const char *e = memchr(q, ',', (size_t)(nl - q));
        if (e == NULL)
            e = nl;
        if ((size_t)(e - q) == n && strncmp(q, name, n) == 0)
            return f;
        q = e + 1;
        f++;
    }
    return -1;
}

/* Every line ends in '\n' and has the header's number of fields; t rises by one step per
 * row, or by 1 + late steps after periods the overrun policy skipped (the row's `late`
 * column, firmware_harness/README.md). Returns the data rows, or -1; *late_rows counts the
 * rows after skipped periods. */
static long strict_csv_rows(const char *path, long *late_rows)
{
    char *text = tu_read_file(path), *line, *nl, *q;
    long rows = -1; /* the header is line -1 */
    int cols = -1, c, late_col = -1;
    double t, t_prev = 0.0, dt = 0.0, late, step;
    *late_rows = 0;
    if (text == NULL || text[0] == '\0' || text[strlen(text) - 1] != '\n') {
        free(text);
        return -1;
    }
    for (line = text; *line; line = nl + 1, rows++) {
        nl = strchr(line, '\n');
        for (c = 1, q = line; q < nl; q++)
            c += *q == ',';
        if (cols < 0) {
            cols = c;
            late_col = header_field(line, nl, "late");
            continue;
        }
        t = strtod(line, &q);
        late = 0.0;
        if (late_col > 0) {
            const char *f = line;
            int k;
            for (k = 0; k < late_col && f != NULL && f < nl; k++) {
                f = memchr(f, ',', (size_t)(nl - f));
                if (f != NULL)
                    f++;
            }
            late = f != NULL && f < nl ? strtod(f, NULL) : -1.0;
        }
        step = (t - t_prev) / (1.0 + late);
        if (c != cols || q == line || *q != ',' || late < 0.0 ||
            (rows == 1 && !(step > 0.0)) ||
            (rows > 1 && (step < 0.5 * dt || step > 1.5 * dt))) {
            free(text);
            return -1;
        }
        if (rows == 1)
            dt = step;
        *late_rows += late > 0.0;
        t_prev = t;
    }
    free(text);
    return rows;
}

static int no_temporaries(const char *log_path, pid_t pid)
{
    char a[2200], b[2200];
    snprintf(a, sizeof a, "%s.tmp.%ld*", log_path, (long)pid);
    snprintf(b, sizeof b, "%s.json.tmp.%ld*", log_path, (long)pid);
    return pattern_size(a) < 0 && pattern_size(b) < 0;
}

/* Starts a run, waits until its temporary log holds min_bytes, optionally records its
 * peak memory, sends the signals and checks the end. */
static int interrupted_run(const char *fw, const char *tmp, const char *name, const char *duration,
                           int fast, long min_bytes, const int *sigs, int nsig, const char *reason,
                           int code, long *peak_kb, const char *const *extra)
{
    char log_path[2048], err_path[2100], json_path[2100], tmp_log[2200], s[64], *json;
    char *a[24];
    double steps = -1, v = -1;
    long rows, late_rows = 0;
    int n, rc, i, good = 1;
    pid_t pid;
    tu_path(log_path, sizeof log_path, tmp, name);
    snprintf(err_path, sizeof err_path, "%s.stderr", log_path);
    snprintf(json_path, sizeof json_path, "%s.json", log_path);
    tu_remove_run(log_path);
    n = tu_fw_argv(a, fw, "sim", "agdi", "square", duration, log_path);
    if (fast)
        a[n++] = "--fast";
    for (i = 0; extra != NULL && extra[i] != NULL && n < 23; i++)
        a[n++] = (char *)extra[i];
    a[n] = NULL;
    pid = tu_spawn(a, NULL, err_path);
    if (pid < 0) {
        tu_fail(__FILE__, __LINE__, "cannot start %s", fw);
        return 0;
    }
    snprintf(tmp_log, sizeof tmp_log, "%s.tmp.%ld.*", log_path, (long)pid);
    if (wait_for_bytes(tmp_log, min_bytes) != 0) {
        tu_fail(__FILE__, __LINE__, "%s: %s never reached %ld bytes while running", name, tmp_log,
                min_bytes);
        good = 0;
    }
    if (peak_kb != NULL)
        *peak_kb = peak_rss_kb(pid);
    for (i = 0; i < nsig; i++)
        kill(pid, sigs[i]);
    rc = tu_wait(pid);
    json = tu_read_file(json_path);
    rows = strict_csv_rows(log_path, &late_rows);
    if (rc != code) {
        tu_fail(__FILE__, __LINE__, "%s: exit %d, expected %d", name, rc, code);
        good = 0;
    }
    if (json == NULL || tu_json_string(json, "exit_reason", s, sizeof s) != 0 || strcmp(s, reason) != 0) {
        tu_fail(__FILE__, __LINE__, "%s: summary missing or exit_reason not %s", name, reason);
        good = 0;
    }
    if (tu_json_number(json, "last_voltage", &v) != 0 || v != 0.0) {
        tu_fail(__FILE__, __LINE__, "%s: last_voltage %g, expected 0", name, v);
        good = 0;
    }
    if (rows < 1 || tu_json_number(json, "steps", &steps) != 0 || steps != (double)rows) {
        tu_fail(__FILE__, __LINE__, "%s: log has %ld complete rows, summary %g steps", name, rows, steps);
        good = 0;
    }
    if (extra != NULL && late_rows < 1) {
        tu_fail(__FILE__, __LINE__, "%s: no row after skipped periods (late > 0) in the log", name);
        good = 0;
    }
    if (!no_temporaries(log_path, pid)) {
        tu_fail(__FILE__, __LINE__, "%s: a temporary file was left behind", name);
        good = 0;
    }
    printf("%s: %ld rows kept after %s (%ld after skipped periods)\n", name, rows, reason, late_rows);
    free(json);
    if (good) {
        tu_remove_run(log_path);
        remove(err_path);
    }
    return good;
}

int main(int argc, char **argv)
{
    const int term[] = {SIGTERM}, intr[] = {SIGINT}, two[] = {SIGINT, SIGTERM}, hup[] = {SIGHUP, SIGINT};
    const char *const late[] = {"--fault", "latency@20:2500:30", "--max-consecutive-overruns", "0",
                                "--max-overruns", "0", NULL};
    long peak = -1;
    int ok = 0;
    if (argc != 3)
        return 2;
    /* 8 MB on disk is ~14,000 rows of agdi: more than the ring holds, so the ring has
     * wrapped at least once before the signal. */
    ok += interrupted_run(argv[1], argv[2], "stream_fast.csv", "100000", 1, 8L << 20, term, 1,
                          "sigterm", 143, &peak, NULL);
    CHECK(peak > 0 && peak < MAX_PEAK_KB, "peak resident memory of a 1e8-sample run: %ld kB "
          "(limit %ld)", peak, MAX_PEAK_KB);
    ok += peak > 0 && peak < MAX_PEAK_KB;
    printf("peak resident memory during a 1e8-sample run: %ld kB\n", peak);
    /* Paced: ~100 rows (0.1 s) on disk while the run goes on, then SIGINT. */
    ok += interrupted_run(argv[1], argv[2], "stream_paced.csv", "600", 0, 100L * 400L, intr, 1,
                          "sigint", 130, NULL, NULL);
    /* Paced with every 30th sample 2.5 ms late from step 20: the overrun policy (off here)
     * skips periods, the log's t jumps by 1 + late steps and stays strict. */
    ok += interrupted_run(argv[1], argv[2], "stream_late.csv", "600", 0, 300L * 400L, intr, 1,
                          "sigint", 130, NULL, late);
    ok += interrupted_run(argv[1], argv[2], "stream_two.csv", "600", 1, 1L << 20, two, 2, "sigint",
                          130, NULL, NULL);
    ok += interrupted_run(argv[1], argv[2], "stream_hup.csv", "600", 1, 1L << 20, hup, 2, "sighup",
                          129, NULL, NULL);
    return tu_finish("test_log_stream", ok);
}
