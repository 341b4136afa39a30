/* TEST DOUBLE of the Quanser HIL library, over the virtual cart (lfjc_plant_step).
 * It records every call, the watchdog expiration state and the last written voltage,
 * and can inject errors, so that daq_quanser.c runs in ctest without the SDK. Each
 * encoder read is one sample: the plant advances T_s under the held voltage first. */
#define _POSIX_C_SOURCE 200809L
#include "hil.h"
#include "hil_test_double.h"
#include "quanser_messages.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <signal.h>
#include <time.h>

#include "lfjc_api.h"
#include "lfjc_plant.h"

#define HTD_MAX_RECORD 400000L

struct tag_card {
    int open;
};

static struct tag_card the_card;

#define HTD_TASK_MAX_BUFFER 64

struct tag_task {
    int exists, running;
};

static struct tag_task the_task;

static struct {
    unsigned char func[HTD_MAX_RECORD];
    double arg[HTD_MAX_RECORD];
    long n;       /* calls recorded */
    long dropped; /* calls past the record's capacity */
    long count[HTD_N_FUNCS];
    long fail_nth[HTD_N_FUNCS];
    long expire_at;
    int env_read;
    lfjc_real x[4];
    double u_held, last_written, expiration;
    int expired, watchdog_running, reads;
    int32_t counter_offset[2];
    int quad[2];
    char card_options[256];
    /* timed watchdog */
    double wd_timeout_s;
    long long wd_last_ns;
    /* physical rig */
    int phys_sign[2], motor_sign;
    double scale;
    double amp_gain;              /* the amplifier's gain: motor volts per DAC volt */
    double coulomb[2], coulomb_v; /* Coulomb friction of both carts (N), smooth-sign scale (m/s) */
    long latency_us, jitter_us;
    int estop_line;
    long estop_at;
    long crash_at;
    int crash_signal;             /* the signal crash_at raises (default SIGSEGV) */
    int crashed;
    double end_stop;
    unsigned long rng;
    long late_from;
    /* board-clocked task */
    t_uint32 task_enc[2], task_n_enc, task_din[1], task_n_din, task_n_ao, task_buffer;
    int task_clock, task_mode;
    double task_frequency;
    long long task_start_ns, task_period_ns;
    long task_next_tick;      /* index of the next sample the board takes */
    long task_overflows;
    int task_overflow_error;  /* error mode: the next read fails */
    int32_t task_ring_enc[HTD_TASK_MAX_BUFFER][2];
    t_boolean task_ring_din[HTD_TASK_MAX_BUFFER];
    long task_ring_head, task_ring_n;
    int task_out_pending;
    double task_out;
    long task_output_underflows; /* samples that found no command to write */
} td;

static const char *const names[HTD_N_FUNCS] = {
    "hil_open", "hil_close", "hil_set_encoder_counts", "hil_set_encoder_quadrature_mode",
    "hil_set_analog_output_ranges", "hil_read_encoder", "hil_write_analog",
    "hil_watchdog_set_analog_expiration_state", "hil_watchdog_start", "hil_watchdog_reload",
    "hil_watchdog_stop", "hil_watchdog_clear", "hil_set_card_specific_options", "hil_read",
    "hil_read_write", "hil_task_create_reader_writer", "hil_task_set_buffer_overflow_mode",
    "hil_task_get_buffer_overflows", "hil_task_start", "hil_task_read_write", "hil_task_stop",
    "hil_task_delete", "hil_task_write"};

void htd_reset(void)
{
    int i;
    memset(&td, 0, sizeof td);
    for (i = 0; i < HTD_N_FUNCS; i++)
        td.fail_nth[i] = -1;
    td.expire_at = -1;
    td.last_written = NAN; /* nothing written yet */
    td.expiration = NAN;
    td.phys_sign[0] = td.phys_sign[1] = 1;
    td.motor_sign = 1;
    td.scale = 1.0;
    td.amp_gain = 1.0;
    td.coulomb_v = 0.002; /* [twin].coulomb_velocity of the default config */
    td.estop_line = -1;
    td.estop_at = -1;
    td.crash_at = -1;
    td.crash_signal = SIGSEGV;
    td.rng = 12345u;
    the_card.open = 0;
    the_task.exists = the_task.running = 0;
}

static long long now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

