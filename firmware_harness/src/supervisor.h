/* Safety supervisor: the stop causes, their exit codes, and the per-sample checks.
 * Every cause leads to the same stop: 0 V written, DAQ closed, log flushed. */
#ifndef LFJC_FW_SUPERVISOR_H
#define LFJC_FW_SUPERVISOR_H

#include "lfjc_api.h"
#include "lfjc_stop_causes.h"

/* The stop causes, in the order of lfjc/core/stop_causes.py (generated: lfjc_stop_causes.h,
 * with each one's exit_reason, exit code and message). The board sends the index. */
typedef enum {
#define X(e, name, code, message) e,
    LFJC_STOP_CAUSES
#undef X
    FW_N_CAUSES
} fw_cause;

int fw_cause_exit_code(fw_cause c);
const char *fw_cause_name(fw_cause c);    /* JSON exit_reason */
const char *fw_cause_message(fw_cause c); /* one-line human text */

/* Exit codes that are not stop causes. */
#define FW_EXIT_USAGE 2
#define FW_EXIT_BACKEND_NOT_BUILT 3

/* Checks a rig run adds (rig profile, `--rig`): off unless sup_configure turned them on,
 * so the virtual cart without a profile keeps the Python simulator's stop semantics. */
typedef struct {
    int braking_zone;          /* stop where coasting at 0 V would pass the position limit */
    double braking_margin;     /* factor on the model's coasting distance */
    double rms_limit_v;        /* 0 = off */
    double rms_window_s;       /* time constant of the running mean square */
    int (*estop)(void *ctx);   /* 1 = tripped; NULL = no input */
    void *estop_ctx;
} sup_extras;

/* Process-wide: every sup_init after this call takes these checks (main.c sets them from
 * the rig profile before the loop). NULL turns them off again. */
void sup_configure(const sup_extras *e);
/* Distance (m) a cart coasts at 0 V per m/s of initial speed, from the generated plant
 * (both carts started together at 1 m/s; the larger of the two excursions). */
double sup_coast_m_per_mps(void);
/* The reference's largest |r| must leave room for the braking zone at rest. */
int sup_reference_fits(double offset_m, double amplitude_m, double limit_m);

/* The arithmetic of the per-sample checks. double by default (the host harness); float with
 * -DLFJC_SUP_SINGLE (the STM32 images, whose FPU is single precision and whose measurements
 * and commands are floats). Both give the same decisions and the same clamped command for
 * float inputs: every comparison is against a limit rounded to sup_real in the direction that
 * keeps it exact, and the two whose float rounding could change the outcome (the jump and
 * braking-zone sums) are decided again in double when they fall within 2^-18 of their limit
 * (supervisor.c). The running mean square is kept in double in both. */
#ifdef LFJC_SUP_SINGLE
typedef float sup_real;
#else
typedef double sup_real;
#endif

typedef struct {
    double position_limit_m;
    double voltage_limit_v;
    double max_step_m;     /* largest credible position change in one sample */
    double stall_volts;    /* |u| at or above which a free cart must move */
    long stall_samples;    /* consecutive frozen samples under stall_volts: stuck */
    /* the limits above as the checks compare them (sup_real; sup_init) */
    sup_real position_limit;   /* largest sup_real <= position_limit_m */
    sup_real voltage_limit;    /* voltage_limit_v rounded (exact for the generated limits) */
    sup_real stall_above;      /* smallest sup_real >= stall_volts */
    sup_real jump_lo, jump_hi; /* max_step_m (1 -+ 2^-18), rounded outwards */
    sup_real brake_lo, brake_hi; /* position_limit_m (1 -+ 2^-18), rounded outwards */
    /* running state */
    int have_prev;
    long gap;              /* periods since the previous measurement (1, more after skipped ones) */
    sup_real prev_pos[2];
    sup_real prev_u;
    long frozen;
    int frozen_sign;
    /* rig extras (sup_extras) */
    sup_extras x;
    double coast_m_per_mps;
    sup_real coast;        /* coast_m_per_mps rounded */
    int rms_on;            /* rms_alpha > 0 */
    double rms_alpha;      /* 1 - exp(-T_s / rms_window_s) */
    double rms_limit_sq;   /* rms_limit_v^2 */
    double mean_square;    /* running mean of u^2, V^2 */
} supervisor;

/* Limits from the generated constants; thresholds scale with T_s. */
void sup_init(supervisor *s, double T_s);
/* Checks one measurement; call once per sample before the controller. */
fw_cause sup_check_measurement(supervisor *s, const lfjc_meas *y);
/* The loop skipped `periods` sample periods (overrun policy) before the next measurement:
 * the carts may have moved that much longer, so the jump check allows it. */
void sup_note_skipped(supervisor *s, long periods);
/* Lowers the command clamp to limit_v (after sup_init; a larger limit_v changes nothing):
 * an output stage that reaches less than the law's limit. */
void sup_limit_voltage(supervisor *s, double limit_v);
/* Checks the controller's result; on FW_RUNNING *u_out is u clamped to the limit. */
fw_cause sup_check_command(supervisor *s, int ctrl_rc, sup_real u, sup_real *u_out);

#endif
