/* Board build: NUCLEO-F446RE (STM32F446RE) wired to the cart, see README.md for the pins.
 *
 * Clock: HSE in bypass mode from the ST-LINK's 8 MHz MCO, PLL to 168 MHz (M 8, N 336,
 * P 2, Q 7), AHB 168 MHz, APB1 42 MHz (timers 84 MHz), APB2 84 MHz, 5 flash wait states.
 * Every wait on a ready flag is bounded; if one times out the core stays on the 16 MHz
 * HSI, io_init returns 0 and runs are refused.
 *
 * Encoders: TIM2 (cart) and TIM5 (joint cart), 32-bit counters in encoder mode 3 (x4,
 * 4096 counts per revolution of the IP02's 1024-line encoders), input filter N = 8.
 * Output: DAC channel 1 on PA4, 12-bit, code 2048 = 0 V after the bipolar stage; or, with
 * -DLFJC_OUTPUT_PWM, TIM4 channel 1 on PB6 at 20 kHz with the direction on PB7 into an
 * H-bridge. Amplifier enable on PB0 (high = enabled; pulled low at reset).
 * Watchdog: the IWDG on the LSI (about 32 kHz, 17-47 kHz over parts and temperature),
 * prescaler 4, reload 80: 10 ms nominal. */
#include <stddef.h>

#include "io.h"
#include "io_code.h"
#include "lfjc_api.h"
#include "lfjc_board.h"
#include "link.h"
#include "stm32f4_regs.h"

#define HSE_HZ     8000000u
#define SYSCLK_HZ  168000000u
#define APB1_HZ    (SYSCLK_HZ / 4u)
#define TIMCLK_HZ  (2u * APB1_HZ)          /* APB1 timers run at twice a divided APB1 */
#define WAIT_LOOPS 200000u                 /* bounded waits on RCC flags */

#ifdef LFJC_OUTPUT_PWM
#define PWM_HZ 20000u
#define PWM_PERIOD (TIMCLK_HZ / PWM_HZ)    /* 4200 counts */
const int32_t IO_ZERO_CODE = 0;
/* Duty 1 = the bridge supply ([stm32].pwm_supply); the duty is capped at pwm_max_duty. */
const double IO_VOLTS_PER_CODE = LFJC_BOARD_PWM_SUPPLY_V / (double)PWM_PERIOD;
#define IO_REACH_V LFJC_BOARD_PWM_VOLTAGE_LIMIT
#else
const int32_t IO_ZERO_CODE = 2048;
const double IO_VOLTS_PER_CODE = 20.0 / 4096.0;
/* The bipolar stage maps codes 0..4095 to -10..+10 V; with the buffer on, the DAC swings
 * 0.2 V to VDDA - 0.2 V only: +/-[stm32].output_range is what reaches the amplifier. */
#define IO_REACH_V LFJC_BOARD_DAC_VOLTAGE_LIMIT
#endif
/* The largest code magnitude written: the stage's reach (lfjc_board.h: the smaller of
 * [limits].voltage_limit and what the DAC swing or the capped duty gives), rounded down.
 * A command up to the law's limit saturates there; one beyond it, never let through by the
 * supervisor, gives the 0 V code (io_code.h). */
#define IO_TOP_CODE ((double)(int32_t)(IO_REACH_V / IO_VOLTS_PER_CODE_LIT + 1e-9)) /* 1e-9: 9.5 V at 10/4200 V is 3990, not 3989.999... */
#ifdef LFJC_OUTPUT_PWM
#define IO_VOLTS_PER_CODE_LIT (LFJC_BOARD_PWM_SUPPLY_V / (double)PWM_PERIOD)
#else
#define IO_VOLTS_PER_CODE_LIT (20.0 / 4096.0)
#endif
/* a float, so that the board's float supervisor clamps where the double one would */
const double IO_VOLTAGE_LIMIT = (float)(IO_TOP_CODE * IO_VOLTS_PER_CODE_LIT);
static uint32_t core_hz;
#ifdef LFJC_OUTPUT_PWM
static int pwm_negative; /* the direction pin's state */
#endif

static int wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    uint32_t n;
    for (n = 0; n < WAIT_LOOPS; n++)
        if ((*reg & mask) == value)
            return 0;
    return -1;
}

