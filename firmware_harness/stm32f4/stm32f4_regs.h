/* The STM32F4 registers this firmware touches, written from the register maps of the
 * reference manuals RM0390 (STM32F446) and RM0090 (STM32F405/407): the peripherals used
 * here sit at the same addresses with the same bits on both. Only what is used is defined.
 * Cortex-M4 core registers (SCB, NVIC, SysTick, DWT, FPU) are from the ARMv7-M
 * architecture reference manual. */
#ifndef LFJC_STM32F4_REGS_H
#define LFJC_STM32F4_REGS_H

#include <stdint.h>

#ifndef REG32   /* a host test may map the registers onto a fake block */
#define REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
#endif

/* ---- Cortex-M4 core ------------------------------------------------------------------ */
#define SCB_VTOR   REG32(0xE000ED08u)
#define SCB_AIRCR  REG32(0xE000ED0Cu)
#define SCB_AIRCR_VECTKEY   (0x05FAu << 16)
#define SCB_AIRCR_SYSRESETREQ (1u << 2)
#define SCB_CCR    REG32(0xE000ED14u)
#define SCB_CCR_DIV_0_TRP   (1u << 4)
#define SCB_SHCSR  REG32(0xE000ED24u)
#define SCB_SHCSR_MEMFAULTENA (1u << 16)
#define SCB_SHCSR_BUSFAULTENA (1u << 17)
#define SCB_SHCSR_USGFAULTENA (1u << 18)
#define SCB_CFSR   REG32(0xE000ED28u)
#define SCB_CPACR  REG32(0xE000ED88u)
#define FPU_FPCCR  REG32(0xE000EF34u)

#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (n))
#define NVIC_ICER(n) REG32(0xE000E180u + 4u * (n))
#define NVIC_ICPR(n) REG32(0xE000E280u + 4u * (n))
#define NVIC_IPR8(irq) (*(volatile uint8_t *)(uintptr_t)(0xE000E400u + (irq)))

#define SYST_CSR   REG32(0xE000E010u)
#define SYST_RVR   REG32(0xE000E014u)
#define SYST_CVR   REG32(0xE000E018u)
#define SYST_CSR_ENABLE    (1u << 0)
#define SYST_CSR_CLKSOURCE (1u << 2)   /* 1 = processor clock */

/* DWT cycle counter (silicon only: QEMU does not model the DWT). */
#define DEMCR      REG32(0xE000EDFCu)
#define DEMCR_TRCENA (1u << 24)
#define DWT_CTRL   REG32(0xE0001000u)
#define DWT_CYCCNT REG32(0xE0001004u)

/* DBGMCU (MCU debug component): RM0390 33.16, RM0090 38.16. DBGMCU_APB1_FZ is reset by
 * power-on only, not by a system or watchdog reset. */
#define DBGMCU_APB1_FZ REG32(0xE0042008u)
#define DBGMCU_APB1_FZ_DBG_WWDG_STOP (1u << 11)
#define DBGMCU_APB1_FZ_DBG_IWDG_STOP (1u << 12)

/* ---- Interrupt numbers (position in the vector table after the 16 core entries) ------- */
#define IRQ_TIM2    28
#define IRQ_TIM3    29
#define IRQ_TIM4    30
#define IRQ_USART2  38
#define IRQ_USART3  39
#define IRQ_TIM5    50
#define N_IRQS      97                  /* STM32F446: positions 0..96 */

/* ---- RCC (reset and clock control) --------------------------------------------------- */
#define RCC_BASE     0x40023800u
#define RCC_CR       REG32(RCC_BASE + 0x00u)
#define RCC_CR_HSION   (1u << 0)
#define RCC_CR_HSIRDY  (1u << 1)
#define RCC_CR_HSEON   (1u << 16)
#define RCC_CR_HSERDY  (1u << 17)
#define RCC_CR_CSSON   (1u << 19)
#define RCC_CR_HSEBYP  (1u << 18)
#define RCC_CR_PLLON   (1u << 24)
#define RCC_CR_PLLRDY  (1u << 25)
#define RCC_PLLCFGR  REG32(RCC_BASE + 0x04u)
#define RCC_PLLCFGR_PLLM(m)  ((uint32_t)(m) << 0)    /* 2..63 */
#define RCC_PLLCFGR_PLLN(n)  ((uint32_t)(n) << 6)    /* 50..432 */
#define RCC_PLLCFGR_PLLP(p)  ((uint32_t)(((p) / 2u) - 1u) << 16)  /* 2, 4, 6, 8 */
#define RCC_PLLCFGR_PLLSRC_HSE (1u << 22)
#define RCC_PLLCFGR_PLLQ(q)  ((uint32_t)(q) << 24)   /* 2..15 */
#define RCC_PLLCFGR_PLLR(r)  ((uint32_t)(r) << 28)   /* F446 only, 2..7 */
#define RCC_CFGR     REG32(RCC_BASE + 0x08u)
#define RCC_CFGR_SW_PLL      (2u << 0)
#define RCC_CFGR_SWS_MASK    (3u << 2)
#define RCC_CFGR_SWS_PLL     (2u << 2)
#define RCC_CFGR_PPRE1_DIV4  (5u << 10)
#define RCC_CFGR_PPRE2_DIV2  (4u << 13)
#define RCC_AHB1ENR  REG32(RCC_BASE + 0x30u)
#define RCC_AHB1ENR_GPIOAEN (1u << 0)
#define RCC_AHB1ENR_GPIOBEN (1u << 1)
#define RCC_AHB1ENR_GPIOCEN (1u << 2)
#define RCC_APB1ENR  REG32(RCC_BASE + 0x40u)
#define RCC_APB1ENR_TIM2EN   (1u << 0)
#define RCC_APB1ENR_TIM3EN   (1u << 1)
#define RCC_APB1ENR_TIM4EN   (1u << 2)
#define RCC_APB1ENR_TIM5EN   (1u << 3)
#define RCC_APB1ENR_USART2EN (1u << 17)
#define RCC_APB1ENR_USART3EN (1u << 18)
#define RCC_APB1ENR_PWREN    (1u << 28)
#define RCC_APB1ENR_DACEN    (1u << 29)
#define RCC_CSR      REG32(RCC_BASE + 0x74u)
#define RCC_CSR_LSION   (1u << 0)
#define RCC_CSR_RMVF    (1u << 24)
#define RCC_CSR_IWDGRSTF (1u << 29)

