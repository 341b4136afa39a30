/* Bring-up and rig runs over the HIL test double (whole program): `--check` passes on a
 * correct rig and names each injected misconfiguration, `--home` finds the centre, and a
 * run with a rig profile applies its wiring, offsets, I/O mode and supervision. Every
 * path ends with the card at 0 V, the watchdog stopped and the card closed. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lfjc_api.h"
#include "test_util.h"

static const char *fw, *tmp;

typedef struct {
    int rc;
    char *err, *report, *json, *trace;
} result;

static void result_free(result *r)
{
    free(r->err);
    free(r->report);
    free(r->json);
    free(r->trace);
    memset(r, 0, sizeof *r);
}

/* mode: "check", "home" or NULL for a run (agdi square 0.5 s unless extra says otherwise). */
static void run(const char *name, const char *mode, const char *rig_text, const char *double_rig,
                char *const extra[], result *r)
{
    char base[2048], rig_path[2100], report[2100], errp[2100], json[2100], trace[2100];
    char env_trace[2200], env_rig[600];
    char *a[48], *env[3];
    int n = 0, i;
    tu_path(base, sizeof base, tmp, name);
    snprintf(rig_path, sizeof rig_path, "%s.rig", base);
    snprintf(report, sizeof report, "%s.report.json", base);
    snprintf(errp, sizeof errp, "%s.stderr", base);
    snprintf(json, sizeof json, "%s.json", base);
    snprintf(trace, sizeof trace, "%s.trace", base);
    remove(report);
    remove(trace);
    tu_remove_run(base);
    if (rig_text != NULL) {
        FILE *f = fopen(rig_path, "w");
        if (f != NULL) {
            fputs(rig_text, f);
            fclose(f);
        }
    }
    a[n++] = (char *)fw;
    if (mode != NULL) {
        a[n++] = strcmp(mode, "check") == 0 ? "--check" : "--home";
        a[n++] = "--daq";
        a[n++] = "quanser";
        a[n++] = "--report";
        a[n++] = report;
    } else {
        n = tu_fw_argv(a, fw, "quanser", "agdi", "square", "0.5", base);
    }
    if (rig_text != NULL) {
        a[n++] = "--rig";
        a[n++] = rig_path;
    }
    for (i = 0; extra != NULL && extra[i] != NULL; i++)
        a[n++] = extra[i];
    a[n] = NULL;
    snprintf(env_trace, sizeof env_trace, "LFJC_HIL_TEST_DOUBLE_TRACE=%s", trace);
    snprintf(env_rig, sizeof env_rig, "LFJC_HIL_TEST_DOUBLE_RIG=%s", double_rig != NULL ? double_rig : "");
    env[0] = env_trace;
    env[1] = env_rig;
    env[2] = NULL;
    r->rc = tu_run(a, env, errp);
    r->err = tu_read_file(errp);
    r->report = tu_read_file(report);
    r->json = tu_read_file(json);
    r->trace = tu_read_file(trace);
}

/* "# key value" of the trace, or NAN. */
static double trace_value(const char *trace, const char *key)
{
    char pat[80];
    const char *p;
    snprintf(pat, sizeof pat, "# %s ", key);
    if (trace == NULL || (p = strstr(trace, pat)) == NULL)
        return NAN;
    return strtod(p + strlen(pat), NULL);
}

/* The card's last calls were 0 V -> watchdog stop -> close. */
static int ends_safe(const char *trace)
{
    const char *stop, *close_, *w;
    if (trace == NULL)
        return 0;
    close_ = strstr(trace, "hil_close 0\n");
    stop = strstr(trace, "hil_watchdog_stop 0\nhil_close 0\n");
    w = strstr(trace, "hil_write_analog 0\nhil_watchdog_stop 0\nhil_close 0\n");
    return close_ != NULL && stop != NULL && w != NULL && trace_value(trace, "last_written_volts") == 0.0 &&
           trace_value(trace, "watchdog_running_at_close") == 0.0;
}

static const char *const PROFILE = "board=q8_usb\ncard_options=update_rate=normal\n";