static uint32_t clock_init(void)
{
    /* HSEBYP is writable only while the HSE is off (RM0390 6.3.1): set it, then HSEON */
    RCC_CR |= RCC_CR_HSEBYP;
    RCC_CR |= RCC_CR_HSEON;
    if (wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY) != 0)
        return 0;
    /* Clock security: an HSE that stops later switches the core to the HSI and raises the
     * NMI, which is the fault path (startup.c: 0 V code, amplifier off, fault frame, then
     * the watchdog's reset; after it this function finds no HSE and runs are refused). */
    RCC_CR |= RCC_CR_CSSON;
    RCC_PLLCFGR = RCC_PLLCFGR_PLLM(HSE_HZ / 1000000u) | RCC_PLLCFGR_PLLN(336u) | RCC_PLLCFGR_PLLP(2u) |
                  RCC_PLLCFGR_PLLSRC_HSE | RCC_PLLCFGR_PLLQ(7u) | RCC_PLLCFGR_PLLR(2u);
    RCC_CR |= RCC_CR_PLLON;
    if (wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY) != 0)
        return 0;
    FLASH_ACR = FLASH_ACR_LATENCY(5u) | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    RCC_CFGR = RCC_CFGR_PPRE1_DIV4 | RCC_CFGR_PPRE2_DIV2;
    RCC_CFGR |= RCC_CFGR_SW_PLL;
    if (wait_set(&RCC_CFGR, RCC_CFGR_SWS_MASK, RCC_CFGR_SWS_PLL) != 0)
        return 0;
    return SYSCLK_HZ;
}

/* Pin `pin` of port `base` to mode `mode` (and alternate function `af`). */
static void pin_mode(uint32_t base, unsigned pin, uint32_t mode, uint32_t af)
{
    GPIO_MODER(base) = (GPIO_MODER(base) & ~(3u << (2u * pin))) | (mode << (2u * pin));
    if (mode == GPIO_MODE_AF) {
        if (pin < 8u)
            GPIO_AFRL(base) = (GPIO_AFRL(base) & ~(0xFu << (4u * pin))) | (af << (4u * pin));
        else
            GPIO_AFRH(base) = (GPIO_AFRH(base) & ~(0xFu << (4u * (pin - 8u)))) | (af << (4u * (pin - 8u)));
    }
}

static void pin_write(uint32_t base, unsigned pin, int high)
{
    GPIO_BSRR(base) = high ? (1u << pin) : (1u << (pin + 16u));
}

static void encoder_init(uint32_t tim)
{
    TIM_CR1(tim) = 0;
    TIM_SMCR(tim) = TIM_SMCR_SMS_ENCODER3;
    TIM_CCMR1(tim) = TIM_CCMR1_CC1S_TI1 | TIM_CCMR1_IC1F(3u) | TIM_CCMR1_CC2S_TI2 | TIM_CCMR1_IC2F(3u);
    TIM_CCER(tim) = 0;             /* both inputs non-inverted */
    TIM_ARR(tim) = 0xFFFFFFFFu;    /* 32-bit: counts are two's complement around 0 */
    TIM_CNT(tim) = 0;
    TIM_CR1(tim) = TIM_CR1_CEN;
}

/* OpenOCD's target/stm32f4x.cfg sets DBG_IWDG_STOP and DBG_WWDG_STOP of DBGMCU_APB1_FZ
 * whenever it examines the target (attach, reset), and the register is reset by power-on
 * only: a core halted by the debugger would then freeze the watchdog with the output
 * holding its last code. Cleared at start and at each run's open: a halt resets the board. */
void io_debug_unfreeze_watchdogs(void)
{
    DBGMCU_APB1_FZ &= ~(DBGMCU_APB1_FZ_DBG_IWDG_STOP | DBGMCU_APB1_FZ_DBG_WWDG_STOP);
}

