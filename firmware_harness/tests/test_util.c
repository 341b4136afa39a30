#define _POSIX_C_SOURCE 200809L
#include "test_util.h"

#include <errno.h>
#include <fcntl.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

extern char **environ;

int tu_failures;

void tu_fail(const char *file, int line, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "FAIL %s:%d: ", file, line);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    tu_failures++;
}

int tu_finish(const char *suite, int checks_passed)
{
    printf("%s: %d passed, %d failed\n", suite, checks_passed, tu_failures);
    return tu_failures == 0 ? 0 : 1;
}

static char **merged_env(char *const extra[])
{
    size_t n = 0, m = 0, i;
    char **env;
    while (environ[n] != NULL)
        n++;
    while (extra != NULL && extra[m] != NULL)
        m++;
    env = calloc(n + m + 1, sizeof *env);
    if (env == NULL)
        return NULL;
    for (i = 0; i < n; i++)
        env[i] = environ[i];
    for (i = 0; i < m; i++)
        env[n + i] = extra[i];
    return env;
}

pid_t tu_spawn(char *const argv[], char *const extra_env[], const char *err_path)
{
    posix_spawn_file_actions_t fa;
    char **env = merged_env(extra_env);
    pid_t pid;
    int r;
    if (env == NULL)
        return -1;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, err_path != NULL ? err_path : "/dev/null",
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
    r = posix_spawn(&pid, argv[0], &fa, NULL, argv, env);
    posix_spawn_file_actions_destroy(&fa);
    free(env);
    return r == 0 ? pid : -1;
}

int tu_wait(pid_t pid)
{
    int status;
    while (waitpid(pid, &status, 0) < 0)
        if (errno != EINTR)
            return -1;
    if (WIFEXITED(status))
        return WEXITSTATUS(status);
    if (WIFSIGNALED(status))
        return 128 + WTERMSIG(status);
    return -1;
}

int tu_run(char *const argv[], char *const extra_env[], const char *err_path)
{
    pid_t pid = tu_spawn(argv, extra_env, err_path);
    return pid < 0 ? -1 : tu_wait(pid);
}

char *tu_read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    char *buf;
    long n;
    if (f == NULL)
        return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc((size_t)n + 1);
    if (buf != NULL) {
        size_t got = fread(buf, 1, (size_t)n, f);
        buf[got] = '\0';
    }
    fclose(f);
    return buf;
}

int tu_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0;
}

long tu_count_lines(const char *text)
{
    long n = 0;
    for (; text != NULL && *text; text++)
        if (*text == '\n')
            n++;
    return n;
}

static const char *json_value(const char *json, const char *key)
{
    char pat[128];
    const char *p;
    snprintf(pat, sizeof pat, "\"%s\":", key);
    p = json != NULL ? strstr(json, pat) : NULL;
    if (p == NULL)
        return NULL;
    p += strlen(pat);
    while (*p == ' ')
        p++;
    return p;
}

int tu_json_number(const char *json, const char *key, double *out)
{
    const char *p = json_value(json, key);
    char *end;
    if (p == NULL)
        return -1;
    *out = strtod(p, &end);
    return end == p ? -1 : 0;
}

int tu_json_string(const char *json, const char *key, char *buf, size_t len)
{
    const char *p = json_value(json, key), *q;
    size_t n;
    if (p == NULL || *p != '"')
        return -1;
    p++;
    q = strchr(p, '"');
    if (q == NULL)
        return -1;
    n = (size_t)(q - p);
    if (n >= len)
        n = len - 1;
    memcpy(buf, p, n);
    buf[n] = '\0';
    return 0;
}

int tu_json_is_null(const char *json, const char *key)
{
    const char *p = json_value(json, key);
    return p != NULL && strncmp(p, "null", 4) == 0;
}

const char *tu_path(char *buf, size_t len, const char *dir, const char *name)
{
    snprintf(buf, len, "%s/%s", dir, name);
    return buf;
}

void tu_remove_run(const char *csv_path)
{
    char json[4096];
    snprintf(json, sizeof json, "%s.json", csv_path);
    remove(csv_path);
    remove(json);
}

long tu_stderr_lines(const char *path)
{
    char *text = tu_read_file(path);
    long n = 0;
    const char *p;
    int blank = 1;
    if (text == NULL)
        return -1;
    for (p = text; *p; p++) {
        if (*p == '\n') {
            if (!blank)
                n++;
            blank = 1;
        } else if (*p != ' ' && *p != '\t') {
            blank = 0;
        }
    }
    if (!blank)
        n++;
    free(text);
    return n;
}

long tu_read_csv(const char *path, char **header, double **data, int *ncols)
{
    char *text = tu_read_file(path);
    char *p, *nl;
    long rows = 0, cap, i;
    int cols = 1;
    double *d;
    if (text == NULL)
        return -1;
    nl = strchr(text, '\n');
    if (nl == NULL) {
        free(text);
        return -1;
    }
    *nl = '\0';
    for (p = text; *p; p++)
        if (*p == ',')
            cols++;
    *header = malloc(strlen(text) + 1);
    strcpy(*header, text);
    cap = tu_count_lines(nl + 1) + 1;
    d = malloc((size_t)cap * (size_t)cols * sizeof *d);
    p = nl + 1;
    while (*p != '\0' && rows < cap) {
        for (i = 0; i < cols; i++) {
            char *end;
            d[rows * cols + i] = strtod(p, &end);
            if (end == p) {
                free(text);
                free(d);
                return -1;
            }
            p = end;
            if (*p == ',' || *p == '\n')
                p++;
        }
        rows++;
    }
    free(text);
    *data = d;
    *ncols = cols;
    return rows;
}

int tu_fw_argv(char **a, const char *fw, const char *daq, const char *ctrl, const char *ref,
               const char *duration, const char *log_path)
{
    int n = 0;
    a[n++] = (char *)fw;
    a[n++] = "--daq";
    a[n++] = (char *)daq;
    a[n++] = "--controller";
    a[n++] = (char *)ctrl;
    a[n++] = "--reference";
    a[n++] = (char *)ref;
    a[n++] = "--duration";
    a[n++] = (char *)duration;
    a[n++] = "--log";
    a[n++] = (char *)log_path;
    return n;
}
