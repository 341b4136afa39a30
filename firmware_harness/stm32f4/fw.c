/* The STM32F4 image: the generated control law in the TIM3 update interrupt at
 * LFJC_SAMPLE_RATE, with the host harness's supervisor (src/supervisor.c), reference
 * (src/refsig.c over the generated lfjc_reference), controller table (src/controllers.c) and its log row
 * (t,r,x_c,x_jc,v_c,v_jc,u,diag... as in src/loop.c and src/runlog.c), streamed over USART2.
 *
 * The laws: those of src/controller_list.h, through the table of src/controllers.c. The
 * hello frame reports the laws this image runs (every law of the table that
 * ctrl_offered() accepts), the diagnostic row is sized for the largest of the list, and
 * the 'ctrl' command takes exactly the laws the hello frame reports: a name the table
 * does not have, or (runtime-gain image) a row without its _p entry points and default
 * gains, is refused and no law is chosen in its place; 'start' is refused until a law is
 * chosen.
 *
 * One sample, in the interrupt (sampling convention of docs/generated-c-api.md):
 *   read encoders -> metres -> lfjc_vfilter_step -> supervisor -> lfjc_<ctrl>_step ->
 *   clamp -> output code -> watchdog reload -> log row into the transmit buffer ->
 *   reference of the next sample.
 * At k = 0 the filter starts with lfjc_vfilter_init(pos_0) and the controller with
 * lfjc_<ctrl>_init(y_0, r_0) with zero velocities, as in src/loop.c. Every stop (run
 * complete, a supervisor cause, the stop command, a silent host, a late cart frame in
 * emulation) is taken in the interrupt and writes the 0 V code there; the main loop then
 * sends the end frame.
 *
 * "Missed" interrupt: a timer interrupt of an active run at which the previous sample's
 * exchange was not complete: the cart's frame for this sample had not arrived (emulation;
 * the run stops, daq_read_error), or the previous interrupt had not finished before this
 * update event (the update flag was set again before the handler returned). */
#ifdef __ARM_FEATURE_SIMD32
#include <arm_acle.h>
#endif
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "controllers.h"
#include "io.h"
#include "lfjc_api.h"
#include "lfjc_board.h"
#include "lfjc_vfilter.h"
#include "link.h"
#include "link_parse.h"
#include "refsig.h"
#include "rx_ring.h"
#include "sample.h"
#include "stm32f4_regs.h"
#include "supervisor.h"
#include "usart_brr.h"

#ifndef LFJC_LINK_BAUD
#define LFJC_LINK_BAUD 2000000u
#endif

#define NDIAG_MAX CTRL_NDIAG_LARGEST   /* the largest ndiag of src/controller_list.h */
/* The board's row: k, then r, y_x_c, y_x_jc, y_v_c, y_v_jc, u (the measured columns of the log
 * schema, generated_c/lfjc_log_schema.h) and the diagnostics; lfjc.hardware.board writes it as the log. */
#define ROW_FIXED 7
#define ROW_FLOATS (ROW_FIXED - 1 + NDIAG_MAX)   /* t travels as k */
#define ROW_BYTES (4u + 4u * ROW_FLOATS)
typedef char row_fits[(ROW_BYTES <= LINK_MAX_PAYLOAD) ? 1 : -1];
/* The hello frame's law list ("agdi,gdi,lqi,lqr", NUL-padded) has room for every law. */
typedef char names_fit[(sizeof CTRL_NAMES_COMMA - 1u <= sizeof(((struct link_hello *)0)->controllers)) ? 1 : -1];

/* The host link's receive interrupt preempts the loop: at 2 Mbaud a byte arrives every 5 us
 * and USART2 holds one (the next one overruns it), while the control interrupt takes up to
 * about 90 us. Its handler only moves the byte into the ring (a few dozen cycles a byte), so the
 * loop's jitter it adds is bounded by what the host sends: commands and a heartbeat. */
#define PRIO_USART2 0u
#define PRIO_TIM3 1u     /* the loop preempts everything else but faults */

/* A run ends (watchdog_expired, LINK_DETAIL_HOST_SILENT) when no byte has come from the
 * host for this long: a host that died or hung does not leave the law running. The host
 * sends an empty line every 50 ms at most during a run; 'host_timeout MS' sets it. */
#ifndef LFJC_HOST_TIMEOUT_MS
#define LFJC_HOST_TIMEOUT_MS 250u
#endif
#define HOST_TIMEOUT_MIN_MS 20u
#define HOST_TIMEOUT_MAX_MS 10000u
typedef char host_timeout_in_range[
    (LFJC_HOST_TIMEOUT_MS >= HOST_TIMEOUT_MIN_MS && LFJC_HOST_TIMEOUT_MS <= HOST_TIMEOUT_MAX_MS) ? 1 : -1];

