/* Emulation build (QEMU 7.2 netduinoplus2): the encoders and the output are frames on
 * USART3 to the host-side virtual cart (lfjc/hardware/board.py), everything else as on the board.
 *
 * QEMU's TIM2-TIM5 model counts virtual nanoseconds (its clock is 1 GHz) and raises the
 * update interrupt every ARR ns when neither PSC, CNT nor EGR is ever written (a write to
 * one of them shifts the model's period by the time of the write). The model re-arms each
 * period from the moment its callback runs, so its events are not on a fixed grid and the
 * delay from an update event to the handler cannot be measured here. TIM5 is left free
 * running as the time stamp: CNT = virtual ns since reset. With `-icount shift=N` each
 * instruction advances virtual time by exactly 2^N ns, so stamp differences count
 * instructions. RCC, GPIO, DAC and IWDG are not modelled and are not touched. */
#include <stddef.h>

#include "io.h"
#include "io_code.h"
#include "link.h"
#include "stm32f4_regs.h"

#define QEMU_TIMER_HZ 1000000000u  /* the model's timer clock */
#define QEMU_SYSCLK_HZ 168000000u  /* netduinoplus2's core clock */

const int32_t IO_ZERO_CODE = 2048;
const double IO_VOLTS_PER_CODE = 20.0 / 4096.0;
const double IO_VOLTAGE_LIMIT = 10.0;   /* the virtual cart takes the volts of io_volts_to_code's range */

static uint32_t t_write, worst_wait;   /* output frame sent; longest wait for the answer */

/* Cart link state (main loop and timer interrupt; the interrupt only reads `ready`). */
static volatile int awaiting;       /* a frame is due from the cart */
static volatile int ready;          /* rx_counts hold the frame of sample `expect` */
static volatile int bad;            /* a frame failed its checksum or sequence */
static volatile uint8_t expect;     /* seq of the next frame */
static volatile int32_t rx_counts[2];
static volatile int rx_nan;
static volatile int rx_estop;   /* the virtual cart reports its E-stop input open */
static uint8_t rx_buf[sizeof(struct cart_in)];
static unsigned rx_len;

uint32_t io_init(void)
{
    /* TIM5: free-running virtual-time stamp (never write PSC/CNT/EGR, see above). */
    TIM_ARR(TIM5_BASE) = 0xFFFFFFFFu;
    TIM_CR1(TIM5_BASE) = TIM_CR1_CEN;
    USART_CR1(USART3_BASE) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE;
    return QEMU_SYSCLK_HZ;
}

uint32_t io_apb1_hz(void) { return QEMU_SYSCLK_HZ / 4u; }

int io_loop_timer_setup(uint32_t rate_hz)
{
    if (rate_hz == 0 || QEMU_TIMER_HZ % rate_hz != 0)
        return -1;
    TIM_ARR(TIM3_BASE) = QEMU_TIMER_HZ / rate_hz;  /* the model arms its period here */
    TIM_DIER(TIM3_BASE) = TIM_DIER_UIE;
    TIM_CR1(TIM3_BASE) = TIM_CR1_CEN;
    return 0;
}

uint32_t io_stamp(void) { return TIM_CNT(TIM5_BASE); }
uint32_t io_stamp_hz(void) { return QEMU_TIMER_HZ; }

/* As the board's DAC image (io_board.c): saturated within +-10 V, anything else 0 V. */
int32_t io_volts_to_code(double volts)
{
    return io_code_of(volts, IO_VOLTS_PER_CODE, -2048.0, 2047.0, 10.0, IO_ZERO_CODE);
}

double io_code_to_volts(int32_t code) { return (double)(code - IO_ZERO_CODE) * IO_VOLTS_PER_CODE; }

static void put3(uint8_t b)
{
    while (!(USART_SR(USART3_BASE) & USART_SR_TXE)) {
    }
    USART_DR(USART3_BASE) = b;
}

static void send_out(uint8_t seq, int32_t code, uint8_t flags)
{
    uint8_t f[sizeof(struct cart_out)];
    unsigned i, s = 0;
    f[0] = CART_OUT_SYNC;
    f[1] = seq;
    f[2] = (uint8_t)((uint32_t)code & 0xFFu);
    f[3] = (uint8_t)(((uint32_t)code >> 8) & 0xFFu);
    f[4] = flags;
    for (i = 0; i < 5; i++)
        s += f[i];
    f[5] = (uint8_t)s;
    for (i = 0; i < sizeof f; i++)
        put3(f[i]);
}