void htd_set_rig(const char *spec)
{
    char buf[512], *tok, *save = NULL;
    snprintf(buf, sizeof buf, "%s", spec);
    for (tok = strtok_r(buf, ",", &save); tok != NULL; tok = strtok_r(NULL, ",", &save)) {
        char *eq = strchr(tok, '=');
        const char *v;
        if (eq == NULL)
            continue;
        *eq = '\0';
        v = eq + 1;
        if (strcmp(tok, "cart_sign") == 0) td.phys_sign[0] = atoi(v) < 0 ? -1 : 1;
        else if (strcmp(tok, "joint_sign") == 0) td.phys_sign[1] = atoi(v) < 0 ? -1 : 1;
        else if (strcmp(tok, "motor_sign") == 0) td.motor_sign = atoi(v) < 0 ? -1 : 1;
        else if (strcmp(tok, "scale") == 0) td.scale = atof(v);
        else if (strcmp(tok, "amp_gain") == 0) td.amp_gain = atof(v);
        else if (strcmp(tok, "coulomb_velocity") == 0) td.coulomb_v = atof(v);
        else if (strcmp(tok, "coulomb") == 0) {
            const char *colon = strchr(v, ':');
            td.coulomb[0] = atof(v);
            td.coulomb[1] = colon != NULL ? atof(colon + 1) : 0.0;
        }
        else if (strcmp(tok, "latency_us") == 0) td.latency_us = atol(v);
        else if (strcmp(tok, "jitter_us") == 0) td.jitter_us = atol(v);
        else if (strcmp(tok, "estop_line") == 0) td.estop_line = atoi(v);
        else if (strcmp(tok, "estop_at") == 0) td.estop_at = atol(v);
        else if (strcmp(tok, "crash_at") == 0) td.crash_at = atol(v);
        else if (strcmp(tok, "crash_signal") == 0) td.crash_signal = atoi(v);
        else if (strcmp(tok, "end_stop") == 0) td.end_stop = atof(v);
        else if (strcmp(tok, "late_from") == 0) td.late_from = atol(v);
        else if (strcmp(tok, "start_velocity") == 0) td.x[2] = td.x[3] = (lfjc_real)atof(v);
        else if (strcmp(tok, "start_counts") == 0) {
            const char *colon = strchr(v, ':');
            td.counter_offset[0] = (int32_t)atol(v);
            td.counter_offset[1] = colon != NULL ? (int32_t)atol(colon + 1) : 0;
        }
    }
}

static void read_env(void)
{
    const char *s;
    if (td.env_read)
        return;
    td.env_read = 1;
    if ((s = getenv("LFJC_HIL_TEST_DOUBLE_FAIL")) != NULL) {
        const char *at = strchr(s, '@');
        int i;
        for (i = 0; at != NULL && i < HTD_N_FUNCS; i++)
            if (strlen(names[i]) == (size_t)(at - s) && strncmp(names[i], s, (size_t)(at - s)) == 0)
                td.fail_nth[i] = atol(at + 1);
    }
    if ((s = getenv("LFJC_HIL_TEST_DOUBLE_EXPIRE_AT")) != NULL)
        td.expire_at = atol(s);
    if ((s = getenv("LFJC_HIL_TEST_DOUBLE_RIG")) != NULL)
        htd_set_rig(s);
}

static int initialised;

/* Records a call; returns the injected error for it, or 0. */
static t_error record(htd_func f, double arg)
{
    long nth;
    if (!initialised) {
        htd_reset();
        initialised = 1;
    }
    read_env();
    nth = td.count[f]++;
    if (td.n < HTD_MAX_RECORD) {
        td.func[td.n] = (unsigned char)f;
        td.arg[td.n] = arg;
        td.n++;
    } else {
        td.dropped++;
    }
    return td.fail_nth[f] == nth ? -QERR_INJECTED_BY_TEST_DOUBLE : 0;
}

void htd_fail_call(htd_func func, long nth)
{
    if (!initialised) {
        htd_reset();
        initialised = 1;
    }
    td.env_read = 1; /* programmatic injection wins over the environment */
    td.fail_nth[func] = nth;
}

void htd_expire_at_reload(long nth)
{
    if (!initialised) {
        htd_reset();
        initialised = 1;
    }
    td.env_read = 1;
    td.expire_at = nth;
}