/* The rig checks of the shared supervisor (src/supervisor.c sup_extras), on in every run: the
 * host harness turns them on from a --rig profile, whose values come from the config's
 * [rig] section; the board has no profile file, so they are build constants from the same
 * section, generated into lfjc_board.h by `lfjc codegen` (-D to override them; 0 turns the
 * RMS limit or the braking zone off). The hello frame reports them. The E-stop input
 * (LFJC_SUP_ESTOP, on by default: io_estop_tripped, PB5 pulled up, open = stop) stops a
 * run as `estop`; a board without a switch needs PB5 tied to ground to run, or -DLFJC_SUP_ESTOP=0. */
#ifndef LFJC_SUP_BRAKING_ZONE
#define LFJC_SUP_BRAKING_ZONE LFJC_BOARD_BRAKING_ZONE
#endif
#ifndef LFJC_SUP_BRAKING_MARGIN
#define LFJC_SUP_BRAKING_MARGIN LFJC_BOARD_BRAKING_MARGIN
#endif
#ifndef LFJC_SUP_RMS_LIMIT_V
#define LFJC_SUP_RMS_LIMIT_V LFJC_BOARD_RMS_LIMIT_V
#endif
#ifndef LFJC_SUP_RMS_WINDOW_S
#define LFJC_SUP_RMS_WINDOW_S LFJC_BOARD_RMS_WINDOW_S
#endif
#ifndef LFJC_SUP_ESTOP
#define LFJC_SUP_ESTOP 1
#endif
static const sup_extras rig_checks = {LFJC_SUP_BRAKING_ZONE, LFJC_SUP_BRAKING_MARGIN, LFJC_SUP_RMS_LIMIT_V,
                                      LFJC_SUP_RMS_WINDOW_S, LFJC_SUP_ESTOP ? io_estop_tripped : NULL, NULL};

/* ---- runtime gains (build option LFJC_RUNTIME_GAINS) ---------------------------------- */
#ifdef LFJC_RUNTIME_GAINS
/* The gains of the chosen law (run.ctrl): its defaults when it is chosen, then the 'gain'
 * command's values; n_gains = run.ctrl->np (0 while no law is chosen). */
static lfjc_real gains[CTRL_NP_LARGEST];
static int n_gains;
#endif

static volatile uint32_t heartbeat;     /* main loop progress, checked by the interrupt */

/* ---- transmit ring (frames to the host), filled by the interrupt and the main loop ----- */
#define TX_SIZE 8192u    /* power of two */
static uint8_t tx_ring[TX_SIZE];
static volatile uint32_t tx_head, tx_tail;

static uint32_t tx_put_byte(uint32_t head, uint8_t b)
{
    tx_ring[head] = b;
    return (head + 1u) & (TX_SIZE - 1u);
}

/* The check bytes are Fletcher-16 over type, length and payload (link.h): s1 = the sum of
 * the bytes mod 255, s2 = the sum of the running s1 mod 255. tx_copy_sum copies n bytes and
 * continues the two sums over them without reducing them; tx_frame reduces them mod 255 after
 * at most TX_SUM_BLOCK bytes (the same residues: mod 255 commutes with the additions). s1
 * starts below 3 * 255 and s2 below 6 * 255, so in between they stay below
 * 765 + 255 * TX_SUM_BLOCK and (765 + 255 * TX_SUM_BLOCK) * (TX_SUM_BLOCK + 2) < 2^31. */
#define TX_SUM_BLOCK 512u
typedef char tx_sums_fit[((765u + 255u * TX_SUM_BLOCK) * (TX_SUM_BLOCK + 2u) < 0x7FFFFFFFu) ? 1 : -1];

#ifdef __ARM_FEATURE_SIMD32
/* Four bytes b0..b3 (the little-endian word w): s2 += 4 s1 + 4 b0 + 3 b1 + 2 b2 + b3 (two
 * dual 16-bit multiply-accumulates, over the even and the odd bytes), s1 += b0 + b1 + b2 + b3
 * (sum of absolute differences with 0). */
static inline uint32_t tx_odd_bytes(uint32_t w)   /* b1 | b3 << 16 */
{
    uint32_t o;
    __asm__("uxtb16 %0, %1, ror #8" : "=r"(o) : "r"(w));
    return o;
}
#define TX_SUM_WORD(w, s1, s2)                                                                  \
    do {                                                                                        \
        (s2) += 4u * (s1);                                                                      \
        (s2) = (uint32_t)__smlad((int32_t)__uxtb16(w), 0x00020004, (int32_t)(s2));              \
        (s2) = (uint32_t)__smlad((int32_t)tx_odd_bytes(w), 0x00010003, (int32_t)(s2));          \
        (s1) = __usada8((w), 0u, (s1));                                                         \
    } while (0)
#endif

static void tx_copy_sum(uint8_t *dst, const uint8_t *src, uint32_t n, uint32_t *s1_io, uint32_t *s2_io)
{
    uint32_t s1 = *s1_io, s2 = *s2_io, i = 0;
#ifdef __ARM_FEATURE_SIMD32
    for (; i + 8u <= n; i += 8u) {
        uint32_t w0, w1;
        memcpy(&w0, src + i, sizeof w0);
        memcpy(&w1, src + i + 4u, sizeof w1);
        memcpy(dst + i, &w0, sizeof w0);
        memcpy(dst + i + 4u, &w1, sizeof w1);
        TX_SUM_WORD(w0, s1, s2);
        TX_SUM_WORD(w1, s1, s2);
    }
#endif
    for (; i < n; i++) {
        dst[i] = src[i];
        s1 += src[i];
        s2 += s1;
    }
    *s1_io = s1;
    *s2_io = s2;
}

