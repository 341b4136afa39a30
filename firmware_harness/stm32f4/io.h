/* The layer between the control loop and the cart: encoders, output, watchdog, clocks and
 * time stamps. io_board.c drives the real pins; io_emu.c replaces encoders and output by
 * frames to a host-side virtual cart (cart link of link.h) for QEMU's netduinoplus2, which
 * models neither the DAC, the GPIOs, the RCC nor the watchdog. Everything else (the timer
 * interrupt, the host link, the loop) is the same code in both builds. */
#ifndef LFJC_STM32_IO_H
#define LFJC_STM32_IO_H

#include <stdint.h>

/* Clocks, pins, timers; returns the core clock in Hz, 0 if the clock setup failed
 * (a run is then refused: the timer constants assume the configured clock). */
uint32_t io_init(void);
/* RCC_CSR's reset flags (bits 24-31) as the reset left them, then cleared (RMVF) so the next
 * reset reports only its own cause; call before io_init. 0 in emulation (no RCC model). */
uint32_t io_reset_flags(void);
/* The E-stop input (sup_extras.estop): 1 when open (tripped), 0 when closed. Board: PB5, an
 * input with its pull-up, wired through a normally-closed switch to ground, so that a
 * pressed switch or a cut wire reads high. Emulation: the virtual cart's CART_IN_ESTOP. */
int io_estop_tripped(void *ctx);
/* Clock of the host link's USART2 (APB1), Hz. */
uint32_t io_apb1_hz(void);
/* Timer clock of TIM3 and its prescaler/auto-reload for rate_hz; 0 if not exact. */
int io_loop_timer_setup(uint32_t rate_hz);

/* Time stamps for the timing report (cycles on silicon, virtual ns in QEMU). */
uint32_t io_stamp(void);
uint32_t io_stamp_hz(void);

/* Output codes: io_volts_to_code saturates; IO_ZERO_CODE is exactly 0 V. */
int32_t io_volts_to_code(double volts);
double io_code_to_volts(int32_t code);
extern const int32_t IO_ZERO_CODE;
extern const double IO_VOLTS_PER_CODE;
/* The largest |command| the output reproduces (board: the top code's voltage, within the
 * stage's reach of lfjc_board.h; emulation: 10 V). The supervisor clamps there, so a row's
 * command is the one applied. */
extern const double IO_VOLTAGE_LIMIT;

/* A run: zero the encoders (the cart must be at rest at the centre) and open the output;
 * 0 ready, 1 not yet (the emulation waits for the cart's first frame), < 0 error. */
int io_run_open(void);
int io_run_ready(void);
/* Encoder counts of the current sample: [0] cart, [1] joint cart. Returns 0, or a
 * LINK_DETAIL_* when the sample cannot be read. *nan_tap set for the test tap. */
int io_read_encoders(int32_t counts[2], int *nan_tap);
/* Write an output code (from the timer interrupt). */
void io_write_code(int32_t code, int final);
/* The 0 V code with interrupts possibly off and the loop dead (fault handlers). */
void io_safe_output(void);
/* Amplifier enable (board: a GPIO; emulation: nothing). */
void io_amp_enable(int on);
/* Called from the main loop: the emulation collects the cart's frame here. Returns 1
 * when the main loop may sleep until the next interrupt. */
int io_poll(void);
/* The same decision without touching a peripheral (called with interrupts masked). */
int io_can_sleep(void);

/* Emulation: the longest wait (stamps) from an output frame to the cart's complete answer
 * in the current run; 0 on the board. */
uint32_t io_worst_wait(void);
void io_reset_stats(void);

/* Board: clear the debugger's watchdog freeze bits (DBGMCU_APB1_FZ); emulation: nothing. */
void io_debug_unfreeze_watchdogs(void);

/* Independent watchdog. */
void io_watchdog_start(void);
void io_watchdog_reload(void);

#endif /* LFJC_STM32_IO_H */