long htd_n_calls(void) { return td.n; }
htd_func htd_call(long i) { return (htd_func)td.func[i]; }
double htd_call_arg(long i) { return td.arg[i]; }
long htd_count(htd_func func) { return td.count[func]; }
const char *htd_func_name(htd_func func) { return names[func]; }
double htd_last_written_volts(void) { return td.last_written; }
double htd_expiration_volts(void) { return td.expiration; }
int htd_quadrature_mode(int channel) { return td.quad[channel]; }
int htd_card_open(void) { return the_card.open; }
const char *htd_card_options(void) { return td.card_options; }
int htd_watchdog_expired(void) { return td.expired; }
double htd_output_volts(void) { return td.u_held; }
int htd_task_exists(void) { return the_task.exists; }
int htd_task_running(void) { return the_task.running; }
double htd_task_frequency(void) { return td.task_frequency; }
int htd_task_clock(void) { return td.task_clock; }
long htd_task_overflows(void) { return td.task_overflows; }

/* A timed watchdog: expired once no reload came within the timeout. */
static void check_watchdog(void)
{
    if (td.watchdog_running && !td.expired && td.wd_timeout_s > 0.0 &&
        (double)(now_ns() - td.wd_last_ns) * 1e-9 > td.wd_timeout_s) {
        td.expired = 1;
        td.u_held = td.expiration; /* the card drives its expiration state */
    }
}

static void io_delay(void)
{
    long us = td.latency_us;
    if (td.reads < td.late_from)
        return;
    if (td.jitter_us > 0) {
        td.rng = td.rng * 1103515245u + 12345u;
        us += (long)((td.rng >> 16) % (unsigned long)(td.jitter_us + 1));
    }
    if (us > 0) {
        struct timespec d;
        d.tv_sec = us / 1000000L;
        d.tv_nsec = (us % 1000000L) * 1000L;
        while (nanosleep(&d, &d) != 0)
            ;
    }
}

static int check_card(t_card card)
{
    return card == &the_card && the_card.open;
}

t_error hil_open(const char *card_type, const char *card_identifier, t_card *card)
{
    t_error r = record(HTD_OPEN, 0.0);
    (void)card_identifier;
    if (r < 0)
        return r;
    if (strcmp(card_type, "q2_usb") != 0 && strcmp(card_type, "q8_usb") != 0 &&
        strcmp(card_type, "qpid_e") != 0)
        return -QERR_INVALID_CARD_TYPE;
    the_card.open = 1;
    *card = &the_card;
    return 0;
}

static void write_trace(void)
{
    const char *path = getenv("LFJC_HIL_TEST_DOUBLE_TRACE");
    FILE *f;
    long i;
    if (path == NULL)
        return;
    f = fopen(path, "w");
    if (f == NULL)
        return;
    for (i = 0; i < td.n; i++)
        fprintf(f, "%s %.17g\n", names[td.func[i]], td.arg[i]);
    fprintf(f, "# last_written_volts %.17g\n", td.last_written);
    fprintf(f, "# expiration_volts %.17g\n", td.expiration);
    fprintf(f, "# output_volts %.17g\n", td.u_held);
    fprintf(f, "# reloads %ld\n", td.count[HTD_WD_RELOAD]);
    fprintf(f, "# reads %ld\n", td.count[HTD_READ_ENCODER]);
    fprintf(f, "# writes %ld\n", td.count[HTD_WRITE_ANALOG]);
    fprintf(f, "# quadrature %d %d\n", td.quad[0], td.quad[1]);
    fprintf(f, "# watchdog_running_at_close %d\n", td.watchdog_running);
    fprintf(f, "# dropped %ld\n", td.dropped);
    fprintf(f, "# read_writes %ld\n", td.count[HTD_READ_WRITE]);
    fprintf(f, "# hil_reads %ld\n", td.count[HTD_READ]);
    fprintf(f, "# card_options %s\n", td.card_options[0] ? td.card_options : "-");
    fprintf(f, "# watchdog_expired %d\n", td.expired);
    fprintf(f, "# crashed %d\n", td.crashed);
    fprintf(f, "# task_read_writes %ld\n", td.count[HTD_TASK_READ_WRITE]);
    fprintf(f, "# task_running_at_close %d\n", the_task.running);
    fprintf(f, "# task_exists_at_close %d\n", the_task.exists);
    fprintf(f, "# task_frequency %.17g\n", td.task_frequency);
    fprintf(f, "# task_clock %d\n", td.task_clock);
    fprintf(f, "# task_samples %ld\n", td.task_next_tick);
    fprintf(f, "# task_overflows %ld\n", td.task_overflows);
    fprintf(f, "# task_output_underflows %ld\n", td.task_output_underflows);
    fclose(f);
}

