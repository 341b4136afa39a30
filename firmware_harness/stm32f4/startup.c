/* Reset, vector table and fault handlers of the STM32F4 image.
 *
 * Every fault and every interrupt without a handler ends in fw_fault(): the output goes
 * to its 0 V code and the amplifier is disabled first, then a fault frame is sent on the
 * host link, then the core waits for the independent watchdog to reset it (on silicon;
 * QEMU does not model the IWDG, the emulation stays halted). */
#include <stdint.h>

#include "stm32f4_regs.h"

extern uint32_t __data_start[], __data_end[], __data_load[];
extern uint32_t __bss_start[], __bss_end[];
extern uint32_t __stack_top[], __stack_limit[];

int main(void);
void reset_handler(void);
uint32_t fw_stack_size(void);
uint32_t fw_stack_used(void);
void fw_fault_entry(void);
void tim3_irq(void);
void usart2_irq(void);

#define F fw_fault_entry
#define R2 F, F
#define R4 R2, R2
#define R8 R4, R4
#define R16 R8, R8
#define R32 R16, R16

/* Every entry is filled: a stray exception ends in the fault path, never at address 0. */
__attribute__((section(".vectors"), used))
static void (*const vectors[])(void) = {
    (void (*)(void))(uintptr_t)__stack_top,
    reset_handler,
    F,      /* 2 NMI */
    F,      /* 3 HardFault */
    F,      /* 4 MemManage */
    F,      /* 5 BusFault */
    F,      /* 6 UsageFault */
    R4,     /* 7-10 reserved */
    F,      /* 11 SVCall: never used */
    F,      /* 12 DebugMonitor */
    F,      /* 13 reserved */
    F,      /* 14 PendSV: never used */
    F,      /* 15 SysTick: never used as an interrupt */
    R16, R8, R4, F,             /* IRQ 0-28 */
    tim3_irq,                   /* IRQ 29 = IRQ_TIM3 */
    R8,                         /* IRQ 30-37 */
    usart2_irq,                 /* IRQ 38 = IRQ_USART2 */
    R32, R16, R8, R2,           /* IRQ 39-96 */
};
typedef char vector_table_complete[(sizeof vectors / sizeof vectors[0] == 16 + N_IRQS) ? 1 : -1];
typedef char tim3_position[(IRQ_TIM3 == 29 && IRQ_USART2 == 38 && N_IRQS == 97) ? 1 : -1];

#define STACK_PAINT 0xC5C5C5C5u

uint32_t fw_stack_size(void)
{
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)__stack_limit);
}

uint32_t fw_stack_used(void)
{
    const uint32_t *p = __stack_limit;
    while (p < __stack_top && *p == STACK_PAINT)
        ++p;
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)p);
}

void reset_handler(void)
{
    uint32_t *dst;
    const uint32_t *src;

    /* Full access to CP10/CP11 before any floating-point instruction (-mfloat-abi=hard). */
    SCB_CPACR |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    /* Separate handlers for MemManage, BusFault and UsageFault; trap division by zero. */
    SCB_SHCSR |= SCB_SHCSR_MEMFAULTENA | SCB_SHCSR_BUSFAULTENA | SCB_SHCSR_USGFAULTENA;
    SCB_CCR |= SCB_CCR_DIV_0_TRP;

    for (src = __data_load, dst = __data_start; dst < __data_end;)
        *dst++ = *src++;
    for (dst = __bss_start; dst < __bss_end;)
        *dst++ = 0;
    {
        /* Paint the stack below the running frame: the deepest word ever written since
         * reset is the high-water mark (fw_stack_used, in every end frame). */
        uint32_t sp;
        __asm__ volatile("mov %0, sp" : "=r"(sp));
        for (dst = __stack_limit; (uintptr_t)dst < sp - 64u;)
            *dst++ = STACK_PAINT;
    }

    (void)main();
    for (;;)
        fw_fault_entry();
}
