#define _POSIX_C_SOURCE 200809L
#include "runlog.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <sched.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "rt.h"

static char *str_join(const char *a, const char *b)
{
    size_t na = strlen(a), nb = strlen(b);
    char *s = malloc(na + nb + 1);
    if (s != NULL) {
        memcpy(s, a, na);
        memcpy(s + na, b, nb + 1);
    }
    return s;
}

static char *tmp_name(const char *path)
{
    char suffix[48];
    snprintf(suffix, sizeof suffix, ".tmp.%ld.XXXXXX", (long)getpid());
    return str_join(path, suffix);
}

/* Create the temporary file of ``path`` beside it: ``tmp`` (from tmp_name) has its
 * XXXXXX replaced by mkstemp, which creates the file with O_CREAT|O_EXCL (a name planted
 * in a shared directory, a symlink included, is never followed or reused) and a random
 * suffix. The file gets the mode a plain fopen would have given (0666 less the umask). */
FILE *runlog_open_tmp(char *tmp)
{
    mode_t mask = umask(0);
    int fd;
    FILE *f;
    umask(mask);
    fd = mkstemp(tmp);
    if (fd < 0)
        return NULL;
    if (fchmod(fd, 0666 & ~mask) != 0 || (f = fdopen(fd, "w")) == NULL) {
        int e = errno;
        close(fd);
        unlink(tmp);
        errno = e;
        return NULL;
    }
    return f;
}

/* The writer sleeps this long when it has caught up; it flushes stdio first, so the
 * temporary file on disk lags the loop by about this much. */
#define WRITER_IDLE_NS 5000000L
/* Slots are handed back to the loop every this many rows of a long batch. */
#define WRITER_RELEASE_ROWS 256L
/* An unpaced loop waiting for ring space polls at this interval. */
#define LOOP_FULL_POLL_NS 100000L
#define WRITER_STACK_BYTES (256 * 1024)
#define IOBUF_BYTES (64 * 1024)

static void sleep_ns(long ns)
{
    struct timespec d;
    d.tv_sec = 0;
    d.tv_nsec = ns;
    nanosleep(&d, NULL);
}

/* printf formats of the schema's fixed columns, in CSV order. */
#define RUNLOG_FMT(id, name, unit, meaning, fmt) fmt,
static const char *const fixed_formats[LFJC_LOG_NFIXED] = {LFJC_LOG_COLUMNS(RUNLOG_FMT)};
#undef RUNLOG_FMT

static void write_row(FILE *f, const double *row, int ncols, int full)
{
    int j;
    for (j = 0; j < ncols; j++) {
        const char *fmt = full ? LFJC_LOG_FULL_FORMAT
                               : j < LFJC_LOG_NFIXED ? fixed_formats[j] : LFJC_LOG_DIAG_FORMAT;
        if (j > 0)
            fputc(',', f);
        fprintf(f, fmt, row[j]);
    }
    fputc('\n', f);
}

static void *writer_main(void *arg)
{
    runlog *l = arg;
    long done = 0;
    int failed = 0, unflushed = 0;
    for (;;) {
        /* closing before published: once closing is seen, published is final. */
        int closing = __atomic_load_n(&l->closing, __ATOMIC_ACQUIRE);
        long upto = __atomic_load_n(&l->published, __ATOMIC_ACQUIRE);
        if (done < upto) {
            for (; done < upto; done++) {
                if (!failed) {
                    write_row(l->tmp, l->ring + (size_t)(done % RUNLOG_RING_ROWS) * (size_t)l->ncols,
                              l->ncols, l->full_precision);
                    if (ferror(l->tmp)) {
                        failed = 1;
                        __atomic_store_n(&l->write_errno, errno != 0 ? errno : EIO, __ATOMIC_RELEASE);
                    }
                }
                /* After a write error the rows are still consumed, so the loop never waits
                 * on a writer that cannot write; it sees runlog_failed and stops. */
                if ((done + 1) % WRITER_RELEASE_ROWS == 0)
                    __atomic_store_n(&l->consumed, done + 1, __ATOMIC_RELEASE);
            }
            __atomic_store_n(&l->consumed, done, __ATOMIC_RELEASE);
            unflushed = 1;
        } else if (closing) {
            break;
        } else {
            if (unflushed && !failed && fflush(l->tmp) != 0) {
                failed = 1;
                __atomic_store_n(&l->write_errno, errno != 0 ? errno : EIO, __ATOMIC_RELEASE);
            }
            unflushed = 0;
            sleep_ns(WRITER_IDLE_NS);
        }
    }
    return NULL;
}