t_error hil_close(t_card card)
{
    t_error r = record(HTD_CLOSE, 0.0);
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    the_card.open = 0;
    write_trace();
    return 0;
}

/* What encoder channel ch of the card counts: the physical wiring and scale of the rig. */
static int32_t channel_counts(t_uint32 ch)
{
    if (ch >= 2)
        return 0;
    return td.phys_sign[ch] * (int32_t)nearbyint(td.x[ch] * td.scale / LFJC_ENCODER_M_PER_COUNT) +
           td.counter_offset[ch];
}

/* One sample of the plant under the held output (the motor's leads as wired). */
static void advance_plant(void)
{
    if (td.crash_at >= 0 && td.reads == td.crash_at && !td.crashed) {
        /* A crash of the program using the card (the trace is written by the next
         * analog write: the fatal-signal path's 0 V). */
        td.crashed = 1;
        raise(td.crash_signal);
    }
    if (td.reads++ > 0) {
        lfjc_real next[4];
        int i;
        const lfjc_real u = (lfjc_real)(td.motor_sign * td.amp_gain * td.u_held);
        if (td.coulomb[0] > 0.0 || td.coulomb[1] > 0.0) {
            /* the generated plant with Coulomb friction (the twin's smooth sign) */
            lfjc_real th[LFJC_PLANT_NTHETA_F] = LFJC_PLANT_THETA_DEFAULT, f[2] = {0, 0};
            th[LFJC_PLANT_NTHETA] = (lfjc_real)td.coulomb[0];
            th[LFJC_PLANT_NTHETA + 1] = (lfjc_real)td.coulomb[1];
            lfjc_plant_step_f(td.x, u, th, f, (lfjc_real)LFJC_T_S, (lfjc_real)td.coulomb_v, next);
        } else {
            lfjc_plant_step(td.x, u, next);
        }
        memcpy(td.x, next, sizeof next);
        /* An end stop at -end_stop (inelastic) for both carts. */
        for (i = 0; td.end_stop > 0.0 && i < 2; i++)
            if (td.x[i] < -td.end_stop) {
                td.x[i] = (lfjc_real)-td.end_stop;
                if (td.x[2 + i] < 0)
                    td.x[2 + i] = 0;
            }
    }
}

static t_boolean line_level(t_uint32 line)
{
    if ((int)line == td.estop_line && td.estop_at >= 0 && td.reads - 1 >= td.estop_at)
        return 0;
    return 1;
}

t_error hil_set_encoder_counts(t_card card, const t_uint32 ch[], t_uint32 n, const t_int32 buffer[])
{
    t_error r = record(HTD_SET_ENCODER_COUNTS, n > 0 ? buffer[0] : 0);
    t_uint32 i;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    for (i = 0; i < n; i++)
        if (ch[i] < 2)
            td.counter_offset[ch[i]] = buffer[i] - (channel_counts(ch[i]) - td.counter_offset[ch[i]]);
    return 0;
}

t_error hil_set_encoder_quadrature_mode(t_card card, const t_uint32 ch[], t_uint32 n,
                                        const t_encoder_quadrature_mode mode[])
{
    t_error r = record(HTD_SET_QUADRATURE, n > 0 ? (double)mode[0] : 0);
    t_uint32 i;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    for (i = 0; i < n; i++)
        if (ch[i] < 2)
            td.quad[ch[i]] = (int)mode[i];
    return 0;
}

t_error hil_set_analog_output_ranges(t_card card, const t_uint32 ch[], t_uint32 n,
                                     const t_double mins[], const t_double maxs[])
{
    t_error r = record(HTD_SET_OUTPUT_RANGES, n > 0 ? maxs[0] : 0);
    (void)ch;
    (void)mins;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    return r;
}

t_error hil_read_encoder(t_card card, const t_uint32 ch[], t_uint32 n, t_int32 buffer[])
{
    t_error r = record(HTD_READ_ENCODER, 0.0);
    t_uint32 i;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    io_delay();
    check_watchdog();
    advance_plant();
    if (r < 0)
        return r;
    if (td.expired)
        return -QERR_WATCHDOG_EXPIRED_TD; /* no access to the hardware until cleared */
    for (i = 0; i < n; i++)
        buffer[i] = channel_counts(ch[i]);
    return 0;
}