/* Caller excludes the other writer (the main loop masks the timer interrupt). */
static int tx_frame(uint8_t type, const void *payload, uint32_t len)
{
    const uint8_t *p = payload;
    uint32_t head = tx_head, i;
    uint32_t s1, s2;
    if (TX_SIZE - 1u - ((head - tx_tail) & (TX_SIZE - 1u)) < len + 7u)
        return -1;
    head = tx_put_byte(head, LINK_SYNC0);
    head = tx_put_byte(head, LINK_SYNC1);
    head = tx_put_byte(head, type);
    head = tx_put_byte(head, (uint8_t)(len & 0xFFu));
    head = tx_put_byte(head, (uint8_t)(len >> 8));
    s1 = type;
    s2 = s1;
    s1 += len & 0xFFu;
    s2 += s1;
    s1 += len >> 8;
    s2 += s1;
    for (i = 0; i < len;) {
        /* up to the end of the ring, at most a block */
        uint32_t n = len - i < TX_SIZE - head ? len - i : TX_SIZE - head;
        if (n > TX_SUM_BLOCK)
            n = TX_SUM_BLOCK;
        tx_copy_sum(&tx_ring[head], p + i, n, &s1, &s2);
        s1 %= 255u;
        s2 %= 255u;
        head = (head + n) & (TX_SIZE - 1u);
        i += n;
    }
    s1 %= 255u;   /* a frame without payload */
    s2 %= 255u;
    head = tx_put_byte(head, (uint8_t)s1);
    head = tx_put_byte(head, (uint8_t)s2);
    __asm__ volatile("dmb" ::: "memory");
    tx_head = head;
    return 0;
}

/* Holds the timer interrupt off (BASEPRI at its priority) while the main loop writes what
 * the interrupt also writes; the host link's receive interrupt, above it, keeps running, so
 * no byte is lost to an overrun while a frame is built. */
static void mask_loop(int on)
{
    const uint32_t basepri = on ? (uint32_t)(PRIO_TIM3 << 4) : 0u;
    __asm__ volatile("msr basepri, %0" ::"r"(basepri) : "memory");
}

static int tx_frame_main(uint8_t type, const void *payload, uint32_t len)
{
    int rc;
    mask_loop(1);
    rc = tx_frame(type, payload, len);
    mask_loop(0);
    return rc;
}

static void tx_text(uint8_t type, const char *text)
{
    tx_frame_main(type, text, (uint32_t)strlen(text));
}

static void tx_drain(void)
{
    while (tx_tail != tx_head && (USART_SR(USART2_BASE) & USART_SR_TXE)) {
        USART_DR(USART2_BASE) = tx_ring[tx_tail];
        tx_tail = (tx_tail + 1u) & (TX_SIZE - 1u);
    }
}

/* ---- receive ring (command bytes), filled by the USART2 interrupt --------------------- */
static rx_ring rx;
static volatile uint32_t rx_bytes;      /* every byte received (the host's liveness) */

void usart2_irq(void)
{
    while (USART_SR(USART2_BASE) & (USART_SR_RXNE | USART_SR_ORE)) {
        const uint8_t b = (uint8_t)USART_DR(USART2_BASE);   /* also clears ORE */
        rx_bytes++;
        rx_ring_put(&rx, b);
    }
}

/* ---- the run ------------------------------------------------------------------------- */
enum { RUN_IDLE, RUN_ARMED, RUN_ACTIVE, RUN_ENDED };

static struct {
    volatile int state;
    volatile int stop_request;
    const ctrl_adapter *ctrl;   /* the chosen law (NULL until a 'ctrl' command is accepted) */
    ref_config ref;
    ref_prepared ref_p;         /* ref as ref_sample_prepared takes it (at 'start') */
    const char *ref_name;
    long n_steps;
    long k;
    supervisor sup;
    sample_ctx sc;
    lfjc_real z[LFJC_VFILTER_NZ];
    lfjc_ref r_next;
    struct link_end end;
    uint32_t rx_seen;           /* rx_bytes at the last sample that saw a new byte */
    long quiet;                 /* samples since then */
    long last_rx_step;          /* that sample */
    uint32_t runs_ended;
    uint32_t missed_in_a_row;   /* interrupts in a row that overran their period */
} run;

/* The overrun policy of the host harness (src/cli.h: FW_DEFAULT_MAX_CONSECUTIVE_OVERRUNS,
 * FW_DEFAULT_MAX_OVERRUNS): a run whose interrupt overran its period this many times in a
 * row, or this many times in all, ends as `overrun` at the 0 V code. */
