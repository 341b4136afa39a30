/* SIGTERM (and SIGINT) mid-run: the loop stops at a cycle boundary, writes 0 V, and
 * the log and summary are flushed with the signal as exit_reason. */
#define _POSIX_C_SOURCE 200809L
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "test_util.h"

static int check(const char *fw, const char *tmp, int sig, const char *reason, int code)
{
    char log_path[2048], err_path[2100], json_path[2100], s[64], *json, *header = NULL;
    double *d = NULL, v;
    long rows;
    int cols, rc, good = 1;
    pid_t pid;
    struct timespec pause = {0, 600000000L};
    snprintf(s, sizeof s, "signal_%s.csv", reason);
    tu_path(log_path, sizeof log_path, tmp, s);
    snprintf(err_path, sizeof err_path, "%s.stderr", log_path);
    snprintf(json_path, sizeof json_path, "%s.json", log_path);
    tu_remove_run(log_path);
    {
        char *a[] = {(char *)fw, "--daq", "sim", "--controller", "agdi", "--reference", "square",
                     "--duration", "30", "--log", log_path, NULL};
        pid = tu_spawn(a, NULL, err_path);
    }
    if (pid < 0) {
        tu_fail(__FILE__, __LINE__, "cannot start %s", fw);
        return 0;
    }
    nanosleep(&pause, NULL);
    kill(pid, sig);
    rc = tu_wait(pid);
    json = tu_read_file(json_path);
    rows = tu_read_csv(log_path, &header, &d, &cols);
    if (rc != code) {
        tu_fail(__FILE__, __LINE__, "%s: exit %d, expected %d", reason, rc, code);
        good = 0;
    }
    if (json == NULL || tu_json_string(json, "exit_reason", s, sizeof s) != 0 || strcmp(s, reason) != 0) {
        tu_fail(__FILE__, __LINE__, "%s: summary missing or exit_reason wrong", reason);
        good = 0;
    }
    if (tu_json_number(json, "last_voltage", &v) != 0 || v != 0.0) {
        tu_fail(__FILE__, __LINE__, "%s: last_voltage %g, expected 0", reason, v);
        good = 0;
    }
    if (rows < 100 || rows >= 30000 || tu_json_number(json, "steps", &v) != 0 || v != (double)rows) {
        tu_fail(__FILE__, __LINE__, "%s: log has %ld rows, summary %g steps (expected a partial, "
                "flushed log)", reason, rows, v);
        good = 0;
    }
    if (tu_stderr_lines(err_path) < 1) {
        tu_fail(__FILE__, __LINE__, "%s: nothing on stderr", reason);
        good = 0;
    }
    free(json);
    free(header);
    free(d);
    if (good)
        tu_remove_run(log_path);
    return good;
}

/* The same through the Quanser backend over the HIL test double, whose trace shows what
 * the card was last told: 0 V, then watchdog stop, then close. */
static int check_card(const char *fw_hil, const char *tmp)
{
    char log_path[2048], trace_path[2100], env_trace[2200], *trace, *p;
    char *env[2];
    int rc, good = 1;
    pid_t pid;
    struct timespec pause = {0, 600000000L};
    tu_path(log_path, sizeof log_path, tmp, "signal_card.csv");
    snprintf(trace_path, sizeof trace_path, "%s.trace", log_path);
    snprintf(env_trace, sizeof env_trace, "LFJC_HIL_TEST_DOUBLE_TRACE=%s", trace_path);
    env[0] = env_trace;
    env[1] = NULL;
    tu_remove_run(log_path);
    remove(trace_path);
    {
        char *a[] = {(char *)fw_hil, "--daq", "quanser", "--controller", "agdi", "--reference", "sine",
                     "--duration", "30", "--log", log_path, NULL};
        pid = tu_spawn(a, env, NULL);
    }
    nanosleep(&pause, NULL);
    kill(pid, SIGTERM);
    rc = tu_wait(pid);
    trace = tu_read_file(trace_path);
    p = trace != NULL ? strstr(trace, "hil_write_analog 0\nhil_watchdog_stop 0\nhil_close 0\n# last_written_volts 0\n")
                      : NULL;
    if (rc != 143 || p == NULL) {
        tu_fail(__FILE__, __LINE__, "SIGTERM over the HIL double: exit %d, card trace %s end with "
                "0 V -> watchdog stop -> close", rc, p == NULL ? "does not" : "does");
        good = 0;
    }
    free(trace);
    if (good) {
        tu_remove_run(log_path);
        remove(trace_path);
    }
    return good;
}

int main(int argc, char **argv)
{
    int ok = 0;
    if (argc != 4)
        return 2;
    ok += check(argv[1], argv[2], SIGTERM, "sigterm", 143);
    ok += check(argv[1], argv[2], SIGINT, "sigint", 130);
    ok += check_card(argv[3], argv[2]);
    return tu_finish("test_sigterm", ok);
}
