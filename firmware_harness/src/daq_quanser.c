/* Quanser HIL backend (Q2-USB, Q8-USB, QPID-e) over the vendor's C API.
 *
 * Init order, as in open-source Quanser drivers: open -> card-specific options (from
 * the rig profile) -> stop and clear the watchdog -> output range, 0 V expiration
 * state, 4X quadrature -> zero the encoders (only without a rig profile: a profile
 * carries the calibrated centre instead) -> write 0 V; the loop then arms the watchdog
 * (start), and each cycle reads, computes, writes and reloads. Shutdown: write 0 V ->
 * stop the watchdog -> close.
 *
 * Wiring comes from the rig profile (rig_profile.h; defaults: cart encoder 0, joint-cart
 * encoder 1, motor analog output 0, all signs +1, amplifier gain 1). A reading is
 * sign * (raw - offset) counts; the DAC is commanded motor_sign * volts / amplifier_gain.
 *
 * I/O modes. "split" (default): hil_read (or hil_read_encoder) at the top of the cycle,
 * hil_write_analog once the command is computed: the command of sample k reaches the
 * output within sample k, after the read-compute time. "read_write": one hil_read_write
 * per sample at the top of the cycle, which writes the command computed in the previous
 * cycle while reading this one: write_volts only stores the command, so every command
 * reaches the output exactly one sample after the reading it was computed from
 * (deterministic delay, one USB transaction). The stop's 0 V is then written by close(),
 * which the harness calls right after the loop.
 *
 * "board_clocked": the loop runs on the board's clock as QUARC's HIL Read Write Timebase
 * does. open() creates a reader-writer task (hil_task_create_reader_writer: encoder
 * channels and the E-stop line in, the motor's analog output out; SDK hil.h signature
 * hil_task_create_reader_writer(card, samples_in_buffer, ai[], n, enc[], n, din[], n,
 * other[], n, ao[], n, pwm[], n, dout[], n, other_out[], n, &task)); the first read starts
 * it on HARDWARE_CLOCK_0 (= 0 in hil.h's t_clock) at 1/T_s for an unbounded number of
 * samples (hil_task_start(task, clock, frequency, num_samples); the documentation's
 * INFINITE, passed as (t_uint32)-1 as in public HIL C examples), after hil_task_write has
 * primed the output buffer with the 0 V code for the first sample. Each read is one
 * hil_task_read_write(task, 1, ...): it puts this sample's command into the task's output
 * buffer, then blocks until the board has taken the next sample (Quanser's
 * hil_task_read_write page: "calling this function synchronizes the caller to that
 * sampling rate"); each sampling instant the board reads the inputs, then writes the
 * output buffer to the outputs (Quanser's "Reader-Writer Tasks" page), so the command
 * of sample k-1 reaches the output at sample k, as in read_write. The device paces the
 * loop (paced_by_device). The task buffer holds one sample, in
 * BUFFER_MODE_OVERWRITE_ON_OVERFLOW (hil_task_set_buffer_overflow_mode: "old samples in
 * the buffer are discarded to make room for new samples ... only the more recent samples
 * will be read"): a late loop reads the newest sample, never a backlog, and the growth of
 * hil_task_get_buffer_overflows ("the number of buffer overflows that have occurred since
 * the task was started") is reported as missed samples, which the loop's overrun policy
 * counts. The documentation found does not say whether that count includes output-side
 * overflows; if it does, a late cycle is counted twice (the policy stops earlier, not
 * later). A card that refuses the overwrite mode keeps the default
 * BUFFER_MODE_ERROR_ON_OVERFLOW: the first overrun then fails the read with
 * QERR_BUFFER_OVERFLOW and the run stops (daq_read_error) at 0 V. close() stops and
 * deletes the task (hil_task_stop, hil_task_delete) before the 0 V hil_write_analog, on
 * every exit path; the fatal-signal path stops the task before its 0 V write. */
#define _POSIX_C_SOURCE 200809L
#include "daq.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hil.h"
#include "quanser_messages.h"

#include "lfjc_api.h"
#include "rig_profile.h"

/* Backend-local codes, outside the (negative) range hil functions return. */
enum { QH_ERR_NOMEM = -100000, QH_ERR_EXPIRED = -100001 };

static const char *const quanser_boards[] = {"q2_usb", "q8_usb", "qpid_e", NULL};

