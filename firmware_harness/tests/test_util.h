/* Small helpers for the harness tests: run a program, read files, pick values out of
 * the run summary JSON (flat object, one key per line, as lfjc_fw writes it). */
#ifndef LFJC_FW_TEST_UTIL_H
#define LFJC_FW_TEST_UTIL_H

#include <stddef.h>
#include <sys/types.h>

extern int tu_failures;

#define CHECK(cond, ...)                                                                        \
    do {                                                                                        \
        if (!(cond)) {                                                                          \
            tu_fail(__FILE__, __LINE__, __VA_ARGS__);                                           \
        }                                                                                       \
    } while (0)

void tu_fail(const char *file, int line, const char *fmt, ...);
/* Prints "N passed, M failed" and returns the exit status for main. */
int tu_finish(const char *suite, int checks_passed);

/* Runs argv (NULL-terminated) with extra "K=V" environment entries (NULL-terminated or
 * NULL), stderr to err_path (or /dev/null). Returns the exit code, 128+sig if killed,
 * -1 if it could not run. */
int tu_run(char *const argv[], char *const extra_env[], const char *err_path);
/* Starts argv in the background; returns its pid or -1. */
pid_t tu_spawn(char *const argv[], char *const extra_env[], const char *err_path);
int tu_wait(pid_t pid);

/* Whole file as a NUL-terminated string (caller frees), or NULL. */
char *tu_read_file(const char *path);
int tu_exists(const char *path);
long tu_count_lines(const char *text);
/* Value of "key" in the summary JSON: 0 on success. */
int tu_json_number(const char *json, const char *key, double *out);
int tu_json_string(const char *json, const char *key, char *buf, size_t len);
int tu_json_is_null(const char *json, const char *key);
/* dir/name into buf. */
const char *tu_path(char *buf, size_t len, const char *dir, const char *name);
void tu_remove_run(const char *csv_path);
/* Number of non-blank lines of stderr output written to path. */
long tu_stderr_lines(const char *path);
/* Fills a[] with the arguments every harness run needs: fw --daq D --controller C
 * --reference R --duration S --log L. Returns how many were written; the caller appends
 * its own and the NULL terminator. */
int tu_fw_argv(char **a, const char *fw, const char *daq, const char *ctrl, const char *ref,
               const char *duration, const char *log_path);



/* Reads a numeric CSV with one header line. Returns rows (>= 0) or -1; *data is
 * rows x *ncols doubles (caller frees), *header the first line (caller frees). */
long tu_read_csv(const char *path, char **header, double **data, int *ncols);
#endif
