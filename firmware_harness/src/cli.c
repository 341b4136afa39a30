#define _POSIX_C_SOURCE 200809L
#include "cli.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controllers.h"
#include "lfjc_api.h"

static const struct {
    const char *name;
    daq_fault_kind kind;
} fault_kinds[] = {
    {"sensor-nan", DAQ_FAULT_SENSOR_NAN},     {"sensor-stuck", DAQ_FAULT_SENSOR_STUCK},
    {"sensor-jump", DAQ_FAULT_SENSOR_JUMP},   {"read-error", DAQ_FAULT_READ_ERROR},
    {"write-error", DAQ_FAULT_WRITE_ERROR},   {"write-error-sticky", DAQ_FAULT_WRITE_ERROR_STICKY},
    {"velocity-huge", DAQ_FAULT_VELOCITY_HUGE},
};

/* "agdi,gdi,lqi,lqr": the laws of controllers.c's table (ctrl_names without the spaces). */
static const char *law_choices(void)
{
    static char out[128];
    const char *s = ctrl_names();
    size_t n = 0;
    for (; *s != '\0' && n + 1 < sizeof out; s++)
        if (*s != ' ')
            out[n++] = *s;
    out[n] = '\0';
    return out;
}

void cli_usage(void)
{
    printf("usage: lfjc_fw --daq {sim,quanser} [--board {q2_usb,q8_usb,qpid_e}]\n"
           "               --controller {%s} --reference {square,sine}\n"
           "               [--frequency HZ] [--amplitude M] --duration S --log FILE.csv\n"
           "               [--fast] [--sensor {rig,ideal}] [--fault KIND@STEP]\n"
           "               [--manifest-sha256 HEX] [--rig PROFILE] [--log-precision {schema,full}]\n"
           "               [--scenario FILE] (sim only; the flat file lfjc run writes)\n"
           "               [--max-consecutive-overruns N] [--max-overruns M] (0: no limit)\n"
           "               [--gains FILE] (the flat file lfjc run writes: runtime gains)\n"
           "               [--stop-with-parent PID] (stop when the process PID that started us ends)\n"
           "       lfjc_fw --check --daq quanser [--rig PROFILE] --report REPORT.json\n"
           "               [--pulse-volts V] [--pulse-duration S] [--max-displacement M]\n"
           "               [--scale-tolerance F] [--gain-tolerance F]\n"
           "       lfjc_fw --home --daq quanser [--rig PROFILE] --report CENTRE.json\n"
           "               [--home-method {centre,end_stop}] [--half-travel M] [--home-volts V]\n"
           "fault kinds: sensor-nan, sensor-stuck, sensor-jump, read-error, write-error,\n"
           "             write-error-sticky, velocity-huge (with --sensor ideal);\n"
           "             latency@STEP:US[:EVERY] adds US us to the write of every EVERY-th sample from STEP\n"
           "defaults: --frequency %g --amplitude %g (from the generated config), --sensor rig,\n"
           "          --max-consecutive-overruns %d --max-overruns %d\n",
           law_choices(), (double)LFJC_REF_FREQUENCY, (double)LFJC_REF_AMPLITUDE,
           FW_DEFAULT_MAX_CONSECUTIVE_OVERRUNS, FW_DEFAULT_MAX_OVERRUNS);
}

static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    *out = strtod(s, &end);
    return end != s && *end == '\0' && errno == 0 && isfinite(*out) ? 0 : -1;
}