struct daq_handle {
    t_card card;
    t_task task;      /* board_clocked: the reader-writer task, NULL otherwise */
    int task_started;
    long task_overflows; /* hil_task_get_buffer_overflows at the last read */
    long missed;         /* samples lost before the last read */
    rig_profile rig;
    int have_profile;
    t_uint32 enc_ch[2];
    t_uint32 motor_ch[1];
    t_uint32 estop_ch[1];
    double expiration_volts;
    double pending_volts; /* read_write mode: written by the next read */
    int expired; /* the watchdog expired: outputs are held until it is cleared */
    int estop;   /* line level of the last read is the active level */
};

/* The handle of the open card, for the fatal-signal path only. */
static daq_handle *volatile open_handle;

static double dac_volts(const daq_handle *h, double motor_volts)
{
    double v = (double)h->rig.motor_sign * motor_volts / h->rig.amplifier_gain;
    if (v > h->rig.dac_range)
        v = h->rig.dac_range;
    if (v < -h->rig.dac_range)
        v = -h->rig.dac_range;
    return v;
}

static int qh_write(daq_handle *h, double motor_volts)
{
    t_double v[1];
    v[0] = dac_volts(h, motor_volts);
    return hil_write_analog(h->card, h->motor_ch, 1, v);
}

/* Outputs to 0 V, watchdog stopped, card closed: the one shutdown path, used by both
 * close() and a failed open(), so no path leaves the motor energised. When the 0 V
 * write fails the watchdog is left running: its expiration state (0 V) is then the
 * only thing that still drives the output to 0 V. */
static void qh_shutdown(daq_handle *h)
{
    open_handle = NULL;
    /* The task writes the motor's channel while it runs: stop and delete it first, then
     * the 0 V write reaches the output. */
    if (h->task != NULL) {
        (void)hil_task_stop(h->task);
        (void)hil_task_delete(h->task);
        h->task = NULL;
    }
    if (qh_write(h, 0.0) >= 0)
        (void)hil_watchdog_stop(h->card);
    (void)hil_close(h->card);
}

static int qh_open(const daq_config *cfg, daq_handle **out)
{
    t_double range_min[1], range_max[1];
    t_double expire[1] = {0.0};
    t_encoder_quadrature_mode quad[2] = {ENCODER_QUADRATURE_4X, ENCODER_QUADRATURE_4X};
    t_int32 zero_counts[2] = {0, 0};
    t_error r;
    daq_handle *h;

    *out = NULL;
    h = calloc(1, sizeof *h);
    if (h == NULL)
        return QH_ERR_NOMEM;
    if (cfg->rig != NULL) {
        h->rig = *cfg->rig;
        h->have_profile = 1;
    } else {
        rig_profile_defaults(&h->rig);
    }
    if (cfg->board != NULL) /* --board wins over the profile's board */
        snprintf(h->rig.board, sizeof h->rig.board, "%s", cfg->board);
    h->enc_ch[0] = h->rig.encoder_channel[0];
    h->enc_ch[1] = h->rig.encoder_channel[1];
    h->motor_ch[0] = h->rig.motor_channel;
    h->estop_ch[0] = h->rig.estop_line >= 0 ? (t_uint32)h->rig.estop_line : 0;
    range_min[0] = -h->rig.dac_range;
    range_max[0] = h->rig.dac_range;

    r = hil_open(h->rig.board, h->rig.card_id, &h->card);
    if (r < 0) {
        free(h);
        return r;
    }
    /* Card options first: on the Q8-USB they select the update rate, which the other
     * settings and the hardware clock depend on. */
    if (h->rig.card_options[0] != '\0' &&
        (r = hil_set_card_specific_options(h->card, h->rig.card_options, strlen(h->rig.card_options))) < 0) {
        qh_shutdown(h);
        free(h);
        return r;
    }
    /* A watchdog left running (or expired) by a previous process would hold the
     * outputs; stop and clear it before touching them. Stopping one that is not running
     * and clearing one that has not expired are not failures (the vendor's own init code
     * accepts QERR_HIL_WATCHDOG_CLEAR), so only other clear errors abort. */
    (void)hil_watchdog_stop(h->card);
    r = hil_watchdog_clear(h->card);
    if (r == -QERR_HIL_WATCHDOG_CLEAR)
        r = 0;
    if (r < 0 ||
        (r = hil_set_analog_output_ranges(h->card, h->motor_ch, 1, range_min, range_max)) < 0 ||
        (r = hil_watchdog_set_analog_expiration_state(h->card, h->motor_ch, 1, expire)) < 0 ||
        (r = hil_set_encoder_quadrature_mode(h->card, h->enc_ch, 2, quad)) < 0 ||
        (!h->have_profile && (r = hil_set_encoder_counts(h->card, h->enc_ch, 2, zero_counts)) < 0) ||
        (r = qh_write(h, 0.0)) < 0) {
        qh_shutdown(h);
        free(h);
        return r;
    }
    if (h->rig.io_mode == RIG_IO_BOARD_CLOCKED) {
        const t_uint32 n_din = h->rig.estop_line >= 0 ? 1u : 0u;
        /* One sample of buffer: a late loop must read the newest sample, not catch up. */
        r = hil_task_create_reader_writer(h->card, 1, NULL, 0, h->enc_ch, 2, h->estop_ch, n_din, NULL, 0,
                                          h->motor_ch, 1, NULL, 0, NULL, 0, NULL, 0, &h->task);
        if (r < 0) {
            h->task = NULL;
            qh_shutdown(h);
            free(h);
            return r;
        }
        /* "if the card supports it": otherwise the default mode stays (see above). */
        (void)hil_task_set_buffer_overflow_mode(h->task, BUFFER_MODE_OVERWRITE_ON_OVERFLOW);
    }
    h->expiration_volts = 0.0;
    h->pending_volts = 0.0;
    open_handle = h;
    *out = h;
    return 0;
}