static int start_writer(runlog *l)
{
    if (rt_start_helper_thread(&l->writer, writer_main, l, WRITER_STACK_BYTES) != 0)
        return -1;
    l->writer_running = 1;
    return 0;
}

/* Hands every row handed out so far to the writer and waits until it has written them. */
static void stop_writer(runlog *l)
{
    if (!l->writer_running)
        return;
    __atomic_store_n(&l->published, l->n, __ATOMIC_RELEASE);
    __atomic_store_n(&l->closing, 1, __ATOMIC_RELEASE);
    pthread_join(l->writer, NULL);
    l->writer_running = 0;
}

int runlog_open(runlog *l, const char *path, long cap, int ndiag, const char *const *diag_names,
                char *err, size_t errlen)
{
    return runlog_open_ex(l, path, cap, ndiag, diag_names, 0, err, errlen);
}

int runlog_open_ex(runlog *l, const char *path, long cap, int ndiag, const char *const *diag_names,
                   int full_precision, char *err, size_t errlen)
{
    size_t bytes;
    int j;
    memset(l, 0, sizeof *l);
    l->full_precision = full_precision;
    l->ncols = RUNLOG_FIXED_COLS + ndiag;
    l->ndiag = ndiag;
    l->diag_names = diag_names;
    l->cap = cap;
    l->wait_when_full = 1;
    bytes = (size_t)RUNLOG_RING_ROWS * (size_t)l->ncols * sizeof(double);
    l->ring = malloc(bytes);
    if (l->ring == NULL) {
        snprintf(err, errlen, "cannot allocate the log ring (%zu bytes)", bytes);
        return -1;
    }
    /* Touch every page now so the loop takes no page faults filling it. */
    memset(l->ring, 0, bytes);
    if (path == NULL) {
        l->discard = 1;
        return 0;
    }
    l->path = str_join(path, "");
    l->tmp_path = tmp_name(path);
    l->iobuf = malloc(IOBUF_BYTES);
    if (l->path == NULL || l->tmp_path == NULL || l->iobuf == NULL) {
        snprintf(err, errlen, "cannot allocate the log");
        runlog_free(l);
        return -1;
    }
    l->tmp = runlog_open_tmp(l->tmp_path);
    if (l->tmp == NULL) {
        snprintf(err, errlen, "--log: cannot create %s: %s", l->tmp_path, strerror(errno));
        runlog_free(l);
        return -1;
    }
    setvbuf(l->tmp, l->iobuf, _IOFBF, IOBUF_BYTES);
    fputs(LFJC_LOG_HEADER, l->tmp);
    for (j = 0; j < l->ndiag; j++)
        fprintf(l->tmp, ",%s", l->diag_names[j]);
    fputc('\n', l->tmp);
    if (ferror(l->tmp) || start_writer(l) != 0) {
        snprintf(err, errlen, "--log: cannot start writing %s", l->tmp_path);
        runlog_free(l);
        return -1;
    }
    return 0;
}

double *runlog_next_row(runlog *l)
{
    long slot;
    if (l->n >= l->cap)
        return NULL;
    if (l->discard)
        return l->ring + (size_t)(l->n++ % RUNLOG_RING_ROWS) * (size_t)l->ncols;
    /* Every row handed out before this call has been filled: hand them to the writer. */
    __atomic_store_n(&l->published, l->n, __ATOMIC_RELEASE);
    while (l->n - __atomic_load_n(&l->consumed, __ATOMIC_ACQUIRE) >= RUNLOG_RING_ROWS) {
        if (!l->wait_when_full) {
            __atomic_store_n(&l->dropped, 1, __ATOMIC_RELAXED);
            return NULL;
        }
        sleep_ns(LOOP_FULL_POLL_NS);
    }
    slot = l->n % RUNLOG_RING_ROWS;
    l->n++;
    return l->ring + (size_t)slot * (size_t)l->ncols;
}

int runlog_failed(const runlog *l)
{
    return __atomic_load_n(&l->dropped, __ATOMIC_RELAXED) != 0 ||
           __atomic_load_n(&l->write_errno, __ATOMIC_ACQUIRE) != 0;
}

