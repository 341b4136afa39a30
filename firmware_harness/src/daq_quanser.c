/* Quanser HIL backend (Q2-USB, Q8-USB, QPID-e) over the vendor's C API.
 *
 * Init order, as in open-source Quanser drivers: open -> stop and clear the watchdog
 * -> output range, 0 V expiration state, 4X quadrature -> zero the encoders -> write
 * 0 V; the loop then arms the watchdog (start), and each cycle reads, computes, writes
 * and reloads. Shutdown: write 0 V -> stop the watchdog -> close. Channels: cart
 * encoder 0, joint-cart encoder 1, motor analog output 0. */
#define _POSIX_C_SOURCE 200809L
#include "daq.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hil.h"
#include "quanser_messages.h"

#include "lfjc_api.h"

/* Backend-local codes, outside the (negative) range hil functions return. */
enum { QH_ERR_NOMEM = -100000, QH_ERR_EXPIRED = -100001 };

static const t_uint32 encoder_channels[2] = {0, 1};
static const t_uint32 motor_channel[1] = {0};

static const char *const quanser_boards[] = {"q2_usb", "q8_usb", "qpid_e", NULL};

struct daq_handle {
    t_card card;
    double expiration_volts;
    int expired; /* the watchdog expired: outputs are held until it is cleared */
};

static int qh_write(t_card card, double volts)
{
    t_double v[1];
    v[0] = volts;
    return hil_write_analog(card, motor_channel, 1, v);
}

/* Outputs to 0 V, watchdog stopped, card closed: the one shutdown path, used by both
 * close() and a failed open(), so no path leaves the motor energised. When the 0 V
 * write fails the watchdog is left running: its expiration state (0 V) is then the
 * only thing that still drives the output to 0 V. */
static void qh_shutdown(t_card card)
{
    if (qh_write(card, 0.0) >= 0)
        (void)hil_watchdog_stop(card);
    (void)hil_close(card);
}

static int qh_open(const daq_config *cfg, daq_handle **out)
{
    const char *board = cfg->board != NULL ? cfg->board : quanser_boards[0];
    /* Not const: some SDK releases declare these buffers without const (the vendor's
     * generated code casts), and a non-const array fits either declaration. */
    t_double range_min[1] = {-LFJC_DAC_RANGE};
    t_double range_max[1] = {LFJC_DAC_RANGE};
    t_double expire[1] = {0.0};
    t_encoder_quadrature_mode quad[2] = {ENCODER_QUADRATURE_4X, ENCODER_QUADRATURE_4X};
    t_int32 zero_counts[2] = {0, 0};
    t_card card;
    t_error r;
    daq_handle *h;

    *out = NULL;
    h = calloc(1, sizeof *h);
    if (h == NULL)
        return QH_ERR_NOMEM;

    r = hil_open(board, "0", &card);
    if (r < 0) {
        free(h);
        return r;
    }
    /* A watchdog left running (or expired) by a previous process would hold the
     * outputs; stop and clear it before touching them. Stopping one that is not running
     * and clearing one that has not expired are not failures (the vendor's own init code
     * accepts QERR_HIL_WATCHDOG_CLEAR), so only other clear errors abort. */
    (void)hil_watchdog_stop(card);
    r = hil_watchdog_clear(card);
    if (r == -QERR_HIL_WATCHDOG_CLEAR)
        r = 0;
    if (r < 0 ||
        (r = hil_set_analog_output_ranges(card, motor_channel, 1, range_min, range_max)) < 0 ||
        (r = hil_watchdog_set_analog_expiration_state(card, motor_channel, 1, expire)) < 0 ||
        (r = hil_set_encoder_quadrature_mode(card, encoder_channels, 2, quad)) < 0 ||
        (r = hil_set_encoder_counts(card, encoder_channels, 2, zero_counts)) < 0 ||
        (r = qh_write(card, 0.0)) < 0) {
        qh_shutdown(card);
        free(h);
        return r;
    }
    h->card = card;
    h->expiration_volts = 0.0;
    *out = h;
    return 0;
}

static int qh_read_encoders(daq_handle *h, int32_t counts[2])
{
    t_int32 buf[2];
    t_error r = hil_read_encoder(h->card, encoder_channels, 2, buf);
    if (r < 0)
        return r;
    counts[0] = (int32_t)buf[0];
    counts[1] = (int32_t)buf[1];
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
        if ((r = hil_watchdog_clear(h->card)) < 0 && r != -QERR_HIL_WATCHDOG_CLEAR)
            return r;
        h->expired = 0;
    }
    r = qh_write(h->card, volts);
    return r < 0 ? r : 0;
}

static int qh_watchdog_arm(daq_handle *h, double timeout_s, double expiration_volts)
{
    t_error r;
    /* open() already set 0 V; only a different request touches the state again. */
    if (expiration_volts != h->expiration_volts) {
        t_double v[1];
        v[0] = expiration_volts;
        r = hil_watchdog_set_analog_expiration_state(h->card, motor_channel, 1, v);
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
    qh_shutdown(h->card);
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
};