static void to_counts(daq_handle *h, const t_int32 raw[2], int32_t counts[2])
{
    int i;
    for (i = 0; i < 2; i++)
        counts[i] = (int32_t)((long)h->rig.encoder_sign[i] * ((long)raw[i] - h->rig.encoder_offset[i]));
}

static int qh_read_encoders(daq_handle *h, int32_t counts[2])
{
    t_int32 raw[2];
    t_boolean line[1] = {0};
    const t_uint32 n_din = h->rig.estop_line >= 0 ? 1u : 0u;
    t_error r;
    if (h->rig.io_mode == RIG_IO_BOARD_CLOCKED) {
        t_double v[1];
        t_int n;
        v[0] = dac_volts(h, h->pending_volts);
        if (!h->task_started) {
            /* Primed: the first sample the board takes writes the 0 V code, not whatever an
             * empty output buffer gives (hil_task_write queues output samples of the task). */
            t_double zero[1];
            zero[0] = dac_volts(h, 0.0);
            r = hil_task_write(h->task, 1, zero, NULL, NULL, NULL);
            if (r < 0)
                return r;
            r = hil_task_start(h->task, HARDWARE_CLOCK_0, 1.0 / (double)LFJC_T_S, (t_uint32)-1);
            if (r < 0)
                return r;
            h->task_started = 1;
            h->task_overflows = 0; /* counted from the start */
        }
        r = hil_task_read_write(h->task, 1, NULL, raw, line, NULL, v, NULL, NULL, NULL);
        if (r < 0)
            return r;
        n = hil_task_get_buffer_overflows(h->task);
        if (n < 0)
            return n;
        h->missed = (long)n - h->task_overflows;
        h->task_overflows = (long)n;
    } else if (h->rig.io_mode == RIG_IO_READ_WRITE) {
        t_double v[1];
        v[0] = dac_volts(h, h->pending_volts);
        r = hil_read_write(h->card, NULL, 0, h->enc_ch, 2, h->estop_ch, n_din, NULL, 0,
                           h->motor_ch, 1, NULL, 0, NULL, 0, NULL, 0,
                           NULL, raw, line, NULL, v, NULL, NULL, NULL);
    } else if (n_din > 0) {
        r = hil_read(h->card, NULL, 0, h->enc_ch, 2, h->estop_ch, 1, NULL, 0, NULL, raw, line, NULL);
    } else {
        r = hil_read_encoder(h->card, h->enc_ch, 2, raw);
    }
    if (r < 0)
        return r;
    h->estop = n_din > 0 && (line[0] ? 1 : 0) == h->rig.estop_active_level;
    to_counts(h, raw, counts);
    return 0;
}