static int parse_fault(const char *s, daq_fault *f, char *err, size_t errlen)
{
    const char *at = strchr(s, '@');
    size_t i, n;
    char *end;
    long step;
    if (at == NULL) {
        snprintf(err, errlen, "--fault: '%s' is not KIND@STEP", s);
        return -1;
    }
    n = (size_t)(at - s);
    for (i = 0; i < sizeof fault_kinds / sizeof fault_kinds[0]; i++)
        if (strlen(fault_kinds[i].name) == n && strncmp(fault_kinds[i].name, s, n) == 0)
            break;
    if (i == sizeof fault_kinds / sizeof fault_kinds[0]) {
        snprintf(err, errlen,
                 "--fault: unknown kind '%.*s' (sensor-nan, sensor-stuck, sensor-jump, "
                 "read-error, write-error, write-error-sticky, velocity-huge)", (int)n, s);
        return -1;
    }
    errno = 0;
    step = strtol(at + 1, &end, 10);
    if (end == at + 1 || *end != '\0' || errno != 0 || step < 0 || !isdigit((unsigned char)at[1])) {
        snprintf(err, errlen, "--fault: step '%s' is not a sample index >= 0", at + 1);
        return -1;
    }
    f->kind = fault_kinds[i].kind;
    f->step = step;
    return 0;
}

static int parse_count(const char *s, long *out)
{
    char *end;
    if (!isdigit((unsigned char)s[0]))
        return -1;
    errno = 0;
    *out = strtol(s, &end, 10);
    return end != s && *end == '\0' && errno == 0 && *out >= 0 ? 0 : -1;
}

/* latency@STEP:US[:EVERY] */
static int parse_latency_fault(const char *v, fw_options *o, char *err, size_t errlen)
{
    char buf[96], *p, *q;
    long every = 1;
    if (strlen(v) >= sizeof buf)
        goto bad;
    memcpy(buf, v + strlen("latency@"), strlen(v) - strlen("latency@") + 1);
    p = strchr(buf, ':');
    if (p == NULL)
        goto bad;
    *p++ = '\0';
    q = strchr(p, ':');
    if (q != NULL)
        *q++ = '\0';
    if (parse_count(buf, &o->latency_step) != 0 || parse_count(p, &o->latency_us) != 0 ||
        o->latency_us < 1 || o->latency_us > 10000000L || (q != NULL && (parse_count(q, &every) != 0 || every < 1)))
        goto bad;
    o->latency_every = every;
    return 0;
bad:
    snprintf(err, errlen, "--fault: '%s' is not latency@STEP:US[:EVERY] (STEP >= 0, 1 <= US <= 1e7, "
             "EVERY >= 1)", v);
    return -1;
}

static int is_hex64(const char *s)
{
    size_t i;
    for (i = 0; s[i] != '\0'; i++)
        if (!isxdigit((unsigned char)s[i]))
            return 0;
    return i == 64;
}

/* A path option's value (not empty) into *dst; -1 with the message in err. */
static int take_path(const char *opt, const char *v, const char **dst, char *err, size_t errlen)
{
    if (v[0] == '\0') {
        snprintf(err, errlen, "%s: empty path", opt);
        return -1;
    }
    *dst = v;
    return 0;
}

/* An option with two spellings: *dst = 0 for first, 1 for second; -1 with the message in err. */
static int take_choice(const char *opt, const char *v, const char *first, const char *second, int *dst,
                       char *err, size_t errlen)
{
    if (strcmp(v, first) == 0)
        *dst = 0;
    else if (strcmp(v, second) == 0)
        *dst = 1;
    else {
        snprintf(err, errlen, "%s: '%s' is not %s or %s", opt, v, first, second);
        return -1;
    }
    return 0;
}

/* A number in [lo, hi] into *dst; -1 with "OPT: 'V' is not WHAT in [lo, hi]UNIT" in err. */
static int take_in_range(const char *opt, const char *v, double lo, double hi, const char *what,
                         const char *unit, double *dst, char *err, size_t errlen)
{
    double d;
    if (parse_double(v, &d) != 0 || d < lo || d > hi) {
        snprintf(err, errlen, "%s: '%s' is not %s in [%g, %g]%s", opt, v, what, lo, hi, unit);
        return -1;
    }
    *dst = d;
    return 0;
}