static int finish_file(FILE *f, const char *tmp, const char *path, char *err, size_t errlen)
{
    int bad = ferror(f) || fflush(f) != 0 || fsync(fileno(f)) != 0;
    if (fclose(f) != 0)
        bad = 1;
    if (bad) {
        snprintf(err, errlen, "cannot write %s: %s", tmp, strerror(errno));
        remove(tmp);
        return -1;
    }
    if (rename(tmp, path) != 0) {
        snprintf(err, errlen, "cannot rename %s to %s: %s", tmp, path, strerror(errno));
        remove(tmp);
        return -1;
    }
    return 0;
}

int runlog_finish(runlog *l, char *err, size_t errlen)
{
    FILE *f = l->tmp;
    if (l->discard)
        return 0;
    if (f == NULL) {
        snprintf(err, errlen, "log not open");
        return -1;
    }
    stop_writer(l);
    l->tmp = NULL;
    if (l->write_errno != 0) {
        snprintf(err, errlen, "cannot write %s: %s", l->tmp_path, strerror(l->write_errno));
        fclose(f);
        remove(l->tmp_path);
        return -1;
    }
    /* A dropped row ends the run at the next sample (runlog_failed), so the rows written
     * are still every sample up to the stop, without a gap: the file is kept. */
    return finish_file(f, l->tmp_path, l->path, err, errlen);
}

void runlog_free(runlog *l)
{
    stop_writer(l);
    if (l->tmp != NULL) {
        fclose(l->tmp);
        remove(l->tmp_path);
        l->tmp = NULL;
    }
    free(l->ring);
    free(l->iobuf);
    free(l->path);
    free(l->tmp_path);
    l->ring = NULL;
    l->iobuf = NULL;
    l->path = l->tmp_path = NULL;
}

void runlog_json_string(FILE *f, const char *s)
{
    if (s == NULL) {
        fputs("null", f);
        return;
    }
    fputc('"', f);
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\')
            fprintf(f, "\\%c", c);
        else if (c < 0x20)
            fprintf(f, "\\u%04x", c);
        else
            fputc(c, f);
    }
    fputc('"', f);
}

static void json_number(FILE *f, double v)
{
    if (isfinite(v))
        fprintf(f, "%.17g", v);
    else
        fputs("null", f); /* JSON has no NaN */
}

static void json_column(FILE *f, int first, const char *name, const char *unit, const char *meaning)
{
    fputs(first ? "\n    {\"name\": " : ",\n    {\"name\": ", f);
    runlog_json_string(f, name);
    fputs(", \"unit\": ", f);
    runlog_json_string(f, unit);
    fputs(", \"meaning\": ", f);
    runlog_json_string(f, meaning);
    fputc('}', f);
}

/* The log's columns with their units and meanings, in CSV order (lfjc/core/log_schema.py). */
static void write_columns(FILE *f, const run_summary *s)
{
    int j, first = 1;
#define RUNLOG_COL(id, name, unit, meaning, fmt) json_column(f, first, name, unit, meaning); first = 0;
    LFJC_LOG_COLUMNS(RUNLOG_COL)
#undef RUNLOG_COL
    for (j = 0; j < s->ndiag; j++)
        json_column(f, 0, s->diag_names[j], LFJC_LOG_DIAG_UNIT, LFJC_LOG_DIAG_MEANING);
}