static int qh_write_volts(daq_handle *h, double volts)
{
    t_error r;
    /* After an expiry the card ignores writes until the watchdog is cleared. Only the
     * stop's 0 V may follow an expiry, and it should reach the output register too. */
    if (h->expired) {
        if (volts != 0.0)
            return QH_ERR_EXPIRED;
        /* A task stopped by the expiry is stopped for good (it owns the motor's channel);
         * the next read starts it again ("a task that has been stopped may be started
         * again", Quanser's task documentation). */
        if (h->task != NULL && h->task_started) {
            (void)hil_task_stop(h->task);
            h->task_started = 0;
        }
        if ((r = hil_watchdog_clear(h->card)) < 0 && r != -QERR_HIL_WATCHDOG_CLEAR)
            return r;
        h->expired = 0;
        r = qh_write(h, 0.0);
        h->pending_volts = 0.0;
        return r < 0 ? r : 0;
    }
    if (h->rig.io_mode == RIG_IO_READ_WRITE || h->rig.io_mode == RIG_IO_BOARD_CLOCKED) {
        h->pending_volts = volts; /* the next hil_read_write / hil_task_read_write writes it */
        return 0;
    }
    r = qh_write(h, volts);
    return r < 0 ? r : 0;
}

static int qh_watchdog_arm(daq_handle *h, double timeout_s, double expiration_volts)
{
    t_error r;
    /* open() already set 0 V; only a different request touches the state again. */
    if (expiration_volts != h->expiration_volts) {
        t_double v[1];
        v[0] = dac_volts(h, expiration_volts);
        r = hil_watchdog_set_analog_expiration_state(h->card, h->motor_ch, 1, v);
        if (r < 0)
            return r;
        h->expiration_volts = expiration_volts;
    }
    r = hil_watchdog_start(h->card, timeout_s);
    return r < 0 ? r : 0;
}

static int qh_watchdog_reload(daq_handle *h)
{
    t_error r = hil_watchdog_reload(h->card);
    if (r < 0)
        return r;
    if (r == 0) { /* hil: 1 = reloaded in time, 0 = already expired */
        h->expired = 1;
        return 1;
    }
    return 0;
}

static void qh_close(daq_handle *h)
{
    if (h == NULL)
        return;
    if (h->expired)
        (void)hil_watchdog_clear(h->card);
    qh_shutdown(h);
    free(h);
}

static void qh_describe_error(daq_handle *h, int err, char *buf, size_t len)
{
    (void)h;
    if (err == QH_ERR_NOMEM) {
        snprintf(buf, len, "out of memory");
        return;
    }
    if (err == QH_ERR_EXPIRED) {
        snprintf(buf, len, "watchdog expired: only 0 V may be written");
        return;
    }
    if (len == 0)
        return;
    buf[0] = '\0';
    if (msg_get_error_message(NULL, (t_error)err, buf, len) < 0 || buf[0] == '\0')
        snprintf(buf, len, "HIL error %d", err);
}

static int qh_estop_tripped(daq_handle *h)
{
    return h->rig.estop_line < 0 ? -1 : h->estop;
}

/* Fatal-signal path: no allocation, no stdio; the handle is the one open_handle holds. */
static void qh_emergency_zero(daq_handle *h)
{
    t_double v[1] = {0.0};
    if (h == NULL)
        h = open_handle;
    if (h == NULL)
        return;
    if (h->task != NULL)
        (void)hil_task_stop(h->task); /* the task owns the channel while it runs */
    (void)hil_write_analog(h->card, h->motor_ch, 1, v);
}

static int qh_paced_by_device(daq_handle *h)
{
    return h->rig.io_mode == RIG_IO_BOARD_CLOCKED;
}

static long qh_missed_samples(daq_handle *h)
{
    return h->missed;
}

const daq_ops daq_quanser_ops = {
    "quanser",
    DAQ_CAP_BOARD,
    quanser_boards,
    qh_open,
    qh_read_encoders,
    NULL,
    NULL,
    qh_write_volts,
    qh_watchdog_arm,
    qh_watchdog_reload,
    qh_close,
    qh_describe_error,
    qh_estop_tripped,
    qh_emergency_zero,
    qh_paced_by_device,
    qh_missed_samples,
};