static int misconfig(const char *double_rig, const char *check_name)
{
    result r;
    char name[64];
    int good = 1;
    snprintf(name, sizeof name, "check_%s", double_rig);
    for (char *p = name; *p; p++)
        if (*p == '=' || *p == '.' || *p == '-')
            *p = '_';
    run(name, "check", PROFILE, double_rig, NULL, &r);
    if (r.rc != 30 || r.err == NULL || strstr(r.err, check_name) == NULL) {
        tu_fail(__FILE__, __LINE__, "%s: expected exit 30 naming %s, got %d: %s", double_rig, check_name, r.rc,
                r.err ? r.err : "");
        good = 0;
    }
    if (r.report == NULL || strstr(r.report, "\"ok\": false") == NULL) {
        tu_fail(__FILE__, __LINE__, "%s: report missing or not failed", double_rig);
        good = 0;
    }
    if (!ends_safe(r.trace)) {
        tu_fail(__FILE__, __LINE__, "%s: card not left at 0 V -> stop -> close", double_rig);
        good = 0;
    }
    result_free(&r);
    return good;
}

int main(int argc, char **argv)
{
    result r;
    int ok = 0;
    double v;
    if (argc != 3)
        return 2;
    fw = argv[1];
    tmp = argv[2];

    /* A correct rig passes, in both I/O modes. */
    run("check_ok", "check", PROFILE, NULL, NULL, &r);
    CHECK(r.rc == 0, "check on a correct rig exits 0 (%d: %s)", r.rc, r.err ? r.err : ""); ok++;
    CHECK(r.report != NULL && strstr(r.report, "\"ok\": true") != NULL && strstr(r.report, "\"watchdog_expired\": true"),
          "report: ok, watchdog expired when reloads stopped"); ok++;
    CHECK(ends_safe(r.trace), "check ends 0 V -> stop -> close"); ok++;
    CHECK(r.trace != NULL && strstr(r.trace, "# card_options update_rate=normal\n") != NULL &&
              strstr(r.trace, "hil_open 0\nhil_set_card_specific_options"),
          "card-specific options set right after hil_open"); ok++;
    CHECK(r.trace != NULL && strstr(r.trace, "hil_set_encoder_counts") == NULL,
          "a rig profile keeps the counters (no zeroing at open)"); ok++;
    CHECK(tu_json_number(r.report, "scale_ratio", &v) == 0 && fabs(v - 1.0) < 0.05, "scale ratio %g ~ 1", v); ok++;
    result_free(&r);
    {
        static const char rw[] = "board=q2_usb\nio_mode=read_write\n";
        run("check_rw", "check", rw, NULL, NULL, &r);
        CHECK(r.rc == 0 && trace_value(r.trace, "read_writes") > 500 && trace_value(r.trace, "reads") == 0.0,
              "check in read_write mode passes with one hil_read_write per sample (%d: %s)", r.rc,
              r.err ? r.err : "");
        ok++;
        CHECK(ends_safe(r.trace), "read_write check ends 0 V -> stop -> close"); ok++;
        result_free(&r);
    }

    /* Each misconfiguration of the rig is named, exit 30, at 0 V. */
    ok += misconfig("cart_sign=-1", "cart_encoder_sign");
    ok += misconfig("joint_sign=-1", "joint_encoder_sign");
    ok += misconfig("motor_sign=-1", "motor_sign");
    ok += misconfig("scale=0.25", "cart_scale");
    ok += misconfig("scale=4", "cart_scale");
    /* The profile's signs are what the check verifies: fixing them passes. */
    run("check_fixed", "check", "board=q8_usb\nencoder_signs=-1,1\nmotor_sign=-1\n", "cart_sign=-1,motor_sign=-1",
        NULL, &r);
    CHECK(r.rc == 0, "profile with the rig's signs passes (%d: %s)", r.rc, r.err ? r.err : ""); ok++;
    result_free(&r);

    /* Homing at the centre: the counters' values become the offsets. */
    run("home", "home", PROFILE, "start_counts=1234:-567", NULL, &r);
    CHECK(r.rc == 0 && r.report != NULL && strstr(r.report, "\"encoder_offsets\": [1234, -567]") != NULL,
          "home records the centre counts (%d: %s)", r.rc, r.report ? r.report : ""); ok++;
    CHECK(ends_safe(r.trace), "home ends 0 V -> stop -> close"); ok++;
    result_free(&r);

    {
        char *es[] = {"--home-method", "end_stop", "--half-travel", "0.3", NULL};
        run("home_end", "home", PROFILE, "end_stop=0.3,start_counts=1000:2000", es, &r);
        CHECK(r.rc == 0 && r.report != NULL && strstr(r.report, "\"encoder_offsets\": [1000, 2000]") != NULL &&
                  strstr(r.report, "\"method\": \"end_stop\"") != NULL && ends_safe(r.trace),
              "end-stop homing: stall at -0.3 m plus the 0.3 m half travel finds the centre (%d: %s)", r.rc,
              r.report ? r.report : "");
        ok++;
        result_free(&r);
        es[3] = "0.1";
        run("home_no_stop", "home", PROFILE, NULL, es, &r);
        CHECK(r.rc == 32 && r.report == NULL && ends_safe(r.trace),
              "no end stop within two half travels: exit 32, no calibration, 0 V (%d)", r.rc);
        ok++;
        result_free(&r);
    }
    run("home_moving", "home", PROFILE, "start_velocity=0.1", NULL, &r);
    CHECK(r.rc == 31 && r.report == NULL && r.err != NULL && strstr(r.err, "hold them still") != NULL &&
              ends_safe(r.trace),
          "home with the carts moving: exit 31, no calibration, 0 V (%d: %s)", r.rc, r.err ? r.err : ""); ok++;
    result_free(&r);

    /* Runs with a profile. */
    run("run_offsets", NULL, "board=q8_usb\nencoder_offsets=1234,-567\n", "start_counts=1234:-567", NULL, &r);
    {
        char csv[2048];
        char *header = NULL;
        double *data = NULL;
        int ncols = 0;
        long rows;
        tu_path(csv, sizeof csv, tmp, "run_offsets");
        rows = tu_read_csv(csv, &header, &data, &ncols);
        double steps = -1; /* 500 periods, fewer rows if the loop skipped some (overrun policy) */
        (void)tu_json_number(r.json, "steps", &steps);
        CHECK(r.rc == 0 && rows == (long)steps && rows > 400 && data[2] == 0.0 && data[3] == 0.0,
              "calibrated offsets put the carts at 0 at the start (%d, rows %ld, x_c %g)", r.rc, rows,
              rows > 0 ? data[2] : NAN);
        ok++;
        free(header);
        free(data);
    }
    result_free(&r);
    run("run_rw", NULL, "board=q8_usb\nio_mode=read_write\n", NULL, NULL, &r);
    /* One call per sample run: a loaded machine may skip periods (loop.c's overrun policy), so
     * the count is the sidecar's steps, not the 500 periods. */
    v = -1;
    (void)tu_json_number(r.json, "steps", &v);
    CHECK(r.rc == 0 && v > 400 && trace_value(r.trace, "read_writes") == v && trace_value(r.trace, "reads") == 0.0 &&
              trace_value(r.trace, "writes") <= 3,
          "read_write run: one hil_read_write per sample, analog writes only at open and close (%d, %g of %g, %g)",
          r.rc, trace_value(r.trace, "read_writes"), v, trace_value(r.trace, "writes"));
    ok++;
    CHECK(ends_safe(r.trace), "read_write run ends 0 V -> stop -> close"); ok++;
    {
        char b[32] = "";
        CHECK(tu_json_string(r.json, "board", b, sizeof b) == 0 && strcmp(b, "q8_usb") == 0,
              "the sidecar names the profile's board (%s)", b);
        ok++;
    }
    result_free(&r);
    run("run_estop", NULL, "board=q8_usb\nestop_line=2\nestop_active_level=0\n", "estop_line=2,estop_at=200", NULL, &r);
    {
        /* The double trips at its 200th read; periods skipped before it (overruns on a loaded
         * machine) move the sample index on by as many. */
        double skipped = 0;
        (void)tu_json_number(r.json, "skipped_periods", &skipped);
        CHECK(r.rc == 24 && tu_json_number(r.json, "stop_step", &v) == 0 && v >= 200 && v <= 200 + skipped &&
                  ends_safe(r.trace),
              "E-stop line tripping at read 200 stops there, exit 24, 0 V (%d, step %g, %g skipped)", r.rc, v,
              skipped);
    }
    ok++;
    result_free(&r);
    run("run_rms", NULL, "board=q8_usb\nrms_limit=0.5\nrms_window=0.05\n", NULL, NULL, &r);
    CHECK(r.rc == 23 && r.json != NULL && strstr(r.json, "voltage_rms") != NULL && ends_safe(r.trace),
          "RMS voltage limit stops the run, exit 23, 0 V (%d: %s)", r.rc, r.err ? r.err : ""); ok++;
    result_free(&r);
    {
        char *amp[] = {"--amplitude", "0.28", NULL};
        run("run_brake", NULL, "board=q8_usb\nrms_limit=0\n", NULL, amp, &r);
        CHECK(r.rc == 22 && r.json != NULL && strstr(r.json, "braking_zone") != NULL && ends_safe(r.trace),
              "a 0.28 m square reaches the braking zone before the 0.3 m limit, exit 22 (%d: %s)", r.rc,
              r.err ? r.err : "");
        ok++;
        result_free(&r);
        amp[1] = "0.3";
        run("run_ref", NULL, "board=q8_usb\n", NULL, amp, &r);
        CHECK(r.rc == 2 && r.json == NULL && r.trace == NULL && r.err != NULL && strstr(r.err, "--amplitude") != NULL,
              "a reference reaching the limit is refused before the board opens (%d)", r.rc);
        ok++;
        result_free(&r);
    }
    run("run_latency", NULL, "board=q8_usb\n", "latency_us=3000", NULL, &r);
    {
        double steps = 0, wall = 0;
        CHECK(tu_json_number(r.json, "steps", &steps) == 0 && tu_json_number(r.json, "wall_time_s", &wall) == 0 &&
                  steps > 0 && wall / steps >= 3e-3 && ends_safe(r.trace),
              "3 ms injected read latency: each sample takes >= 3 ms (%g s for %g steps)", wall, steps);
        ok++;
    }
    result_free(&r);
    run("run_crash", NULL, "board=q8_usb\n", "crash_at=100", NULL, &r);
    CHECK(r.rc == 128 + 11 && trace_value(r.trace, "crashed") == 1.0 && trace_value(r.trace, "last_written_volts") == 0.0,
          "SIGSEGV mid-run: killed by the signal, 0 V written from the handler (%d)", r.rc);
    ok++;
    result_free(&r);
    {
        /* every fatal signal, not only SIGSEGV: an illegal instruction, a trap, a bad system call */
        static const int sigs[] = {SIGILL, SIGTRAP, SIGSYS, SIGBUS, SIGFPE, SIGABRT};
        size_t i;
        for (i = 0; i < sizeof sigs / sizeof sigs[0]; i++) {
            char spec[64];
            snprintf(spec, sizeof spec, "crash_at=100,crash_signal=%d", sigs[i]);
            run("run_crash_sig", NULL, "board=q8_usb\n", spec, NULL, &r);
            CHECK(r.rc == 128 + sigs[i] && trace_value(r.trace, "crashed") == 1.0 &&
                      trace_value(r.trace, "last_written_volts") == 0.0,
                  "signal %d mid-run: killed by it, 0 V written from the handler (%d)", sigs[i], r.rc);
            ok++;
            result_free(&r);
        }
    }

    /* Bad profiles: one line, exit 2, nothing opened. */
    run("bad_key", "check", "board=q8_usb\ncolour=red\n", NULL, NULL, &r);
    CHECK(r.rc == 2 && r.trace == NULL && tu_count_lines(r.err) == 1 && strstr(r.err, ":2: colour") != NULL,
          "unknown key: exit 2 naming the line (%d: %s)", r.rc, r.err ? r.err : ""); ok++;
    result_free(&r);
    run("bad_gain", NULL, "amplifier_gain=3\ndac_range=3\n", NULL, NULL, &r);
    CHECK(r.rc == 2 && r.trace == NULL && r.err != NULL && strstr(r.err, "amplifier gain 3") != NULL,
          "a voltage limit the DAC cannot reach after the gain is refused (%d: %s)", r.rc, r.err ? r.err : ""); ok++;
    result_free(&r);
    run("bad_sign", NULL, "encoder_signs=1,0\n", NULL, NULL, &r);
    CHECK(r.rc == 2 && r.err != NULL && strstr(r.err, "encoder_signs") != NULL, "sign 0 refused (%d)", r.rc); ok++;
    result_free(&r);
    return tu_finish("test_rig_check", ok);
}