#ifndef LFJC_MAX_MISSED_IN_A_ROW
#define LFJC_MAX_MISSED_IN_A_ROW 10u
#endif
#ifndef LFJC_MAX_MISSED
#define LFJC_MAX_MISSED 1000u
#endif

static uint32_t host_timeout_ms = LFJC_HOST_TIMEOUT_MS;
static struct link_end last_end;        /* the end frame of the last run that ended */
static volatile int32_t out_code;       /* the output code written last */

static uint32_t cpu_hz;
static uint32_t reset_flags;   /* RCC_CSR's reset flags at start (hello frame) */
uint32_t fw_stack_size(void);  /* startup.c: the stack's size and high-water mark */
uint32_t fw_stack_used(void);
static uint32_t heartbeat_seen, heartbeat_age;

static void end_run(fw_cause cause, long stop_step, uint32_t detail)
{
    /* The stop's 0 V: the last write of the run, in the interrupt (retried: a DAC write
     * cannot fail, the cart frame is written twice only in this one place). */
    io_write_code(IO_ZERO_CODE, 1);
    io_amp_enable(0);
    out_code = IO_ZERO_CODE;
    run.end.last_code = IO_ZERO_CODE;
    run.end.last_voltage = 0.0f;
    run.end.cause = (uint32_t)cause;
    run.end.exit_code = fw_cause_exit_code(cause);
    run.end.stop_step = (int32_t)stop_step;
    run.end.detail = detail;
    run.runs_ended++;
    run.state = RUN_ENDED;
}

/* The row frame's payload. The law writes its diagnostics straight into it (lfjc_real is
 * float: the single-precision generated code). */
typedef union {
    uint8_t b[ROW_BYTES];
    struct {
        uint32_t k;
        float v[ROW_FLOATS];
    } s;
} row_frame;
typedef char row_diag_is_float[(sizeof(lfjc_real) == sizeof(float)) ? 1 : -1];
#define ROW_DIAG(row) ((lfjc_real *)&(row)->s.v[6])

/* The row of sample k into the transmit ring: row->s.v[6..] holds the law's ndiag
 * diagnostics if have_diag, else they are sent as NaN. */
static void push_row(row_frame *row, long k, const lfjc_ref *r, const lfjc_meas *y, sup_real u, int have_diag,
                     int ndiag)
{
    int j;
    row->s.k = (uint32_t)k;
    row->s.v[0] = r->r;
    row->s.v[1] = y->x_c;
    row->s.v[2] = y->x_jc;
    row->s.v[3] = y->v_c;
    row->s.v[4] = y->v_jc;
    row->s.v[5] = (float)u;   /* u is a clamped lfjc_real: a float */
    if (!have_diag)
        for (j = 0; j < ndiag; j++)
            row->s.v[6 + j] = NAN;
    if (tx_frame(LINK_ROW, row->b, 4u + 4u * (uint32_t)(6 + ndiag)) == 0)
        run.end.steps++;
    else
        run.end.rows_dropped++;
}

/* Whether this image runs the law c: a row of the table whose diagnostics fit the row and,
 * in the runtime-gain image, with its _p entry points and default gains. The hello frame
 * reports exactly these laws and 'ctrl' takes exactly these: a row without its runtime
 * gains is refused, never run with another law's gains. */
static int ctrl_offered(const ctrl_adapter *c)
{
    if (c == NULL || c->name == NULL || c->init == NULL || c->step == NULL || c->ndiag < 0 ||
        c->ndiag > NDIAG_MAX)
        return 0;
#ifdef LFJC_RUNTIME_GAINS
    if (c->init_p == NULL || c->step_p == NULL || c->p_default == NULL || c->np <= 0 || c->np > CTRL_NP_LARGEST)
        return 0;
#endif
    return 1;
}

/* Choose c (ctrl_offered, no run active): the run's law and, runtime-gain image, its gains. */
static void ctrl_choose(const ctrl_adapter *c)
{
    run.ctrl = c;
#ifdef LFJC_RUNTIME_GAINS
    n_gains = c->np;
    memcpy(gains, c->p_default, (size_t)n_gains * sizeof gains[0]);
#endif
}

/* Encoder counts to metres: (lfjc_real)((double)c * LFJC_ENCODER_M_PER_COUNT). The generated
 * single-precision constant is a float, so for |c| <= 2^24 (385 m) the double product of
 * two 24-bit values is exact and its one rounding to float is the float product's. */
static lfjc_real counts_to_m(int32_t c)
{
    if (sizeof(lfjc_real) == sizeof(float) &&
        (double)(float)LFJC_ENCODER_M_PER_COUNT == (double)LFJC_ENCODER_M_PER_COUNT && c >= -(1L << 24) &&
        c <= (1L << 24))
        return (lfjc_real)c * (lfjc_real)LFJC_ENCODER_M_PER_COUNT;
    return (lfjc_real)((double)c * LFJC_ENCODER_M_PER_COUNT);
}

