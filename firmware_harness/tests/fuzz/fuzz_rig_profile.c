/* rig_profile_load and rig_profile_check (src/rig_profile.c) on the key=value file of
 * rig_profile.h, over the defaults (as main.c reads --rig). A file it accepts must leave
 * every field within what set_key declares (board of the three, card_id of 1 to 31
 * characters, two different encoder channels, signs +/-1, card options < 256 characters, a
 * known I/O mode, E-stop level 0/1, braking zone 0/1, 32-bit encoder offsets, and every
 * bounded value within the config's interval of lfjc_rig_bounds.h: amplifier gain, DAC range
 * and bits, channels, E-stop line, RMS limit and window, braking margin); rig_profile_check then decides without
 * an error of its own. A refused file (or profile) gets a one-line message. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz.h"
#include "lfjc_api.h"
#include "lfjc_rig_bounds.h"   /* the config's [rig] intervals (generated from RigParams) */
#include "rig_profile.h"

#define ERRLEN 512

static const char *const dict[] = {
    "board", "card_id", "encoder_channels", "encoder_signs", "motor_channel", "motor_sign",
    "amplifier_gain", "dac_range", "dac_bits", "card_options", "io_mode", "estop_line",
    "estop_active_level", "rms_limit", "rms_window", "braking_zone", "braking_margin", "encoder_offsets",
    "q2_usb", "q8_usb", "qpid_e", "split", "read_write", "board_clocked", "0,1", "1,-1", "-1,-1",
    "2147483647,-2147483647", "2147483648,0", "63,62", "update_rate=normal;ext_int_polarity=0",
    "encoder_offsets=1,2\n", "card_options=a=b=c\n", "\n=\n", NULL};

const fuzz_target fuzz_this = {"rig_profile", dict, 8192};

int fuzz_setup(void) { return 0; }

static int one_of(const char *s, const char *a, const char *b, const char *c)
{
    return strcmp(s, a) == 0 || strcmp(s, b) == 0 || strcmp(s, c) == 0;
}

static int in(double v, double lo, double hi) { return isfinite(v) && v >= lo && v <= hi; }

static void check_loaded(const rig_profile *p)
{
    static const double limits[] = {LFJC_VOLTAGE_LIMIT, 0.0, 1.0, 24.0, 500.0};
    char err[ERRLEN];
    size_t i;
    if (memchr(p->board, '\0', sizeof p->board) == NULL || !one_of(p->board, "q2_usb", "q8_usb", "qpid_e"))
        fuzz_fail("board accepted");
    if (memchr(p->card_id, '\0', sizeof p->card_id) == NULL || p->card_id[0] == '\0')
        fuzz_fail("card_id accepted");
    if (memchr(p->card_options, '\0', sizeof p->card_options) == NULL)
        fuzz_fail("card_options not NUL-terminated");
    if (p->encoder_channel[0] > LFJC_RIG_ENCODER_CHANNELS_HI || p->encoder_channel[1] > LFJC_RIG_ENCODER_CHANNELS_HI ||
        p->encoder_channel[0] == p->encoder_channel[1])
        fuzz_fail("encoder channels %u,%u accepted", p->encoder_channel[0], p->encoder_channel[1]);
    if ((p->encoder_sign[0] != 1 && p->encoder_sign[0] != -1) ||
        (p->encoder_sign[1] != 1 && p->encoder_sign[1] != -1) || (p->motor_sign != 1 && p->motor_sign != -1))
        fuzz_fail("signs %d,%d motor %d accepted", p->encoder_sign[0], p->encoder_sign[1], p->motor_sign);
    if (p->motor_channel > LFJC_RIG_MOTOR_CHANNEL_HI)
        fuzz_fail("motor_channel %u accepted", p->motor_channel);
    if (!in(p->amplifier_gain, LFJC_RIG_AMPLIFIER_GAIN_LO, LFJC_RIG_AMPLIFIER_GAIN_HI) ||
        !in(p->dac_range, LFJC_RIG_DAC_RANGE_LO, LFJC_RIG_DAC_RANGE_HI) || p->dac_bits < LFJC_RIG_DAC_BITS_LO ||
        p->dac_bits > LFJC_RIG_DAC_BITS_HI)
        fuzz_fail("amplifier_gain %g dac_range %g dac_bits %d accepted", p->amplifier_gain, p->dac_range, p->dac_bits);
    if (p->io_mode != RIG_IO_SPLIT && p->io_mode != RIG_IO_READ_WRITE && p->io_mode != RIG_IO_BOARD_CLOCKED)
        fuzz_fail("io_mode %d", (int)p->io_mode);
    if (p->estop_line < LFJC_RIG_ESTOP_LINE_LO || p->estop_line > LFJC_RIG_ESTOP_LINE_HI ||
        (p->estop_active_level != 0 && p->estop_active_level != 1))
        fuzz_fail("estop %d level %d accepted", p->estop_line, p->estop_active_level);
    if (!in(p->rms_limit_v, LFJC_RIG_RMS_LIMIT_LO, LFJC_RIG_RMS_LIMIT_HI) ||
        !in(p->rms_window_s, LFJC_RIG_RMS_WINDOW_LO, LFJC_RIG_RMS_WINDOW_HI))
        fuzz_fail("rms_limit %g rms_window %g accepted", p->rms_limit_v, p->rms_window_s);
    if ((p->braking_zone != 0 && p->braking_zone != 1) ||
        !in(p->braking_margin, LFJC_RIG_BRAKING_MARGIN_LO, LFJC_RIG_BRAKING_MARGIN_HI))
        fuzz_fail("braking_zone %d margin %g accepted", p->braking_zone, p->braking_margin);
    if (p->encoder_offset[0] < -2147483647L || p->encoder_offset[0] > 2147483647L ||
        p->encoder_offset[1] < -2147483647L || p->encoder_offset[1] > 2147483647L ||
        (p->calibrated != 0 && p->calibrated != 1))
        fuzz_fail("encoder offsets %ld,%ld accepted", p->encoder_offset[0], p->encoder_offset[1]);
    for (i = 0; i < sizeof limits / sizeof limits[0]; i++) {
        const int rc = rig_profile_check(p, limits[i], err, sizeof err);
        const int fits = limits[i] / p->amplifier_gain <= p->dac_range + 1e-12;
        if (rc != (fits ? 0 : -1))
            fuzz_fail("rig_profile_check(%g V) = %d at gain %g, range %g", limits[i], rc, p->amplifier_gain,
                      p->dac_range);
        if (rc != 0)
            fuzz_check_error(err, sizeof err, "--rig: ");
    }
}

void fuzz_one(const uint8_t *data, size_t size)
{
    const char *path = fuzz_input_path(data, size);
    rig_profile *p = malloc(sizeof *p);   /* heap: an overrun of the struct is caught */
    char *err = malloc(ERRLEN);
    if (p == NULL || err == NULL)
        abort();
    rig_profile_defaults(p);
    if (rig_profile_load(path, p, err, ERRLEN) == 0)
        check_loaded(p);
    else
        fuzz_check_error(err, ERRLEN, "--rig: ");
    free(err);
    free(p);
}