t_error hil_write_analog(t_card card, const t_uint32 ch[], t_uint32 n, const t_double buffer[])
{
    t_error r = record(HTD_WRITE_ANALOG, n > 0 ? buffer[0] : 0);
    (void)ch;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    check_watchdog();
    if (r < 0)
        return r;
    if (td.expired)
        return -QERR_WATCHDOG_EXPIRED_TD; /* outputs held at the expiration state */
    if (the_task.running && td.task_n_ao > 0)
        return -QERR_ANALOG_OUTPUT_IN_TASK_TD; /* the running task writes this channel */
    if (n > 0) {
        td.last_written = buffer[0];
        td.u_held = buffer[0];
    }
    if (td.crashed)
        write_trace();
    return 0;
}

t_error hil_watchdog_set_analog_expiration_state(t_card card, const t_uint32 ch[], t_uint32 n,
                                                 const t_double volts[])
{
    t_error r = record(HTD_WD_SET_EXPIRATION, n > 0 ? volts[0] : 0);
    (void)ch;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    if (n > 0)
        td.expiration = volts[0];
    return 0;
}

t_error hil_watchdog_start(t_card card, t_double timeout)
{
    t_error r = record(HTD_WD_START, timeout);
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    td.watchdog_running = 1;
    td.wd_timeout_s = timeout;
    td.wd_last_ns = now_ns();
    return 0;
}

t_error hil_watchdog_reload(t_card card)
{
    long nth = td.count[HTD_WD_RELOAD];
    t_error r = record(HTD_WD_RELOAD, 0.0);
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    check_watchdog();
    if (td.expire_at == nth) {
        /* The card drives its expiration state and ignores writes until cleared. */
        td.expired = 1;
        td.u_held = td.expiration;
    }
    if (!td.expired)
        td.wd_last_ns = now_ns();
    return td.expired ? 0 : 1;
}

t_error hil_watchdog_stop(t_card card)
{
    t_error r = record(HTD_WD_STOP, 0.0);
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    td.watchdog_running = 0;
    return 0;
}

t_error hil_watchdog_clear(t_card card)
{
    t_error r = record(HTD_WD_CLEAR, 0.0);
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    /* Like the vendor's generated init code expects: clearing a watchdog that has not
     * expired reports QERR_HIL_WATCHDOG_CLEAR. */
    check_watchdog();
    if (!td.expired)
        return -QERR_HIL_WATCHDOG_CLEAR;
    td.expired = 0;
    td.wd_last_ns = now_ns();
    return 0;
}

t_error hil_set_card_specific_options(t_card card, const char *options, size_t options_size)
{
    t_error r = record(HTD_SET_CARD_OPTIONS, (double)options_size);
    size_t n = options_size < sizeof td.card_options - 1 ? options_size : sizeof td.card_options - 1;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    memcpy(td.card_options, options, n);
    td.card_options[n] = '\0';
    return 0;
}

static void read_inputs(const t_uint32 enc[], t_uint32 n_enc, const t_uint32 din[], t_uint32 n_din,
                        t_int32 enc_buf[], t_boolean din_buf[])
{
    t_uint32 i;
    for (i = 0; i < n_enc; i++)
        enc_buf[i] = channel_counts(enc[i]);
    for (i = 0; i < n_din; i++)
        din_buf[i] = line_level(din[i]);
}

t_error hil_read(t_card card, const t_uint32 ai[], t_uint32 n_ai, const t_uint32 enc[], t_uint32 n_enc,
                 const t_uint32 din[], t_uint32 n_din, const t_uint32 other[], t_uint32 n_other,
                 t_double ai_buf[], t_int32 enc_buf[], t_boolean din_buf[], t_double other_buf[])
{
    t_error r = record(HTD_READ, 0.0);
    (void)ai; (void)other; (void)ai_buf; (void)other_buf;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (n_ai != 0 || n_other != 0)
        return -QERR_INVALID_CARD_TYPE;
    io_delay();
    check_watchdog();
    advance_plant();
    if (r < 0)
        return r;
    if (td.expired)
        return -QERR_WATCHDOG_EXPIRED_TD;
    read_inputs(enc, n_enc, din, n_din, enc_buf, din_buf);
    return 0;
}

/* Reads this sample's inputs, then writes the outputs, which drive the plant from now on:
 * the command passed here was computed from the previous sample. */
