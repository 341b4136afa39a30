#define _POSIX_C_SOURCE 200809L
#include "rig_profile.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lfjc_api.h"
#include "lfjc_rig_bounds.h"   /* generated: the config's [rig] intervals */

void rig_profile_defaults(rig_profile *p)
{
    memset(p, 0, sizeof *p);
    strcpy(p->board, "q2_usb");
    strcpy(p->card_id, "0");
    p->encoder_channel[0] = 0;
    p->encoder_channel[1] = 1;
    p->encoder_sign[0] = p->encoder_sign[1] = 1;
    p->motor_channel = 0;
    p->motor_sign = 1;
    p->amplifier_gain = 1.0;
    p->dac_range = LFJC_DAC_RANGE;
    p->dac_bits = LFJC_DAC_BITS;
    p->io_mode = RIG_IO_SPLIT;
    p->estop_line = -1;
    p->estop_active_level = 0;
    p->rms_limit_v = 6.0;
    p->rms_window_s = 10.0;
    p->braking_zone = 1;
    p->braking_margin = 1.5;
}

static int parse_long(const char *s, long lo, long hi, long *out)
{
    char *end;
    long v;
    errno = 0;
    v = strtol(s, &end, 10);
    if (end == s || *end != '\0' || errno != 0 || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

static int parse_real(const char *s, double lo, double hi, double *out)
{
    char *end;
    double v;
    errno = 0;
    v = strtod(s, &end);
    if (end == s || *end != '\0' || errno != 0 || !isfinite(v) || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

/* "a,b" into two longs. */
static int parse_pair(const char *s, long lo, long hi, long out[2])
{
    char buf[64];
    char *comma;
    if (strlen(s) >= sizeof buf)
        return -1;
    strcpy(buf, s);
    comma = strchr(buf, ',');
    if (comma == NULL)
        return -1;
    *comma = '\0';
    return parse_long(buf, lo, hi, &out[0]) == 0 && parse_long(comma + 1, lo, hi, &out[1]) == 0 ? 0 : -1;
}

static int is_sign(long v) { return v == 1 || v == -1; }

static char *trim(char *s)
{
    char *e;
    while (isspace((unsigned char)*s))
        s++;
    e = s + strlen(s);
    while (e > s && isspace((unsigned char)e[-1]))
        *--e = '\0';
    return s;
}

/* s for a message, at most cap - 1 characters, control characters (a '\r' inside a line)
 * as '?': the message stays one line. */
static const char *shown(const char *s, char *buf, size_t cap)
{
    size_t i;
    for (i = 0; s[i] != '\0' && i + 1 < cap; i++)
        buf[i] = (unsigned char)s[i] < 0x20 || s[i] == 0x7f ? '?' : s[i];
    buf[i] = '\0';
    return buf;
}

static int set_key(rig_profile *p, const char *k, const char *v, const char **why)
{
    long l, pair[2];
    double d;
    *why = NULL;
    if (strcmp(k, "board") == 0) {
        if (strcmp(v, "q2_usb") != 0 && strcmp(v, "q8_usb") != 0 && strcmp(v, "qpid_e") != 0)
            return *why = "is not q2_usb, q8_usb or qpid_e", -1;
        strcpy(p->board, v);
    } else if (strcmp(k, "card_id") == 0) {
        if (v[0] == '\0' || strlen(v) >= sizeof p->card_id)
            return *why = "must be 1 to 31 characters", -1;
        strcpy(p->card_id, v);
    } else if (strcmp(k, "encoder_channels") == 0) {
        if (parse_pair(v, LFJC_RIG_ENCODER_CHANNELS_LO, LFJC_RIG_ENCODER_CHANNELS_HI, pair) != 0 || pair[0] == pair[1])
            return *why = "is not two different channels in " LFJC_RIG_ENCODER_CHANNELS_RANGE " as 'cart,joint'", -1;
        p->encoder_channel[0] = (unsigned)pair[0];
        p->encoder_channel[1] = (unsigned)pair[1];
    } else if (strcmp(k, "encoder_signs") == 0) {
        if (parse_pair(v, -1, 1, pair) != 0 || !is_sign(pair[0]) || !is_sign(pair[1]))
            return *why = "is not two signs +1/-1 as 'cart,joint'", -1;
        p->encoder_sign[0] = (int)pair[0];
        p->encoder_sign[1] = (int)pair[1];
    } else if (strcmp(k, "motor_channel") == 0) {
        if (parse_long(v, LFJC_RIG_MOTOR_CHANNEL_LO, LFJC_RIG_MOTOR_CHANNEL_HI, &l) != 0)
            return *why = "is not a channel in " LFJC_RIG_MOTOR_CHANNEL_RANGE, -1;
        p->motor_channel = (unsigned)l;
    } else if (strcmp(k, "motor_sign") == 0) {
        if (parse_long(v, -1, 1, &l) != 0 || !is_sign(l))
            return *why = "is not +1 or -1", -1;
        p->motor_sign = (int)l;
    } else if (strcmp(k, "amplifier_gain") == 0) {
        if (parse_real(v, LFJC_RIG_AMPLIFIER_GAIN_LO, LFJC_RIG_AMPLIFIER_GAIN_HI, &d) != 0)
            return *why = "is not a gain in " LFJC_RIG_AMPLIFIER_GAIN_RANGE " (VoltPAQ: 1 or 3)", -1;
        p->amplifier_gain = d;
    } else if (strcmp(k, "dac_range") == 0) {
        if (parse_real(v, LFJC_RIG_DAC_RANGE_LO, LFJC_RIG_DAC_RANGE_HI, &d) != 0)
            return *why = "is not a range in " LFJC_RIG_DAC_RANGE_RANGE " V", -1;
        p->dac_range = d;
    } else if (strcmp(k, "dac_bits") == 0) {
        if (parse_long(v, LFJC_RIG_DAC_BITS_LO, LFJC_RIG_DAC_BITS_HI, &l) != 0)
            return *why = "is not " LFJC_RIG_DAC_BITS_RANGE " bits", -1;
        p->dac_bits = (int)l;
    } else if (strcmp(k, "card_options") == 0) {
        if (strlen(v) >= sizeof p->card_options)
            return *why = "is longer than 255 characters", -1;
        strcpy(p->card_options, v);
    } else if (strcmp(k, "io_mode") == 0) {
        if (strcmp(v, "split") == 0)
            p->io_mode = RIG_IO_SPLIT;
        else if (strcmp(v, "read_write") == 0)
            p->io_mode = RIG_IO_READ_WRITE;
        else if (strcmp(v, "board_clocked") == 0)
            p->io_mode = RIG_IO_BOARD_CLOCKED;
        else
            return *why = "is not split, read_write or board_clocked", -1;
    } else if (strcmp(k, "estop_line") == 0) {
        if (parse_long(v, LFJC_RIG_ESTOP_LINE_LO, LFJC_RIG_ESTOP_LINE_HI, &l) != 0)
            return *why = "is not a digital line in " LFJC_RIG_ESTOP_LINE_RANGE " (-1 for none)", -1;
        p->estop_line = (int)l;
    } else if (strcmp(k, "estop_active_level") == 0) {
        if (parse_long(v, LFJC_RIG_ESTOP_ACTIVE_LEVEL_LO, LFJC_RIG_ESTOP_ACTIVE_LEVEL_HI, &l) != 0)
            return *why = "is not 0 or 1", -1;
        p->estop_active_level = (int)l;
    } else if (strcmp(k, "rms_limit") == 0) {
        if (parse_real(v, LFJC_RIG_RMS_LIMIT_LO, LFJC_RIG_RMS_LIMIT_HI, &d) != 0)
            return *why = "is not in " LFJC_RIG_RMS_LIMIT_RANGE " V (0 = off)", -1;
        p->rms_limit_v = d;
    } else if (strcmp(k, "rms_window") == 0) {
        if (parse_real(v, LFJC_RIG_RMS_WINDOW_LO, LFJC_RIG_RMS_WINDOW_HI, &d) != 0)
            return *why = "is not in " LFJC_RIG_RMS_WINDOW_RANGE " s", -1;
        p->rms_window_s = d;
    } else if (strcmp(k, "braking_zone") == 0) {
        if (parse_long(v, 0, 1, &l) != 0)
            return *why = "is not 0 or 1", -1;
        p->braking_zone = (int)l;
    } else if (strcmp(k, "braking_margin") == 0) {
        if (parse_real(v, LFJC_RIG_BRAKING_MARGIN_LO, LFJC_RIG_BRAKING_MARGIN_HI, &d) != 0)
            return *why = "is not a factor in " LFJC_RIG_BRAKING_MARGIN_RANGE, -1;
        p->braking_margin = d;
    } else if (strcmp(k, "encoder_offsets") == 0) {
        if (parse_pair(v, -2147483647L, 2147483647L, pair) != 0)
            return *why = "is not two counts as 'cart,joint'", -1;
        p->encoder_offset[0] = pair[0];
        p->encoder_offset[1] = pair[1];
        p->calibrated = 1;
    } else {
        return *why = "unknown key", -1;
    }
    return 0;
}

int rig_profile_load(const char *path, rig_profile *p, char *err, size_t errlen)
{
    FILE *f = fopen(path, "r");
    char line[512], shown_key[sizeof line], shown_val[61];
    int n = 0;
    if (f == NULL) {
        snprintf(err, errlen, "--rig: cannot read '%s': %s", path, strerror(errno));
        return -1;
    }
    while (fgets(line, sizeof line, f) != NULL) {
        char *s, *eq, *key, *val;
        const char *why;
        n++;
        if (strchr(line, '\n') == NULL && !feof(f)) {
            snprintf(err, errlen, "--rig: %s:%d: line longer than %d characters", path, n,
                     (int)sizeof line - 2);
            fclose(f);
            return -1;
        }
        s = trim(line);
        if (*s == '\0' || *s == '#')
            continue;
        eq = strchr(s, '=');
        if (eq == NULL) {
            snprintf(err, errlen, "--rig: %s:%d: '%s' is not key=value", path, n,
                     shown(s, shown_val, sizeof shown_val));
            fclose(f);
            return -1;
        }
        *eq = '\0';
        key = trim(s);
        val = trim(eq + 1); /* everything after the first '=' (card options contain '=') */
        if (set_key(p, key, val, &why) != 0) {
            snprintf(err, errlen, "--rig: %s:%d: %s = '%s': %s", path, n, shown(key, shown_key, sizeof shown_key),
                     shown(val, shown_val, sizeof shown_val), why);
            fclose(f);
            return -1;
        }
    }
    fclose(f);
    return 0;
}

int rig_profile_check(const rig_profile *p, double voltage_limit, char *err, size_t errlen)
{
    if (voltage_limit / p->amplifier_gain > p->dac_range + 1e-12) {
        snprintf(err, errlen,
                 "--rig: the %g V voltage limit needs %g V from the DAC at amplifier gain %g, "
                 "beyond its +/-%g V range", voltage_limit, voltage_limit / p->amplifier_gain,
                 p->amplifier_gain, p->dac_range);
        return -1;
    }
    return 0;
}

const char *rig_io_mode_name(rig_io_mode m)
{
    return m == RIG_IO_READ_WRITE ? "read_write" : m == RIG_IO_BOARD_CLOCKED ? "board_clocked" : "split";
}