int cli_parse(int argc, char **argv, fw_options *o, char *err, size_t errlen)
{
    int i;
    int have_duration = 0;
    memset(o, 0, sizeof *o);
    o->frequency_hz = LFJC_REF_FREQUENCY;
    o->amplitude_m = LFJC_REF_AMPLITUDE;
    o->fault.kind = DAQ_FAULT_NONE;
    o->pulse_volts = 1.0;
    o->pulse_s = 0.2;
    o->max_displacement_m = 0.05;
    o->scale_tolerance = 3.0;
    o->gain_tolerance = 0.2;
    o->half_travel_m = 0.0; /* required with end_stop: measured on the rig */
    o->home_volts = 0.6;
    o->max_consecutive_overruns = FW_DEFAULT_MAX_CONSECUTIVE_OVERRUNS;
    o->max_overruns = FW_DEFAULT_MAX_OVERRUNS;

    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        int takes_value = 1;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            o->help = 1;
            return 0;
        } else if (strcmp(a, "--fast") == 0) {
            o->fast = 1;
            takes_value = 0;
        } else if (strcmp(a, "--check") == 0 || strcmp(a, "--home") == 0) {
            if (o->mode != FW_MODE_RUN) {
                snprintf(err, errlen, "%s: only one of --check and --home", a);
                return -1;
            }
            o->mode = strcmp(a, "--check") == 0 ? FW_MODE_CHECK : FW_MODE_HOME;
            takes_value = 0;
        } else if (strncmp(a, "--", 2) != 0) {
            snprintf(err, errlen, "unexpected argument '%s'", a);
            return -1;
        } else if (v == NULL) {
            snprintf(err, errlen, "%s: missing value", a);
            return -1;
        } else if (strcmp(a, "--daq") == 0) {
            o->daq = v;
        } else if (strcmp(a, "--board") == 0) {
            o->board = v;
        } else if (strcmp(a, "--controller") == 0) {
            o->controller = v;
        } else if (strcmp(a, "--reference") == 0) {
            int sine;
            if (take_choice("--reference", v, "square", "sine", &sine, err, errlen) != 0)
                return -1;
            o->shape = sine ? REF_SINE : REF_SQUARE;
            o->reference = v;
        } else if (strcmp(a, "--frequency") == 0) {
            if (parse_double(v, &o->frequency_hz) != 0 || o->frequency_hz <= 0.0 ||
                o->frequency_hz >= 0.5 / LFJC_T_S) {
                snprintf(err, errlen, "--frequency: '%s' is not a number in (0, %g) Hz", v,
                         0.5 / LFJC_T_S);
                return -1;
            }
        } else if (strcmp(a, "--amplitude") == 0) {
            if (parse_double(v, &o->amplitude_m) != 0 || o->amplitude_m < 0.0) {
                snprintf(err, errlen, "--amplitude: '%s' is not a number >= 0 (m)", v);
                return -1;
            }
        } else if (strcmp(a, "--duration") == 0) {
            if (parse_double(v, &o->duration_s) != 0 || o->duration_s <= 0.0) {
                snprintf(err, errlen, "--duration: '%s' is not a number > 0 (s)", v);
                return -1;
            }
            have_duration = 1;
        } else if (strcmp(a, "--log") == 0) {
            if (take_path("--log", v, &o->log_path, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--sensor") == 0) {
            if (take_choice("--sensor", v, "rig", "ideal", &o->ideal, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--fault") == 0 && strncmp(v, "latency@", 8) == 0) {
            if (parse_latency_fault(v, o, err, errlen) != 0)
                return -1;
            o->fault_text = v;
        } else if (strcmp(a, "--fault") == 0) {
            if (parse_fault(v, &o->fault, err, errlen) != 0)
                return -1;
            o->fault_text = v;
        } else if (strcmp(a, "--rig") == 0) {
            if (take_path("--rig", v, &o->rig_path, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--report") == 0) {
            if (take_path("--report", v, &o->report_path, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--pulse-volts") == 0) {
            if (take_in_range("--pulse-volts", v, 0.1, 2.0, "a number", " V",
                              &o->pulse_volts, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--pulse-duration") == 0) {
            if (take_in_range("--pulse-duration", v, 0.01, 1.0, "a number", " s",
                              &o->pulse_s, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--max-displacement") == 0) {
            if (take_in_range("--max-displacement", v, 0.005, 0.1, "a number", " m",
                              &o->max_displacement_m, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--scale-tolerance") == 0) {
            if (take_in_range("--scale-tolerance", v, 1.1, 10.0, "a factor", "",
                              &o->scale_tolerance, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--gain-tolerance") == 0) {
            if (take_in_range("--gain-tolerance", v, 0.05, 0.9, "a fraction", "",
                              &o->gain_tolerance, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--home-method") == 0) {
            if (take_choice("--home-method", v, "centre", "end_stop", &o->home_end_stop, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--half-travel") == 0) {
            if (take_in_range("--half-travel", v, 0.05, 0.5, "a number", " m",
                              &o->half_travel_m, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--home-volts") == 0) {
            if (take_in_range("--home-volts", v, 0.2, 2.0, "a number", " V",
                              &o->home_volts, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--max-consecutive-overruns") == 0 || strcmp(a, "--max-overruns") == 0) {
            long n;
            if (parse_count(v, &n) != 0) {
                snprintf(err, errlen, "%s: '%s' is not a count >= 0 (0: no limit)", a, v);
                return -1;
            }
            if (a[6] == 'c')
                o->max_consecutive_overruns = n;
            else
                o->max_overruns = n;
        } else if (strcmp(a, "--stop-with-parent") == 0) {
            long n;
            if (parse_count(v, &n) != 0 || n < 1) {
                snprintf(err, errlen, "--stop-with-parent: '%s' is not a process id", v);
                return -1;
            }
            o->parent_pid = n;
        } else if (strcmp(a, "--gains") == 0) {
            if (take_path("--gains", v, &o->gains_path, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--scenario") == 0) {
            if (take_path("--scenario", v, &o->scenario_path, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--log-precision") == 0) {
            if (take_choice("--log-precision", v, "schema", "full", &o->full_precision, err, errlen) != 0)
                return -1;
        } else if (strcmp(a, "--manifest-sha256") == 0) {
            if (!is_hex64(v)) {
                snprintf(err, errlen, "--manifest-sha256: '%s' is not 64 hex digits", v);
                return -1;
            }
            o->manifest_sha256 = v;
        } else {
            snprintf(err, errlen, "unknown option '%s' (see --help)", a);
            return -1;
        }
        if (takes_value)
            i++;
    }
    if (o->daq == NULL) {
        snprintf(err, errlen, "--daq is required (sim or quanser)");
        return -1;
    }
    if (o->mode != FW_MODE_RUN) {
        const char *m = o->mode == FW_MODE_CHECK ? "--check" : "--home";
        if (o->report_path == NULL) {
            snprintf(err, errlen, "%s: --report is required (JSON path)", m);
            return -1;
        }
        if (o->home_end_stop && (o->mode != FW_MODE_HOME || o->half_travel_m == 0.0)) {
            snprintf(err, errlen, "--home-method end_stop: only with --home, and needs --half-travel M (the "
                                  "measured distance from the -x end stop to the centre)");
            return -1;
        }
        if (o->controller != NULL || o->reference != NULL || have_duration || o->log_path != NULL ||
            o->fast || o->fault.kind != DAQ_FAULT_NONE) {
            snprintf(err, errlen, "%s: takes no run options (--controller, --reference, --duration, "
                                  "--log, --fast, --fault)", m);
            return -1;
        }
        return 0;
    }
    if (o->controller == NULL) {
        snprintf(err, errlen, "--controller is required (%s)", ctrl_names());
        return -1;
    }
    if (o->reference == NULL) {
        snprintf(err, errlen, "--reference is required (square or sine)");
        return -1;
    }
    if (!have_duration) {
        snprintf(err, errlen, "--duration is required (s)");
        return -1;
    }
    if (o->log_path == NULL) {
        snprintf(err, errlen, "--log is required (CSV path)");
        return -1;
    }
    if (o->fault.kind == DAQ_FAULT_VELOCITY_HUGE && !o->ideal) {
        snprintf(err, errlen, "--fault: velocity-huge needs --sensor ideal (rig velocities come "
                              "from the filter)");
        return -1;
    }
    return 0;
}