/* ---- Flash interface: wait states ---------------------------------------------------- */
#define FLASH_ACR    REG32(0x40023C00u)
#define FLASH_ACR_LATENCY(ws) ((uint32_t)(ws) << 0)
#define FLASH_ACR_PRFTEN (1u << 8)
#define FLASH_ACR_ICEN   (1u << 9)
#define FLASH_ACR_DCEN   (1u << 10)

/* ---- GPIO ---------------------------------------------------------------------------- */
#define GPIOA_BASE 0x40020000u
#define GPIOB_BASE 0x40020400u
#define GPIOC_BASE 0x40020800u
#define GPIO_MODER(b)   REG32((b) + 0x00u)
#define GPIO_OTYPER(b)  REG32((b) + 0x04u)
#define GPIO_OSPEEDR(b) REG32((b) + 0x08u)
#define GPIO_PUPDR(b)   REG32((b) + 0x0Cu)
#define GPIO_BSRR(b)    REG32((b) + 0x18u)
#define GPIO_AFRL(b)    REG32((b) + 0x20u)
#define GPIO_AFRH(b)    REG32((b) + 0x24u)
#define GPIO_IDR(b)     REG32((b) + 0x10u)
#define GPIO_MODE_IN     0u
#define GPIO_PULL_UP     1u
#define GPIO_MODE_OUT    1u
#define GPIO_MODE_AF     2u
#define GPIO_MODE_ANALOG 3u

/* ---- General-purpose timers TIM2..TIM5 (TIM2, TIM5: 32-bit counters) ----------------- */
#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM4_BASE 0x40000800u
#define TIM5_BASE 0x40000C00u
#define TIM_CR1(b)   REG32((b) + 0x00u)
#define TIM_SMCR(b)  REG32((b) + 0x08u)
#define TIM_DIER(b)  REG32((b) + 0x0Cu)
#define TIM_SR(b)    REG32((b) + 0x10u)
#define TIM_EGR(b)   REG32((b) + 0x14u)
#define TIM_CCMR1(b) REG32((b) + 0x18u)
#define TIM_CCER(b)  REG32((b) + 0x20u)
#define TIM_CNT(b)   REG32((b) + 0x24u)
#define TIM_PSC(b)   REG32((b) + 0x28u)
#define TIM_ARR(b)   REG32((b) + 0x2Cu)
#define TIM_CCR1(b)  REG32((b) + 0x34u)
#define TIM_CR1_CEN  (1u << 0)
#define TIM_CR1_URS  (1u << 2)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_DIER_UIE (1u << 0)
#define TIM_SR_UIF   (1u << 0)
#define TIM_EGR_UG   (1u << 0)
#define TIM_SMCR_SMS_ENCODER3 (3u << 0)            /* count on both TI1 and TI2 edges (x4) */
#define TIM_CCMR1_CC1S_TI1    (1u << 0)
#define TIM_CCMR1_IC1F(f)     ((uint32_t)(f) << 4)
#define TIM_CCMR1_CC2S_TI2    (1u << 8)
#define TIM_CCMR1_IC2F(f)     ((uint32_t)(f) << 12)
#define TIM_CCMR1_OC1PE       (1u << 3)
#define TIM_CCMR1_OC1M_PWM1   (6u << 4)
#define TIM_CCER_CC1E         (1u << 0)

/* ---- USART2, USART3 ------------------------------------------------------------------ */
#define USART2_BASE 0x40004400u
#define USART3_BASE 0x40004800u
#define USART_SR(b)  REG32((b) + 0x00u)
#define USART_DR(b)  REG32((b) + 0x04u)
#define USART_BRR(b) REG32((b) + 0x08u)
#define USART_CR1(b) REG32((b) + 0x0Cu)
#define USART_SR_ORE  (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE  (1u << 7)
#define USART_CR1_RE     (1u << 2)
#define USART_CR1_TE     (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_UE     (1u << 13)
#define USART_CR1_OVER8  (1u << 15)

/* ---- DAC (12-bit, two channels on PA4 and PA5) ---------------------------------------- */
#define DAC_BASE     0x40007400u
#define DAC_CR       REG32(DAC_BASE + 0x00u)
#define DAC_CR_EN1   (1u << 0)
#define DAC_CR_EN2   (1u << 16)
#define DAC_DHR12R1  REG32(DAC_BASE + 0x08u)
#define DAC_DHR12R2  REG32(DAC_BASE + 0x14u)

/* ---- Independent watchdog (LSI clock, about 32 kHz) ------------------------------------ */
#define IWDG_KR   REG32(0x40003000u)
#define IWDG_PR   REG32(0x40003004u)
#define IWDG_RLR  REG32(0x40003008u)
#define IWDG_SR   REG32(0x4000300Cu)
#define IWDG_KEY_UNLOCK 0x5555u
#define IWDG_KEY_RELOAD 0xAAAAu
#define IWDG_KEY_START  0xCCCCu

#endif /* LFJC_STM32F4_REGS_H */
