#define _POSIX_C_SOURCE 200809L
#include "runlog.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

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
    char suffix[40];
    snprintf(suffix, sizeof suffix, ".tmp.%ld", (long)getpid());
    return str_join(path, suffix);
}

int runlog_open(runlog *l, const char *path, long cap, int ndiag, const char *const *diag_names,
                char *err, size_t errlen)
{
    size_t bytes;
    memset(l, 0, sizeof *l);
    l->ncols = RUNLOG_FIXED_COLS + ndiag;
    l->ndiag = ndiag;
    l->diag_names = diag_names;
    l->cap = cap;
    bytes = (size_t)cap * (size_t)l->ncols * sizeof(double);
    l->path = str_join(path, "");
    l->tmp_path = tmp_name(path);
    l->rows = malloc(bytes > 0 ? bytes : sizeof(double));
    if (l->path == NULL || l->tmp_path == NULL || l->rows == NULL) {
        snprintf(err, errlen, "cannot allocate the log buffer (%zu bytes)", bytes);
        runlog_free(l);
        return -1;
    }
    /* Touch every page now so the loop takes no page faults filling it. */
    memset(l->rows, 0, bytes);
    l->tmp = fopen(l->tmp_path, "w");
    if (l->tmp == NULL) {
        snprintf(err, errlen, "--log: cannot create %s: %s", l->tmp_path, strerror(errno));
        runlog_free(l);
        return -1;
    }
    return 0;
}

double *runlog_next_row(runlog *l)
{
    if (l->n >= l->cap)
        return NULL;
    return l->rows + (size_t)(l->n++) * (size_t)l->ncols;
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
    long i;
    int j, r;
    FILE *f = l->tmp;
    if (f == NULL) {
        snprintf(err, errlen, "log not open");
        return -1;
    }
    l->tmp = NULL;
    fputs("t,r,x_c,x_jc,v_c,v_jc,u", f);
    for (j = 0; j < l->ndiag; j++)
        fprintf(f, ",%s", l->diag_names[j]);
    fputc('\n', f);
    for (i = 0; i < l->n; i++) {
        const double *row = l->rows + (size_t)i * (size_t)l->ncols;
        for (j = 0; j < l->ncols; j++)
            fprintf(f, j == 0 ? "%.17g" : ",%.17g", row[j]);
        fputc('\n', f);
    }
    r = finish_file(f, l->tmp_path, l->path, err, errlen);
    return r;
}

void runlog_free(runlog *l)
{
    if (l->tmp != NULL) {
        fclose(l->tmp);
        remove(l->tmp_path);
        l->tmp = NULL;
    }
    free(l->rows);
    free(l->path);
    free(l->tmp_path);
    l->rows = NULL;
    l->path = l->tmp_path = NULL;
}

static void json_string(FILE *f, const char *s)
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

int runlog_write_summary(const char *csv_path, const run_summary *s, char *err, size_t errlen)
{
    char *path = str_join(csv_path, ".json");
    char *tmp = path != NULL ? tmp_name(path) : NULL;
    FILE *f = tmp != NULL ? fopen(tmp, "w") : NULL;
    int r;
    if (f == NULL) {
        snprintf(err, errlen, "cannot create %s.json: %s", csv_path,
                 tmp != NULL ? strerror(errno) : "out of memory");
        free(path);
        free(tmp);
        return -1;
    }
    fputs("{\n  \"config_sha256\": ", f); json_string(f, s->config_sha256);
    fputs(",\n  \"manifest_sha256\": ", f); json_string(f, s->manifest_sha256);
    fputs(",\n  \"backend\": ", f); json_string(f, s->backend);
    fputs(",\n  \"board\": ", f); json_string(f, s->board);
    fputs(",\n  \"controller\": ", f); json_string(f, s->controller);
    fputs(",\n  \"sensor\": ", f); json_string(f, s->sensor);
    fputs(",\n  \"reference\": ", f); json_string(f, s->reference);
    fputs(",\n  \"frequency\": ", f); json_number(f, s->frequency_hz);
    fputs(",\n  \"amplitude\": ", f); json_number(f, s->amplitude_m);
    fputs(",\n  \"offset\": ", f); json_number(f, s->offset_m);
    fputs(",\n  \"fault\": ", f); json_string(f, s->fault);
    fputs(",\n  \"T_s\": ", f); json_number(f, s->T_s);
    fputs(",\n  \"duration\": ", f); json_number(f, s->duration_s);
    fprintf(f, ",\n  \"steps\": %ld", s->steps);
    if (s->stop_step >= 0)
        fprintf(f, ",\n  \"stop_step\": %ld", s->stop_step);
    else
        fputs(",\n  \"stop_step\": null", f);
    fprintf(f, ",\n  \"paced\": %s", s->paced ? "true" : "false");
    fputs(",\n  \"realtime\": ", f); json_string(f, s->realtime);
    fprintf(f, ",\n  \"overruns\": %ld", s->overruns);
    fprintf(f, ",\n  \"worst_latency_ns\": %lld", s->worst_latency_ns);
    fputs(",\n  \"wall_time_s\": ", f); json_number(f, s->wall_time_s);
    fputs(",\n  \"last_voltage\": ", f); json_number(f, s->last_voltage);
    fputs(",\n  \"exit_reason\": ", f); json_string(f, s->exit_reason);
    fprintf(f, ",\n  \"exit_code\": %d", s->exit_code);
    fputs(",\n  \"detail\": ", f); json_string(f, s->detail);
    fputs("\n}\n", f);
    r = finish_file(f, tmp, path, err, errlen);
    free(path);
    free(tmp);
    return r;
}