t_error hil_read_write(t_card card, const t_uint32 ai[], t_uint32 n_ai, const t_uint32 enc[], t_uint32 n_enc,
                       const t_uint32 din[], t_uint32 n_din, const t_uint32 other_in[], t_uint32 n_other_in,
                       const t_uint32 ao[], t_uint32 n_ao, const t_uint32 pwm[], t_uint32 n_pwm,
                       const t_uint32 dout[], t_uint32 n_dout, const t_uint32 other_out[], t_uint32 n_other_out,
                       t_double ai_buf[], t_int32 enc_buf[], t_boolean din_buf[], t_double other_in_buf[],
                       const t_double ao_buf[], const t_double pwm_buf[], const t_boolean dout_buf[],
                       const t_double other_out_buf[])
{
    t_error r = record(HTD_READ_WRITE, n_ao > 0 ? ao_buf[0] : 0.0);
    (void)ai; (void)other_in; (void)ao; (void)pwm; (void)dout; (void)other_out;
    (void)ai_buf; (void)other_in_buf; (void)pwm_buf; (void)dout_buf; (void)other_out_buf;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (n_ai != 0 || n_other_in != 0 || n_pwm != 0 || n_dout != 0 || n_other_out != 0)
        return -QERR_INVALID_CARD_TYPE;
    io_delay();
    check_watchdog();
    advance_plant();
    if (r < 0)
        return r;
    if (td.expired)
        return -QERR_WATCHDOG_EXPIRED_TD;
    read_inputs(enc, n_enc, din, n_din, enc_buf, din_buf);
    if (n_ao > 0) {
        td.last_written = ao_buf[0];
        td.u_held = ao_buf[0];
    }
    return 0;
}

/* ---- Board-clocked task ------------------------------------------------------------- */

static int check_task(t_task task)
{
    return task == &the_task && the_task.exists && the_card.open;
}

t_error hil_task_create_reader_writer(t_card card, t_uint32 samples_in_buffer,
                                      const t_uint32 ai[], t_uint32 n_ai, const t_uint32 enc[], t_uint32 n_enc,
                                      const t_uint32 din[], t_uint32 n_din, const t_uint32 other_in[],
                                      t_uint32 n_other_in, const t_uint32 ao[], t_uint32 n_ao,
                                      const t_uint32 pwm[], t_uint32 n_pwm, const t_uint32 dout[],
                                      t_uint32 n_dout, const t_uint32 other_out[], t_uint32 n_other_out,
                                      t_task *task)
{
    t_error r = record(HTD_TASK_CREATE, (double)samples_in_buffer);
    t_uint32 i;
    (void)ai; (void)other_in; (void)ao; (void)pwm; (void)dout; (void)other_out;
    if (!check_card(card))
        return -QERR_CARD_NOT_OPEN;
    if (r < 0)
        return r;
    if (the_task.exists || n_ai != 0 || n_other_in != 0 || n_pwm != 0 || n_dout != 0 || n_other_out != 0 ||
        n_enc > 2 || n_din > 1 || n_ao > 1 || samples_in_buffer < 1 || samples_in_buffer > HTD_TASK_MAX_BUFFER)
        return -QERR_INVALID_CARD_TYPE; /* outside what the double models */
    for (i = 0; i < n_enc; i++)
        td.task_enc[i] = enc[i];
    for (i = 0; i < n_din; i++)
        td.task_din[i] = din[i];
    td.task_n_enc = n_enc;
    td.task_n_din = n_din;
    td.task_n_ao = n_ao;
    td.task_buffer = samples_in_buffer;
    td.task_mode = BUFFER_MODE_ERROR_ON_OVERFLOW; /* the SDK's default */
    td.task_overflows = 0;
    td.task_overflow_error = 0;
    td.task_ring_head = td.task_ring_n = 0;
    td.task_out_pending = 0;
    td.task_next_tick = 0;
    the_task.exists = 1;
    the_task.running = 0;
    *task = &the_task;
    return 0;
}

t_error hil_task_set_buffer_overflow_mode(t_task task, t_buffer_overflow_mode mode)
{
    t_error r = record(HTD_TASK_SET_OVERFLOW_MODE, (double)mode);
    if (!check_task(task))
        return -QERR_INVALID_TASK_HANDLE_TD;
    if (r < 0)
        return r;
    /* Hardware cards: the wait and synchronize modes are for simulated cards only. */
    if (mode != BUFFER_MODE_ERROR_ON_OVERFLOW && mode != BUFFER_MODE_OVERWRITE_ON_OVERFLOW &&
        mode != BUFFER_MODE_DISCARD_ON_OVERFLOW)
        return -QERR_INVALID_CARD_TYPE;
    td.task_mode = (int)mode;
    return 0;
}