uint32_t io_init(void)
{
    io_debug_unfreeze_watchdogs();
    /* The output pins first, on the reset clock: from reset until here they float (inputs),
     * which the board's pull-downs hold low (README, "Wiring"); now they are driven low. */
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN | RCC_AHB1ENR_GPIOBEN;
    (void)RCC_AHB1ENR;
    pin_write(GPIOB_BASE, 0u, 0);
    pin_mode(GPIOB_BASE, 0u, GPIO_MODE_OUT, 0u);
#ifdef LFJC_OUTPUT_PWM
    pin_write(GPIOB_BASE, 6u, 0);
    pin_mode(GPIOB_BASE, 6u, GPIO_MODE_OUT, 0u);
    pin_write(GPIOB_BASE, 7u, 0);
    pin_mode(GPIOB_BASE, 7u, GPIO_MODE_OUT, 0u);
#endif
    core_hz = clock_init();
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM3EN | RCC_APB1ENR_TIM4EN | RCC_APB1ENR_TIM5EN |
                   RCC_APB1ENR_USART2EN | RCC_APB1ENR_DACEN;
    (void)RCC_APB1ENR;             /* a read back orders the enable before the first access */

    /* Amplifier disabled and output pins low (above), then the 0 V output, then the rest. */
#ifdef LFJC_OUTPUT_PWM
    TIM_PSC(TIM4_BASE) = 0;
    TIM_ARR(TIM4_BASE) = PWM_PERIOD - 1u;
    TIM_CCR1(TIM4_BASE) = 0;
    TIM_CCMR1(TIM4_BASE) = TIM_CCMR1_OC1M_PWM1 | TIM_CCMR1_OC1PE;
    TIM_CCER(TIM4_BASE) = TIM_CCER_CC1E;
    TIM_EGR(TIM4_BASE) = TIM_EGR_UG;
    TIM_CR1(TIM4_BASE) = TIM_CR1_ARPE | TIM_CR1_CEN;
    /* The pin goes to the timer only once the timer drives duty 0 (low). */
    pin_mode(GPIOB_BASE, 6u, GPIO_MODE_AF, 2u);            /* TIM4_CH1 */
#else
    pin_mode(GPIOA_BASE, 4u, GPIO_MODE_ANALOG, 0u);         /* DAC_OUT1 */
    /* The 0 V code first: with no trigger (TEN1 = 0) DHR goes to DOR one APB1 cycle after
     * the write, so the channel, once enabled, drives 0 V from its first cycle (DOR resets
     * to 0, the -10 V code). */
    DAC_DHR12R1 = (uint32_t)IO_ZERO_CODE;
    (void)DAC_DHR12R1;                                      /* the write done before the enable */
    DAC_CR = DAC_CR_EN1;                                    /* output buffer on, no trigger */
#endif

    pin_mode(GPIOA_BASE, 15u, GPIO_MODE_AF, 1u);            /* TIM2_CH1: cart A */
    pin_mode(GPIOB_BASE, 3u, GPIO_MODE_AF, 1u);             /* TIM2_CH2: cart B */
    pin_mode(GPIOA_BASE, 0u, GPIO_MODE_AF, 2u);             /* TIM5_CH1: joint cart A */
    pin_mode(GPIOA_BASE, 1u, GPIO_MODE_AF, 2u);             /* TIM5_CH2: joint cart B */
    encoder_init(TIM2_BASE);
    encoder_init(TIM5_BASE);

    /* E-stop: PB5 an input with its pull-up (a normally-closed switch to ground holds it low) */
    GPIO_PUPDR(GPIOB_BASE) = (GPIO_PUPDR(GPIOB_BASE) & ~(3u << (2u * 5u))) | (GPIO_PULL_UP << (2u * 5u));
    pin_mode(GPIOB_BASE, 5u, GPIO_MODE_IN, 0u);
    pin_mode(GPIOA_BASE, 2u, GPIO_MODE_AF, 7u);             /* USART2_TX */
    pin_mode(GPIOA_BASE, 3u, GPIO_MODE_AF, 7u);             /* USART2_RX */

    /* Cycle counter for the timing report. */
    DEMCR |= DEMCR_TRCENA;
    DWT_CYCCNT = 0;
    DWT_CTRL |= 1u;
    return core_hz;
}

uint32_t io_apb1_hz(void) { return core_hz != 0 ? APB1_HZ : 16000000u; }

int io_loop_timer_setup(uint32_t rate_hz)
{
    const uint32_t tick_hz = 1000000u;   /* 1 MHz counter */
    if (core_hz == 0 || rate_hz == 0 || tick_hz % rate_hz != 0 || tick_hz / rate_hz > 65536u)
        return -1;
    TIM_CR1(TIM3_BASE) = 0;
    TIM_PSC(TIM3_BASE) = TIMCLK_HZ / tick_hz - 1u;
    TIM_ARR(TIM3_BASE) = tick_hz / rate_hz - 1u;
    TIM_EGR(TIM3_BASE) = TIM_EGR_UG;     /* load PSC and ARR */
    TIM_SR(TIM3_BASE) = 0;
    TIM_DIER(TIM3_BASE) = TIM_DIER_UIE;
    TIM_CR1(TIM3_BASE) = TIM_CR1_ARPE | TIM_CR1_URS | TIM_CR1_CEN;
    return 0;
}