static void sample(uint32_t t_entry)
{
    const long k = run.k;
    const int ndiag = run.ctrl->ndiag;
    row_frame row;
    lfjc_real pos[2];
    sup_real u = 0;
    int32_t counts[2];
    int nan_tap = 0;
    uint32_t detail;
    fw_cause cause;
    lfjc_meas y;
    lfjc_ref r = run.r_next;

    if (run.stop_request) {
        end_run(FW_SIGINT, k, LINK_DETAIL_NONE);
        return;
    }
    if (rx_bytes != run.rx_seen) {
        run.rx_seen = rx_bytes;
        run.quiet = 0;
        run.last_rx_step = k;
    } else if (++run.quiet * 1000L >= (long)host_timeout_ms * (long)(LFJC_SAMPLE_RATE + 0.5f)) {
        end_run(FW_WATCHDOG_EXPIRED, k, LINK_DETAIL_HOST_SILENT);   /* the host is gone */
        return;
    }
    detail = (uint32_t)io_read_encoders(counts, &nan_tap);
    if (detail != 0) {
        if (detail == LINK_DETAIL_CART_LATE)
            run.end.missed++;
        end_run(FW_DAQ_READ_ERROR, k, detail);
        return;
    }
    pos[0] = counts_to_m(counts[0]);
    pos[1] = counts_to_m(counts[1]);
    if (nan_tap)
        pos[0] = (lfjc_real)NAN;   /* the emulation's test tap, as the host harness's sensor-nan */
    cause = sample_compute(&run.sc, k, pos, NULL, &r, &y, &u, ROW_DIAG(&row));
    run.end.worst_step = run.sc.worst_step;
    if (cause != FW_RUNNING) {
        if (cause != FW_SENSOR_NONFINITE && cause != FW_FILTER_ERROR)
            push_row(&row, k, &r, &y, 0, 0, ndiag);
        end_run(cause, k, LINK_DETAIL_NONE);
        return;
    }

    {
        const int32_t code = io_volts_to_code(u);
        const uint32_t t_out = io_stamp();
        io_write_code(code, 0);
        out_code = code;
        run.end.last_code = code;   /* (last_voltage: end_run's 0 V, the only one sent) */
        if (t_out - t_entry > run.end.worst_output)
            run.end.worst_output = t_out - t_entry;
    }
    push_row(&row, k, &r, &y, u, 1, ndiag);
    if (run.end.rows_dropped != 0) {
        end_run(FW_LOG_ERROR, k, LINK_DETAIL_ROWS_LOST);
        return;
    }
    run.k = k + 1;
    if (run.k >= run.n_steps) {
        end_run(FW_COMPLETED, -1, LINK_DETAIL_NONE);
        return;
    }
    run.r_next = ref_sample_prepared(&run.ref_p, run.k);
}

void tim3_irq(void)
{
    const uint32_t t_entry = io_stamp();
    TIM_SR(TIM3_BASE) = ~TIM_SR_UIF;

    /* The watchdog is reloaded by the loop's own cadence, as long as the main loop (host
     * link, log transmission) is alive too. */
    if (heartbeat != heartbeat_seen) {
        heartbeat_seen = heartbeat;
        heartbeat_age = 0;
    } else if (heartbeat_age < 0xFFFFu) {
        heartbeat_age++;
    }
    if (heartbeat_age < 50u)
        io_watchdog_reload();

    if (run.state != RUN_ACTIVE)
        return;
    run.end.interrupts++;
    sample(t_entry);
    if (TIM_SR(TIM3_BASE) & TIM_SR_UIF) {
        run.end.missed++;   /* the next update event came before this handler returned */
        run.missed_in_a_row++;
        if (run.state == RUN_ACTIVE &&
            (run.missed_in_a_row >= LFJC_MAX_MISSED_IN_A_ROW || run.end.missed >= LFJC_MAX_MISSED))
            end_run(FW_OVERRUN, run.k, LINK_DETAIL_NONE);
    } else {
        run.missed_in_a_row = 0;
    }
    {
        const uint32_t t_end = io_stamp();
        if (t_end - t_entry > run.end.worst_isr)
            run.end.worst_isr = t_end - t_entry;
    }
}

/* ---- commands ------------------------------------------------------------------------ */
/* The command line's tokens and numbers: link_parse.c (also built on the host, by the tests). */
static int parse_number(const char *s, double *out) { return link_parse_number(s, out); }
static int split(char *line, char **tok, int max) { return link_split(line, tok, max); }

/* "agdi,gdi,lqi,lqr": the laws of the table this image runs (ctrl_offered), in table order. */
static void hello_controllers(char *out, size_t cap)
{
    size_t n = 0, len;
    int i;
    for (i = 0; i < ctrl_count(); i++) {
        const ctrl_adapter *c = ctrl_at(i);
        if (!ctrl_offered(c))
            continue;
        len = strlen(c->name);
        if (n + (n != 0) + len > cap)
            break;   /* not reached: names_fit */
        if (n != 0)
            out[n++] = ',';
        memcpy(out + n, c->name, len);
        n += len;
    }
}

static void send_hello(void)
{
    static struct link_hello h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, LINK_MAGIC, sizeof h.magic);