/* The board takes every sample whose time has come, in order (see hil_test_double.h). */
static void task_process_ticks(void)
{
    long long now;
    if (!the_task.running)
        return;
    now = now_ns();
    while (td.task_start_ns + (long long)td.task_next_tick * td.task_period_ns <= now) {
        long slot;
        t_uint32 i;
        check_watchdog();
        advance_plant();
        td.task_next_tick++;
        if (td.expired)
            continue; /* the outputs stay at the expiration state; nothing is sampled */
        if ((t_uint32)td.task_ring_n >= td.task_buffer) {
            if (td.task_mode == BUFFER_MODE_OVERWRITE_ON_OVERFLOW) {
                td.task_ring_head = (td.task_ring_head + 1) % HTD_TASK_MAX_BUFFER; /* oldest lost */
                td.task_ring_n--;
                td.task_overflows++;
            } else {
                /* The count is "only relevant when the buffer overflow mode has been changed
                 * from the default" (hil.h): the default mode fails the next read instead. */
                if (td.task_mode == BUFFER_MODE_ERROR_ON_OVERFLOW)
                    td.task_overflow_error = 1;
                else
                    td.task_overflows++;
                goto output; /* the new sample is not stored */
            }
        }
        slot = (td.task_ring_head + td.task_ring_n) % HTD_TASK_MAX_BUFFER;
        for (i = 0; i < td.task_n_enc; i++)
            td.task_ring_enc[slot][i] = channel_counts(td.task_enc[i]);
        td.task_ring_din[slot] = td.task_n_din > 0 ? line_level(td.task_din[0]) : 0;
        td.task_ring_n++;
    output:
        if (td.task_out_pending && td.task_n_ao > 0) {
            td.u_held = td.task_out;
            td.last_written = td.task_out;
            td.task_out_pending = 0;
        } else if (td.task_n_ao > 0) {
            td.task_output_underflows++;
        }
    }
}

t_int hil_task_get_buffer_overflows(t_task task)
{
    t_error r = record(HTD_TASK_GET_OVERFLOWS, 0.0);
    if (!check_task(task))
        return -QERR_INVALID_TASK_HANDLE_TD;
    if (r < 0)
        return r;
    task_process_ticks();
    return (t_int)td.task_overflows;
}

t_error hil_task_start(t_task task, t_clock clock, t_double frequency, t_uint32 num_samples)
{
    t_error r = record(HTD_TASK_START, frequency);
    (void)num_samples; /* the double's task always runs until hil_task_stop */
    if (!check_task(task))
        return -QERR_INVALID_TASK_HANDLE_TD;
    if (r < 0)
        return r;
    if (the_task.running || !(frequency > 0.0) || frequency > 1e6)
        return -QERR_INVALID_CARD_TYPE;
    td.task_clock = (int)clock;
    td.task_frequency = frequency;
    td.task_period_ns = (long long)(1e9 / frequency + 0.5);
    td.task_start_ns = now_ns();
    td.task_next_tick = 0;
    td.task_ring_head = td.task_ring_n = 0;
    td.task_overflows = 0; /* "since the task was started" */
    td.task_overflow_error = 0;
    td.task_output_underflows = 0;
    the_task.running = 1; /* a command primed by hil_task_write stays pending */
    return 0;
}