int runlog_write_summary(const char *csv_path, const run_summary *s, char *err, size_t errlen)
{
    char *path = str_join(csv_path, ".json");
    char *tmp = path != NULL ? tmp_name(path) : NULL;
    FILE *f = tmp != NULL ? runlog_open_tmp(tmp) : NULL;
    int r;
    if (f == NULL) {
        snprintf(err, errlen, "cannot create %s.json: %s", csv_path,
                 tmp != NULL ? strerror(errno) : "out of memory");
        free(path);
        free(tmp);
        return -1;
    }
    fputs("{\n  \"config_sha256\": ", f); runlog_json_string(f, s->config_sha256);
    fputs(",\n  \"manifest_sha256\": ", f); runlog_json_string(f, s->manifest_sha256);
    fputs(",\n  \"backend\": ", f); runlog_json_string(f, s->backend);
    fputs(",\n  \"board\": ", f); runlog_json_string(f, s->board);
    fputs(",\n  \"io_mode\": ", f); runlog_json_string(f, s->io_mode);
    fputs(",\n  \"controller\": ", f); runlog_json_string(f, s->controller);
    fputs(",\n  \"sensor\": ", f); runlog_json_string(f, s->sensor);
    fputs(",\n  \"reference\": ", f); runlog_json_string(f, s->reference);
    fputs(",\n  \"frequency\": ", f); json_number(f, s->frequency_hz);
    fputs(",\n  \"amplitude\": ", f); json_number(f, s->amplitude_m);
    fputs(",\n  \"offset\": ", f); json_number(f, s->offset_m);
    fputs(",\n  \"fault\": ", f); runlog_json_string(f, s->fault);
    fputs(",\n  \"T_s\": ", f); json_number(f, s->T_s);
    fputs(",\n  \"duration\": ", f); json_number(f, s->duration_s);
    fprintf(f, ",\n  \"steps\": %ld", s->steps);
    if (s->stop_step >= 0)
        fprintf(f, ",\n  \"stop_step\": %ld", s->stop_step);
    else
        fputs(",\n  \"stop_step\": null", f);
    fprintf(f, ",\n  \"paced\": %s", s->paced ? "true" : "false");
    fputs(",\n  \"realtime\": ", f); runlog_json_string(f, s->realtime);
    fprintf(f, ",\n  \"overruns\": %ld", s->overruns);
    fprintf(f, ",\n  \"worst_latency_ns\": %lld", s->worst_latency_ns);
    fprintf(f, ",\n  \"skipped_periods\": %ld", s->skipped_periods);
    fprintf(f, ",\n  \"max_consecutive_overruns\": %ld", s->max_consecutive_overruns);
    fprintf(f, ",\n  \"max_overruns\": %ld", s->max_overruns);
    if (s->latency_samples > 0) {
        fprintf(f, ",\n  \"io_latency_us\": {\"samples\": %ld, \"p50\": ", s->latency_samples);
        json_number(f, s->latency_p50_us);
        fputs(", \"p99\": ", f);
        json_number(f, s->latency_p99_us);
        fputs(", \"max\": ", f);
        json_number(f, s->latency_max_us);
        fputs(", \"resolution\": 0.1}", f);
    } else {
        fputs(",\n  \"io_latency_us\": null", f);
    }
    fputs(",\n  \"wall_time_s\": ", f); json_number(f, s->wall_time_s);
    fputs(",\n  \"last_voltage\": ", f); json_number(f, s->last_voltage);
    fputs(",\n  \"exit_reason\": ", f); runlog_json_string(f, s->exit_reason);
    fprintf(f, ",\n  \"exit_code\": %d", s->exit_code);
    fputs(",\n  \"detail\": ", f); runlog_json_string(f, s->detail);
    fputs(",\n  \"structure_sha256\": ", f);
    runlog_json_string(f, s->structure_sha256);
    if (s->gains != NULL) {
        int j;
        fputs(",\n  \"gains\": {", f);
        for (j = 0; j < s->np; j++) {
            fputs(j == 0 ? "" : ", ", f);
            runlog_json_string(f, s->param_names[j]);
            fputs(": ", f);
            json_number(f, (double)s->gains[j]);
        }
        fputc('}', f);
        fprintf(f, ",\n  \"gains_reloads\": %ld", s->gains_reloads);
        fprintf(f, ",\n  \"gains_reload_errors\": %ld", s->gains_reload_errors);
        if (s->last_reload_step >= 0)
            fprintf(f, ",\n  \"last_reload_step\": %ld", s->last_reload_step);
        else
            fputs(",\n  \"last_reload_step\": null", f);
    } else {
        fputs(",\n  \"gains\": null", f);
    }
    if (s->scenario_name != NULL) {
        fputs(",\n  \"scenario\": {\"name\": ", f);
        runlog_json_string(f, s->scenario_name);
        fputs(", \"sha256\": ", f);
        runlog_json_string(f, s->scenario_sha256);
        fputc('}', f);
    } else {
        fputs(",\n  \"scenario\": null", f);
    }
    fputs(",\n  \"number_format\": ", f);
    runlog_json_string(f, s->full_precision ? "full (%.17g)" : "schema (lfjc_log_schema.h)");
    fputs(",\n  \"columns\": [", f);
    write_columns(f, s);
    fputs("\n  ]\n}\n", f);
    r = finish_file(f, tmp, path, err, errlen);
    free(path);
    free(tmp);
    return r;
}