#ifdef LFJC_IO_EMU
    h.io = LINK_IO_EMU;
#else
    h.io = LINK_IO_BOARD;
#endif
#ifdef LFJC_OUTPUT_PWM
    h.output = LINK_OUT_PWM;
#else
    h.output = LINK_OUT_DAC;
#endif
    h.real_size = (uint32_t)sizeof(lfjc_real);
    h.ndiag_max = NDIAG_MAX;
#ifdef LFJC_RUNTIME_GAINS
    h.runtime_gains = 1;
#endif
    h.sample_rate_hz = (uint32_t)(LFJC_SAMPLE_RATE + 0.5f);
    h.T_s = LFJC_T_S;
    h.stamp_hz = io_stamp_hz();
    h.cpu_hz = cpu_hz;
    h.zero_code = (uint32_t)IO_ZERO_CODE;
    h.volts_per_code = (float)IO_VOLTS_PER_CODE;
    h.ref_offset = LFJC_REF_OFFSET;
    hello_controllers(h.controllers, sizeof h.controllers);
    memcpy(h.config_sha256, LFJC_CONFIG_SHA256, sizeof h.config_sha256);
    h.host_timeout_ms = host_timeout_ms;
    h.braking_margin = rig_checks.braking_zone ? (float)rig_checks.braking_margin : 0.0f;
    h.rms_limit_v = (float)rig_checks.rms_limit_v;
    h.rms_window_s = (float)rig_checks.rms_window_s;
    h.reset_flags = reset_flags;
    h.stack_size = fw_stack_size();
    h.estop_input = rig_checks.estop != NULL;
    tx_frame_main(LINK_HELLO, &h, sizeof h);
}

static void send_status(void)
{
    static struct link_status st;
    mask_loop(1);   /* one consistent picture of the run */
    st.state = run.state == RUN_ACTIVE ? LINK_STATE_ACTIVE
             : run.state == RUN_ARMED  ? LINK_STATE_ARMED
             : run.state == RUN_ENDED  ? LINK_STATE_ENDED
                                       : LINK_STATE_IDLE;
    st.code = out_code;
    st.host_timeout_ms = host_timeout_ms;
    st.runs_ended = run.runs_ended;
    st.last_rx_step = (int32_t)run.last_rx_step;
    st.end = run.state == RUN_ENDED ? run.end : last_end;
    (void)tx_frame(LINK_STATUS, &st, sizeof st);
    mask_loop(0);
}

static int timer_ok;
static uint32_t armed_since;