t_error hil_task_read_write(t_task task, t_uint32 num_samples, t_double ai_buf[], t_int32 enc_buf[],
                            t_boolean din_buf[], t_double other_in_buf[], const t_double ao_buf[],
                            const t_double pwm_buf[], const t_boolean dout_buf[], const t_double other_out_buf[])
{
    t_error r = record(HTD_TASK_READ_WRITE, td.task_n_ao > 0 && ao_buf != NULL ? ao_buf[0] : 0.0);
    t_uint32 i;
    (void)ai_buf; (void)other_in_buf; (void)pwm_buf; (void)dout_buf; (void)other_out_buf;
    if (!check_task(task))
        return -QERR_INVALID_TASK_HANDLE_TD;
    if (!the_task.running || num_samples != 1)
        return -QERR_INVALID_CARD_TYPE; /* the double reads one sample at a time */
    if (r < 0)
        return r;
    task_process_ticks(); /* what the board did before this call */
    check_watchdog();
    if (td.expired)
        return -QERR_WATCHDOG_EXPIRED_TD;
    if (td.task_overflow_error)
        return -QERR_BUFFER_OVERFLOW;
    if (td.task_n_ao > 0 && ao_buf != NULL) { /* the newest command goes out at the next sample */
        td.task_out = ao_buf[0];
        td.task_out_pending = 1;
    }
    while (td.task_ring_n == 0) { /* blocks until the board takes the next sample */
        long long at = td.task_start_ns + (long long)td.task_next_tick * td.task_period_ns;
        struct timespec ts;
        ts.tv_sec = (time_t)(at / 1000000000LL);
        ts.tv_nsec = (long)(at % 1000000000LL);
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0)
            ; /* a signal does not end the wait: at most one period */
        task_process_ticks();
        if (td.expired)
            return -QERR_WATCHDOG_EXPIRED_TD;
        if (td.task_overflow_error)
            return -QERR_BUFFER_OVERFLOW;
    }
    for (i = 0; i < td.task_n_enc; i++)
        enc_buf[i] = td.task_ring_enc[td.task_ring_head][i];
    if (td.task_n_din > 0)
        din_buf[0] = td.task_ring_din[td.task_ring_head];
    td.task_ring_head = (td.task_ring_head + 1) % HTD_TASK_MAX_BUFFER;
    td.task_ring_n--;
    io_delay(); /* a late reader: the caller gets the sample this much later */
    return 1;   /* samples read and written */
}

/* Queues output samples: before hil_task_start it primes what the first sample writes. */
t_error hil_task_write(t_task task, t_uint32 num_samples, const t_double analog_buffer[],
                       const t_double pwm_buffer[], const t_boolean digital_buffer[],
                       const t_double other_buffer[])
{
    t_error r = record(HTD_TASK_WRITE, td.task_n_ao > 0 && analog_buffer != NULL ? analog_buffer[0] : 0.0);
    (void)pwm_buffer; (void)digital_buffer; (void)other_buffer;
    if (!check_task(task))
        return -QERR_INVALID_TASK_HANDLE_TD;
    if (num_samples != 1)
        return -QERR_INVALID_CARD_TYPE; /* the double writes one sample at a time */
    if (r < 0)
        return r;
    task_process_ticks();
    if (td.task_n_ao > 0 && analog_buffer != NULL) {
        td.task_out = analog_buffer[0];
        td.task_out_pending = 1;
    }
    return 1;
}

t_error hil_task_stop(t_task task)
{
    t_error r = record(HTD_TASK_STOP, 0.0);
    if (!check_task(task))
        return -QERR_INVALID_TASK_HANDLE_TD;
    if (r < 0)
        return r;
    task_process_ticks();
    the_task.running = 0;
    return 0;
}

t_error hil_task_delete(t_task task)
{
    t_error r = record(HTD_TASK_DELETE, 0.0);
    if (!check_task(task))
        return -QERR_INVALID_TASK_HANDLE_TD;
    if (r < 0)
        return r;
    the_task.running = 0;
    the_task.exists = 0;
    return 0;
}

t_error msg_get_error_messageA(const char *locale, t_error error_code, char *buffer, size_t length)
{
    const char *text;
    (void)locale;
    switch (-error_code) {
    case QERR_INJECTED_BY_TEST_DOUBLE: text = "error injected by the HIL test double"; break;
    case QERR_CARD_NOT_OPEN: text = "card not open (HIL test double)"; break;
    case QERR_INVALID_CARD_TYPE: text = "invalid card type (HIL test double)"; break;
    case QERR_WATCHDOG_EXPIRED_TD: text = "watchdog expired, access refused until cleared (HIL test double)"; break;
    case QERR_HIL_WATCHDOG_CLEAR: text = "watchdog not expired, nothing to clear (HIL test double)"; break;
    case QERR_BUFFER_OVERFLOW: text = "task buffer overflow: samples were not read in time (HIL test double)"; break;
    case QERR_INVALID_TASK_HANDLE_TD: text = "invalid task handle (HIL test double)"; break;
    case QERR_ANALOG_OUTPUT_IN_TASK_TD: text = "analog output is written by a running task (HIL test double)"; break;
    default: text = "unknown error (HIL test double)"; break;
    }
    if (length > 0)
        snprintf(buffer, length, "%s", text);
    return 0;
}
