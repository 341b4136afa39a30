/* Rig profile: how the board is wired to the IP02 and the flexible-joint cart (channels,
 * signs, amplifier gain, DAC range, card options, I/O mode, E-stop line) and where the
 * carts' centre is (encoder offsets from `lfjc rig home`). Not law data: it reaches the
 * harness as a key=value file (`--rig FILE`, written by `lfjc run`/`lfjc rig` from the
 * config's [rig] section and the calibration file), never as generated constants. */
#ifndef LFJC_FW_RIG_PROFILE_H
#define LFJC_FW_RIG_PROFILE_H

#include <stddef.h>

#define RIG_MAX_OPTIONS 256

typedef enum {
    RIG_IO_SPLIT = 0,   /* hil_read_encoder, then hil_write_analog: the command of sample k
                         * is written at sample k, after its computation */
    RIG_IO_READ_WRITE,  /* one hil_read_write per sample: it writes the command of sample k-1
                         * while reading sample k, so exactly one sample of delay */
    RIG_IO_BOARD_CLOCKED /* a reader-writer task on the board's HARDWARE_CLOCK_0 at 1/T_s: one
                          * hil_task_read_write per sample, which blocks until the board takes
                          * the sample (the board paces the loop, not the host); the command of
                          * sample k-1 goes out at sample k, as in read_write */
} rig_io_mode;

typedef struct rig_profile {
    char board[32];           /* q2_usb | q8_usb | qpid_e */
    char card_id[32];         /* hil_open's identifier, "0" for the first board */
    unsigned encoder_channel[2]; /* [0] cart, [1] joint cart */
    int encoder_sign[2];      /* +1 or -1: a positive cart motion must read as positive */
    unsigned motor_channel;   /* analog output driving the amplifier */
    int motor_sign;           /* +1 or -1: positive volts must move the cart positive */
    double amplifier_gain;    /* motor volts per DAC volt (VoltPAQ: 1 or 3) */
    double dac_range;         /* DAC output is +/- this, V */
    int dac_bits;
    char card_options[RIG_MAX_OPTIONS]; /* hil_set_card_specific_options, "" for none */
    rig_io_mode io_mode;
    int estop_line;           /* digital input line of a limit switch / E-stop, -1 for none */
    int estop_active_level;   /* line level (0 or 1) that means "stop" */
    double rms_limit_v;       /* RMS motor voltage limit (motor rating), V; 0 = off */
    double rms_window_s;      /* time constant of the running mean square, s */
    int braking_zone;         /* 1: stop where the cart at 0 V would coast past the limit */
    double braking_margin;    /* safety factor on the coasting distance */
    long encoder_offset[2];   /* raw counts at the centre (calibration); reading = sign (raw - offset) */
    int calibrated;           /* the offsets come from a calibration file */
} rig_profile;

/* Defaults: today's wiring (q2_usb, card "0", encoders 0/1, output 0, all signs +1, gain 1,
 * the generated DAC range and bits, split I/O, no E-stop, supervisor extras on). */
void rig_profile_defaults(rig_profile *p);
/* Reads a key=value file (one per line, '#' comments). Returns 0, or -1 with a one-line
 * message naming the file, the line and the key. */
int rig_profile_load(const char *path, rig_profile *p, char *err, size_t errlen);
/* Checks the profile against the generated voltage limit: the command the limit asks
 * for must fit the DAC after the amplifier gain. */
int rig_profile_check(const rig_profile *p, double voltage_limit, char *err, size_t errlen);

/* The config's spelling of an I/O mode ("split", "read_write", "board_clocked"). */
const char *rig_io_mode_name(rig_io_mode m);

#endif