static void command(char *line)
{
    char *tok[6];
    int n = split(line, tok, 6);
    double a, b;
    if (n == 0)
        return;
    if (strcmp(tok[0], "hello") == 0 && n == 1) {
        send_hello();
    } else if (strcmp(tok[0], "status") == 0 && n == 1) {
        send_status();
    } else if (strcmp(tok[0], "host_timeout") == 0 && n == 2) {
        if (run.state != RUN_IDLE)
            tx_text(LINK_ERR, "host_timeout: a run is active");
        else if (parse_number(tok[1], &a) != 0 || a != floor(a) || a < (double)HOST_TIMEOUT_MIN_MS ||
                 a > (double)HOST_TIMEOUT_MAX_MS)
            tx_text(LINK_ERR, "host_timeout: milliseconds must be an integer in 20..10000");
        else {
            host_timeout_ms = (uint32_t)a;
            tx_text(LINK_OK, "host_timeout");
        }
    } else if (strcmp(tok[0], "ctrl") == 0 && n == 2) {
        const ctrl_adapter *c = ctrl_lookup(tok[1]);
        if (run.state != RUN_IDLE)
            tx_text(LINK_ERR, "ctrl: a run is active");
        else if (c == NULL)
            tx_text(LINK_ERR, "ctrl: unknown controller");
        else if (!ctrl_offered(c))
            tx_text(LINK_ERR, "ctrl: this image does not run that controller");
        else {
            static char ack[40] = "ctrl ";   /* "ctrl <name>": the law chosen */
            ctrl_choose(c);
            ack[5] = '\0';
            strncat(ack, c->name, sizeof ack - 6u);
            tx_text(LINK_OK, ack);
        }
    } else if (strcmp(tok[0], "ref") == 0 && n == 4) {
        int sine = strcmp(tok[1], "sine") == 0;
        if (run.state != RUN_IDLE)
            tx_text(LINK_ERR, "ref: a run is active");
        else if (!sine && strcmp(tok[1], "square") != 0)
            tx_text(LINK_ERR, "ref: shape must be square or sine");
        else if (parse_number(tok[2], &a) != 0 || !(a > 0.0))
            tx_text(LINK_ERR, "ref: frequency must be a positive finite number");
        else if (parse_number(tok[3], &b) != 0 || !(b >= 0.0))
            tx_text(LINK_ERR, "ref: amplitude must be a finite number >= 0");
        else {
            run.ref.shape = sine ? REF_SINE : REF_SQUARE;
            run.ref_name = sine ? "sine" : "square";
            run.ref.frequency_hz = a;
            run.ref.amplitude_m = b;
            tx_text(LINK_OK, "ref");
        }
#ifdef LFJC_RUNTIME_GAINS
    } else if (strcmp(tok[0], "gain") == 0 && n == 3) {
        double idx;
        if (parse_number(tok[1], &idx) != 0 || idx < 0.0 || idx >= (double)n_gains || idx != floor(idx))
            tx_text(LINK_ERR, "gain: index out of range");
        else if (parse_number(tok[2], &a) != 0)
            tx_text(LINK_ERR, "gain: value must be a finite number");
        else {
            gains[(int)idx] = (lfjc_real)a;   /* one word: the interrupt sees old or new */
            tx_text(LINK_OK, "gain");
        }
#endif
    } else if (strcmp(tok[0], "start") == 0 && n == 2) {
        if (run.state != RUN_IDLE)
            tx_text(LINK_ERR, "start: a run is active");
        else if (!timer_ok || cpu_hz == 0)
            tx_text(LINK_ERR, "start: the clock or the loop timer could not be set up");
        else if (run.ctrl == NULL)
            tx_text(LINK_ERR, "start: no controller chosen (ctrl NAME first)");
        else if (parse_number(tok[1], &a) != 0 || a < 2.0 || a > 2147483647.0 || a != floor(a))
            tx_text(LINK_ERR, "start: the sample count must be an integer >= 2");
        else if (rig_checks.braking_zone &&
                 !sup_reference_fits(run.ref.offset_m, run.ref.amplitude_m, LFJC_POSITION_LIMIT))
            tx_text(LINK_ERR, "start: the reference reaches the position limit (no room for the braking zone)");
        else {
            memset(&run.end, 0, sizeof run.end);
            run.missed_in_a_row = 0;
            io_reset_stats();
            run.end.stop_step = -1;
            run.end.last_code = IO_ZERO_CODE;
            run.n_steps = (long)a;
            run.k = 0;
            run.stop_request = 0;
            run.rx_seen = rx_bytes;
            run.quiet = 0;
            run.last_rx_step = -1;      /* the start command came before sample 0 */
            sup_init(&run.sup, LFJC_T_S);
            /* the clamp at what the output stage reproduces: the logged command is the applied one */
            sup_limit_voltage(&run.sup, IO_VOLTAGE_LIMIT);
            /* the per-sample computation shared with the host harness (../src/sample.c) */
            run.sc.ctrl = run.ctrl;
            run.sc.state = ctrl_state_storage();
#ifdef LFJC_RUNTIME_GAINS
            run.sc.gains = gains;
#else
            run.sc.gains = NULL;
#endif
            run.sc.filter_z = run.z;
            run.sc.ideal = 0;
            run.sc.sup = &run.sup;
            run.sc.stamp = io_stamp;
            run.sc.worst_step = 0;
            ref_prepare(&run.ref, &run.ref_p);
            run.r_next = ref_sample_prepared(&run.ref_p, 0);
            tx_text(LINK_OK, "start");
            io_amp_enable(1);
            /* Masked: the interrupt must not see ARMED before the cart link is open. */
            mask_loop(1);
            armed_since = io_stamp();
            run.state = io_run_open() == 0 ? RUN_ACTIVE : RUN_ARMED;
            mask_loop(0);
        }
    } else if (strcmp(tok[0], "stop") == 0 && n == 1) {
        if (run.state == RUN_ACTIVE || run.state == RUN_ARMED) {
            run.stop_request = 1;
            tx_text(LINK_OK, "stop");
        } else {
            tx_text(LINK_ERR, "stop: no run is active");
        }
#ifdef LFJC_TEST_COMMANDS
    } else if (strcmp(tok[0], "crash") == 0 && n == 1) {
        __asm__ volatile(".short 0xde00");   /* permanently undefined: UsageFault */
#endif
    } else {
        tx_text(LINK_ERR, "unknown command");
    }
}

static void commands(void)
{
    static link_line in;
    uint8_t c;
    /* the byte is read after the index that published it (rx_ring.h; one core: the
     * interrupt's stores are seen in program order) */
    while (rx_ring_get(&rx, &c)) {
        const int r = link_line_feed(&in, (char)c);
        if (r == LINK_LINE_TOO_LONG)
            tx_text(LINK_ERR, "line too long");
        else if (r == LINK_LINE_DONE)
            command(in.line);
    }
}

/* ---- faults -------------------------------------------------------------------------- */
void fw_fault_c(const uint32_t *frame);

__attribute__((naked)) void fw_fault_entry(void)
{
    __asm__ volatile("cpsid i\n\t"
                     "tst lr, #4\n\t"
                     "ite eq\n\t"
                     "mrseq r0, msp\n\t"
                     "mrsne r0, psp\n\t"
                     "b fw_fault_c");
}

