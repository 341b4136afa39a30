/* Reset and fault handling for a bare-metal Cortex-M4F (mps2-an386 under QEMU). */
#include <stdint.h>

#include "mcu.h"
#include "semihost.h"

extern uint32_t __data_start[], __data_end[], __data_load[];
extern uint32_t __bss_start[], __bss_end[];
extern uint32_t __stack_limit[], __stack_top[];

int main(void);
void reset_handler(void);
static void fault_handler(void);

#define CPACR (*(volatile uint32_t *)0xE000ED88u)
#define STACK_PAINT 0x5AC6E5A5u

/* Only what the PIL image needs: reset, and faults that report and stop instead of hanging. */
__attribute__((section(".vectors"), used))
static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)__stack_top,
    reset_handler,
    fault_handler,  /* NMI */
    fault_handler,  /* HardFault */
    fault_handler,  /* MemManage */
    fault_handler,  /* BusFault */
    fault_handler,  /* UsageFault */
    0, 0, 0, 0,
    fault_handler,  /* SVCall */
    fault_handler,  /* DebugMon */
    0,
    fault_handler,  /* PendSV */
    fault_handler,  /* SysTick: never enabled as an interrupt */
};

static void fault_handler(void)
{
    sh_puts("lfjc pil: CPU fault\n");
    sh_exit(LFJC_MCU_EXIT_FAULT);
}

uint32_t mcu_stack_used_bytes(void)
{
    const uint32_t *p = __stack_limit;
    while (p < __stack_top && *p == STACK_PAINT) ++p;
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)p);
}

void reset_handler(void)
{
    uint32_t *dst;
    const uint32_t *src;
    uintptr_t sp;

    /* Full access to CP10/CP11 before any floating-point instruction (-mfloat-abi=hard). */
    CPACR |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");

    for (src = __data_load, dst = __data_start; dst < __data_end;) *dst++ = *src++;
    for (dst = __bss_start; dst < __bss_end;) *dst++ = 0;

    /* Paint the unused stack so that its high-water mark can be reported. */
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (dst = __stack_limit; (uintptr_t)dst < sp - 64u;) *dst++ = STACK_PAINT;

    sh_exit(main());
}
