/* Board-level helpers of the PIL image: cycle-free instruction timing and exit codes. */
#ifndef LFJC_MCU_H
#define LFJC_MCU_H

#include <stdint.h>

/* qemu-system-arm exit statuses (besides 0 = host closed the link after a clean run). */
#define LFJC_MCU_EXIT_IO     3   /* the link broke mid-frame or could not be opened */
#define LFJC_MCU_EXIT_STEP   4   /* a generated function returned non-zero */
#define LFJC_MCU_EXIT_FAULT  5   /* CPU fault */

/* SysTick on the CPU clock, free-running down-counter (24 bits), no interrupt. Under
 * `-icount shift=N` QEMU's virtual time advances exactly 2^N ns per instruction, so the
 * ticks between two reads count instructions (the host converts with a calibration). */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static inline void systick_start(void)
{
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = (1u << 2) | 1u;   /* CLKSOURCE = processor clock, ENABLE */
}

static inline uint32_t systick_now(void) { return SYST_CVR; }

/* Ticks elapsed from a to b (down-counter, modulo 2^24). */
static inline uint32_t systick_elapsed(uint32_t a, uint32_t b) { return (a - b) & 0x00FFFFFFu; }

uint32_t mcu_stack_used_bytes(void);

#endif /* LFJC_MCU_H */
