/* TEST DOUBLE of the Quanser HIL library: inspection and fault-injection hooks that
 * tests use to check what daq_quanser.c did to the "card". Test executables only. */
#ifndef LFJC_HIL_TEST_DOUBLE_H
#define LFJC_HIL_TEST_DOUBLE_H

/* Function ids in the call record. */
typedef enum {
    HTD_OPEN, HTD_CLOSE, HTD_SET_ENCODER_COUNTS, HTD_SET_QUADRATURE, HTD_SET_OUTPUT_RANGES,
    HTD_READ_ENCODER, HTD_WRITE_ANALOG, HTD_WD_SET_EXPIRATION, HTD_WD_START, HTD_WD_RELOAD,
    HTD_WD_STOP, HTD_WD_CLEAR, HTD_SET_CARD_OPTIONS, HTD_READ, HTD_READ_WRITE,
    HTD_TASK_CREATE, HTD_TASK_SET_OVERFLOW_MODE, HTD_TASK_GET_OVERFLOWS, HTD_TASK_START, HTD_TASK_READ_WRITE,
    HTD_TASK_STOP, HTD_TASK_DELETE, HTD_TASK_WRITE, HTD_N_FUNCS
} htd_func;

/* Forget all calls and injected faults; the virtual cart returns to rest. */
void htd_reset(void);
/* Call number nth (0-based) of func returns an injected error. */
void htd_fail_call(htd_func func, long nth);
/* Reload number nth (0-based) reports that the watchdog had already expired. */
void htd_expire_at_reload(long nth);

long htd_n_calls(void);
htd_func htd_call(long i);
double htd_call_arg(long i); /* volts written / expiration volts / timeout, else 0 */
long htd_count(htd_func func);
const char *htd_func_name(htd_func func);
double htd_last_written_volts(void);
double htd_expiration_volts(void);
int htd_quadrature_mode(int channel);
int htd_card_open(void);
const char *htd_card_options(void); /* last hil_set_card_specific_options string */
int htd_watchdog_expired(void);
int htd_task_exists(void);          /* created and not deleted */
int htd_task_running(void);         /* started and not stopped */
double htd_task_frequency(void);    /* hil_task_start's frequency, Hz */
int htd_task_clock(void);           /* hil_task_start's clock */
long htd_task_overflows(void);      /* samples lost to the buffer (overwrite mode) */
double htd_output_volts(void);      /* what drives the plant: last write or expiration state */
/* Physical rig behind the card, as LFJC_HIL_TEST_DOUBLE_RIG sets it (see below). */
void htd_set_rig(const char *spec);

/* The watchdog is timed: started with timeout T, it expires when no reload came within T
 * of the last one (or of the start); from then on the output is the expiration state,
 * writes and reads are refused until hil_watchdog_clear.
 *
 * Environment (for runs of the whole program as a subprocess):
 *   LFJC_HIL_TEST_DOUBLE_RIG=K=V,K=V    the physical rig: cart_sign, joint_sign (+1/-1:
 *       how each encoder is wired), scale (counts per metre relative to the nominal:
 *       e.g. 0.25 for an encoder read in 1X), motor_sign (-1: motor leads swapped),
 *       start_counts=A:B (counter values with the carts at rest at x = 0), start_velocity
 *       (both carts start moving at this speed, m/s), end_stop=D (an inelastic stop at
 *       x = -D for both carts), amp_gain=G (the amplifier's motor volts per DAC volt,
 *       default 1: 3 is a VoltPAQ's gain switch at x3), coulomb=FC:FJC (Coulomb friction of
 *       the cart and the joint cart, N; the generated plant's smooth sign with
 *       coulomb_velocity, default 0.002 m/s, as the twin),
 *       latency_us, jitter_us (each read takes latency + U(0, jitter) microseconds),
 *       estop_line, estop_at (digital line estop_line reads 1 until read estop_at, 0 from
 *       then on: an active-low switch that trips), crash_at (read N raises SIGSEGV in
 *       the calling program, or the signal crash_signal=N; the next analog write, its
 *       fatal-signal 0 V, writes the trace),
 *       late_from (latency_us and jitter_us apply from read N on, with a task from sample N on;
 *       default 0)
 *
 * Board-clocked task (hil_task_*): the board's clock is CLOCK_MONOTONIC: after hil_task_start
 * at frequency f, sample j is taken at start + j/f (the plant advances one sample, the
 * inputs go to the task's input buffer, then the newest command written by
 * hil_task_read_write goes to the output; with none, the output holds and the sample counts as
 * an output underflow, "# task_output_underflows"; hil_task_write before hil_task_start
 * primes the output for the first sample). Ticks are processed
 * when the program next calls the double, in order, so a late caller sees exactly what the
 * board would have done. The input buffer holds samples_in_buffer samples; a tick that finds
 * it full overwrites the oldest and counts one overflow (BUFFER_MODE_OVERWRITE_ON_OVERFLOW),
 * or makes the next hil_task_read_write fail with QERR_BUFFER_OVERFLOW (the default mode).
 * hil_task_read_write blocks until the next sample. latency_us/jitter_us delay its return
 * after the sample is taken (a late reader). hil_write_analog to a channel the running task
 * writes is refused: the task owns it until hil_task_stop.
 *
 *   LFJC_HIL_TEST_DOUBLE_FAIL=FUNC@N    e.g. hil_read_encoder@50
 *   LFJC_HIL_TEST_DOUBLE_EXPIRE_AT=N    reload N reports expiry
 *   LFJC_HIL_TEST_DOUBLE_TRACE=PATH     hil_close writes the call record there:
 *       one "name arg" line per call, then "# key value" summary lines. */
#endif