uint32_t io_stamp(void) { return DWT_CYCCNT; }
uint32_t io_stamp_hz(void) { return core_hz; }

/* io_code.h: saturated at +-IO_TOP_CODE; NaN, +-inf and anything beyond the law's limit: 0 V. */
int32_t io_volts_to_code(double volts)
{
#ifdef LFJC_OUTPUT_PWM
    return io_code_of(volts, IO_VOLTS_PER_CODE, -IO_TOP_CODE, IO_TOP_CODE, LFJC_VOLTAGE_LIMIT, IO_ZERO_CODE);
#else
    return io_code_of(volts, IO_VOLTS_PER_CODE, -IO_TOP_CODE, IO_TOP_CODE, LFJC_VOLTAGE_LIMIT, IO_ZERO_CODE);
#endif
}

double io_code_to_volts(int32_t code) { return (double)(code - IO_ZERO_CODE) * IO_VOLTS_PER_CODE; }

int io_run_open(void)
{
    io_debug_unfreeze_watchdogs();   /* a debugger attached since reset set them again */
    TIM_CNT(TIM2_BASE) = 0;
    TIM_CNT(TIM5_BASE) = 0;
    return 0;
}

int io_run_ready(void) { return 1; }

int io_read_encoders(int32_t counts[2], int *nan_tap)
{
    counts[0] = (int32_t)TIM_CNT(TIM2_BASE);
    counts[1] = (int32_t)TIM_CNT(TIM5_BASE);
    *nan_tap = 0;
    return 0;
}

void io_write_code(int32_t code, int final)
{
    (void)final;
#ifdef LFJC_OUTPUT_PWM
    /* The duty register is preloaded (it takes effect at the next period) and the direction
     * pin at once: on a change of direction the duty goes to 0 now (UG loads it), then the
     * pin turns, then the new duty follows at the next period. The bridge never drives the
     * old duty the new way. */
    const int neg = code < 0;
    if (neg != pwm_negative) {
        TIM_CCR1(TIM4_BASE) = 0;
        TIM_EGR(TIM4_BASE) = TIM_EGR_UG;
        pin_write(GPIOB_BASE, 7u, neg);
        pwm_negative = neg;
    }
    TIM_CCR1(TIM4_BASE) = (uint32_t)(neg ? -code : code);
#else
    DAC_DHR12R1 = (uint32_t)code;
#endif
}

void io_safe_output(void)
{
#ifdef LFJC_OUTPUT_PWM
    TIM_CCR1(TIM4_BASE) = 0;
    TIM_EGR(TIM4_BASE) = TIM_EGR_UG;   /* 0 duty now, not at the end of the period */
#else
    DAC_DHR12R1 = (uint32_t)IO_ZERO_CODE;
#endif
    pin_write(GPIOB_BASE, 0u, 0);
}

void io_amp_enable(int on) { pin_write(GPIOB_BASE, 0u, on); }

int io_estop_tripped(void *ctx)
{
    (void)ctx;
    return (int)((GPIO_IDR(GPIOB_BASE) >> 5) & 1u);
}

uint32_t io_reset_flags(void)
{
    uint32_t flags = RCC_CSR & 0xFF000000u;
    RCC_CSR |= RCC_CSR_RMVF;
    return flags & ~RCC_CSR_RMVF;
}

uint32_t io_worst_wait(void) { return 0; }
void io_reset_stats(void) {}
int io_poll(void) { return 1; }
int io_can_sleep(void) { return 1; }

void io_watchdog_start(void)
{
    /* Not when the clock failed: no run can start (fw.c refuses 'start'), the output holds
     * the 0 V code with the amplifier off, and nothing would reload it (the loop timer is
     * not set up): the board would reset every 10 ms and never answer the host. It stays up
     * on the HSI instead and reports the failure (hello frame: cpu_hz 0). */
    if (core_hz == 0)
        return;
    RCC_CSR |= RCC_CSR_LSION;
    IWDG_KR = IWDG_KEY_START;            /* starts the LSI too */
    IWDG_KR = IWDG_KEY_UNLOCK;
    IWDG_PR = 0u;                        /* /4: 8 kHz at 32 kHz */
    IWDG_RLR = 80u;                      /* 10 ms */
    (void)wait_set(&IWDG_SR, 3u, 0u);    /* PVU, RVU cleared: values taken */
    IWDG_KR = IWDG_KEY_RELOAD;
}

void io_watchdog_reload(void) { IWDG_KR = IWDG_KEY_RELOAD; }