void fw_fault_c(const uint32_t *frame)
{
    struct link_fault f;
    uint32_t ipsr, i;
    const uint8_t *p = (const uint8_t *)&f;
    uint32_t s1 = 0, s2 = 0;
    uint8_t hdr[5];
    io_safe_output();               /* first: the output to 0 V, the amplifier off */
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    f.ipsr = ipsr & 0x1FFu;
    f.cfsr = SCB_CFSR;
    f.pc = frame != NULL ? frame[6] : 0u;
    f.zero_code = IO_ZERO_CODE;
    /* The fault frame, written directly (the ring and its writers may be broken). */
    hdr[0] = LINK_SYNC0;
    hdr[1] = LINK_SYNC1;
    hdr[2] = LINK_FAULT;
    hdr[3] = (uint8_t)sizeof f;
    hdr[4] = 0;
    for (i = 0; i < 5u + sizeof f + 2u; i++) {
        uint8_t b = i < 5u ? hdr[i] : i < 5u + sizeof f ? p[i - 5u] : i == 5u + sizeof f ? (uint8_t)s1 : (uint8_t)s2;
        if (i >= 2u && i < 5u + sizeof f) {
            s1 = (s1 + b) % 255u;
            s2 = (s2 + s1) % 255u;
        }
        while (!(USART_SR(USART2_BASE) & USART_SR_TXE)) {
        }
        USART_DR(USART2_BASE) = b;
    }
    for (;;)
        __asm__ volatile("wfi");    /* no reload: the IWDG resets the core */
}

/* ---- main ---------------------------------------------------------------------------- */
int main(void)
{
    uint32_t brr;
    int over8;
    reset_flags = io_reset_flags();
    cpu_hz = io_init();
    out_code = IO_ZERO_CODE;
    sup_configure(&rig_checks);
    if (rig_checks.braking_zone)
        (void)sup_coast_m_per_mps();   /* the plant's coasting distance: computed once, before the watchdog */
    run.ctrl = NULL;   /* no default law: 'start' waits for an accepted 'ctrl' */
    run.ref.shape = REF_SQUARE;
    run.ref_name = "square";
    run.ref.frequency_hz = LFJC_REF_FREQUENCY;
    run.ref.amplitude_m = LFJC_REF_AMPLITUDE;
    run.ref.offset_m = LFJC_REF_OFFSET;
    run.ref.T_s = LFJC_T_S;

    /* Host link: 8N1; oversampling 16, or 8 where 16 cannot reach the baud rate (APB1 on the
     * 16 MHz HSI after a clock failure: the board still answers and reports it). */
    brr = usart_brr(io_apb1_hz(), LFJC_LINK_BAUD, &over8);
    USART_BRR(USART2_BASE) = brr;
    USART_CR1(USART2_BASE) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE |
                             (over8 ? USART_CR1_OVER8 : 0u);
    NVIC_IPR8(IRQ_USART2) = (uint8_t)(PRIO_USART2 << 4);
    NVIC_ISER(IRQ_USART2 / 32) = 1u << (IRQ_USART2 % 32);

    timer_ok = io_loop_timer_setup((uint32_t)(LFJC_SAMPLE_RATE + 0.5f)) == 0 &&
               fabsf(LFJC_SAMPLE_RATE * LFJC_T_S - 1.0f) < 1e-6f;
    io_watchdog_start();
    NVIC_IPR8(IRQ_TIM3) = (uint8_t)(PRIO_TIM3 << 4);
    NVIC_ISER(IRQ_TIM3 / 32) = 1u << (IRQ_TIM3 % 32);

    for (;;) {
        heartbeat++;
        (void)io_poll();
        if (run.state == RUN_ARMED) {
            mask_loop(1);
            if (run.stop_request)
                end_run(FW_SIGINT, 0, LINK_DETAIL_NONE);
            else if (io_run_ready())
                run.state = RUN_ACTIVE;   /* the cart answered: the next interrupt runs sample 0 */
            else if (io_stamp() - armed_since > io_stamp_hz())
                end_run(FW_DAQ_OPEN_ERROR, -1, LINK_DETAIL_CART_LATE);   /* 1 s without an answer */
            mask_loop(0);
        }
        commands();
        if (run.state == RUN_ENDED) {
            run.end.worst_wait = io_worst_wait();
            run.end.stack_used = fw_stack_used();
            /* The end frame is never dropped: with the ring full (a host that stopped reading:
             * exactly the log-error case) the run stays ended and the frame is tried again on
             * every pass of this loop, which keeps the heartbeat and the commands going. */
            if (tx_frame_main(LINK_END, &run.end, sizeof run.end) == 0) {
                last_end = run.end;
                run.state = RUN_IDLE;
            }
        }
        tx_drain();
        /* PRIMASK, not BASEPRI: an interrupt that arrives between the test and the wfi
         * still wakes it (then runs once PRIMASK is cleared). */
        __asm__ volatile("cpsid i" ::: "memory");
        if (io_can_sleep() && tx_tail == tx_head && rx_ring_empty(&rx) && run.state != RUN_ENDED &&
            run.state != RUN_ARMED)
            __asm__ volatile("wfi");
        __asm__ volatile("cpsie i" ::: "memory");
    }
}