static uint8_t out_seq;  /* seq of the next output write (= k & 0xFF) */

int io_run_open(void)
{
    while (USART_SR(USART3_BASE) & USART_SR_RXNE)   /* a late answer of an earlier run */
        (void)USART_DR(USART3_BASE);
    rx_len = 0;
    ready = bad = 0;
    expect = 0;
    out_seq = 0;
    awaiting = 1;
    t_write = TIM_CNT(TIM5_BASE);
    send_out(0xFFu, IO_ZERO_CODE, CART_OUT_OPEN);
    return 1;
}

int io_run_ready(void) { return ready; }

int io_read_encoders(int32_t counts[2], int *nan_tap)
{
    if (bad)
        return (int)LINK_DETAIL_CART_BAD;
    if (!ready)
        return (int)LINK_DETAIL_CART_LATE;
    counts[0] = rx_counts[0];
    counts[1] = rx_counts[1];
    *nan_tap = rx_nan;
    ready = 0;
    expect = (uint8_t)(expect + 1u);
    return 0;
}

void io_write_code(int32_t code, int final)
{
    if (final) {
        send_out(out_seq, code, CART_OUT_FINAL);
        awaiting = 0;
        return;
    }
    awaiting = 1;
    t_write = TIM_CNT(TIM5_BASE);
    send_out(out_seq, code, 0);
    out_seq = (uint8_t)(out_seq + 1u);
}

void io_safe_output(void)
{
    send_out(out_seq, IO_ZERO_CODE, CART_OUT_FAULT);
}

void io_amp_enable(int on) { (void)on; }

static int32_t le32(const uint8_t *p)
{
    return (int32_t)((uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24));
}

/* While a frame is due, the main loop waits here writing padding bytes (0x00, which the
 * cart skips) to USART3, one WFE between two. The cart link is a pair of host FIFOs whose
 * capacity the cart sets to one page: while the cart does not read (it is computing, or
 * the host does not schedule it), the padding fills the FIFO within 4096 writes and the
 * next write blocks QEMU's CPU thread, so virtual time stops until the cart reads again.
 * The wait costs at most about 4096 x 7 guest instructions however slow the host is. WFE
 * is QEMU's yield to its CPU loop, which lets its I/O thread deliver the cart's answer.
 * (On silicon this loop does not exist: the encoders are read directly.) */
uint32_t io_reset_flags(void) { return 0; }   /* QEMU's netduinoplus2 models no RCC */
int io_estop_tripped(void *ctx) { (void)ctx; return rx_estop; }
uint32_t io_worst_wait(void) { return worst_wait; }
void io_reset_stats(void) { worst_wait = 0; }

int io_poll(void)
{
    while (awaiting && !(USART_SR(USART3_BASE) & USART_SR_RXNE)) {
        USART_DR(USART3_BASE) = 0u;
        __asm__ volatile("wfe");
    }
    while (USART_SR(USART3_BASE) & USART_SR_RXNE) {
        uint8_t b = (uint8_t)USART_DR(USART3_BASE);
        if (rx_len == 0 && b != CART_IN_SYNC)
            continue;   /* resynchronise on the sync byte */
        rx_buf[rx_len++] = b;
        if (rx_len == sizeof rx_buf) {
            unsigned i, s = 0;
            rx_len = 0;
            for (i = 0; i < sizeof rx_buf - 1; i++)
                s += rx_buf[i];
            if ((uint8_t)s != rx_buf[sizeof rx_buf - 1] || rx_buf[1] != expect || ready) {
                bad = 1;
            } else {
                rx_counts[0] = le32(&rx_buf[2]);
                rx_counts[1] = le32(&rx_buf[6]);
                rx_nan = (rx_buf[10] & CART_IN_NAN) != 0;
                rx_estop = (rx_buf[10] & CART_IN_ESTOP) != 0;
                ready = 1;
                if (TIM_CNT(TIM5_BASE) - t_write > worst_wait)
                    worst_wait = TIM_CNT(TIM5_BASE) - t_write;
            }
            awaiting = 0;
        }
    }
    return !awaiting;
}

int io_can_sleep(void) { return !awaiting; }

void io_debug_unfreeze_watchdogs(void) {}
void io_watchdog_start(void) {}
void io_watchdog_reload(void) {}
