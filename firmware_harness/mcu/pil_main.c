/* Processor-in-the-loop image: the generated controller served over the PIL link.
 *
 * Built once per controller and precision with -DLFJC_CTRL=<name>
 * -DLFJC_CTRL_HEADER='"lfjc_<name>.h"' against generated_c/ or generated_c/single/.
 * Sampling as in the host loop: the first frame initialises the controller state from
 * (y_0, r_0), then every frame k is one call of lfjc_<name>_step. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "lfjc_api.h"
#include LFJC_CTRL_HEADER
#include "mcu.h"
#include "pil_link.h"
#include "semihost.h"

#define CAT3_(a, b, c) a##b##c
#define CAT3(a, b, c) CAT3_(a, b, c)
#define API(fn) CAT3(lfjc_, LFJC_CTRL, fn)    /* API(_step) -> lfjc_<name>_step */
#define STR_(x) #x
#define STR(x) STR_(x)
#define CAT2_(a, b) a##b
#define CAT2(a, b) CAT2_(a, b)
#define UPPER(suffix) CAT2(CAT3(LFJC_, LFJC_CTRL_UPPER, _), suffix)

#define NDIAG UPPER(NDIAG)
#define NZ UPPER(NZ)

typedef API(_state) ctrl_state;

struct reply {
    struct pil_reply_head head;
    lfjc_real u;
    lfjc_real diag[NDIAG];
};

/* The host reads the reply as one packed block: no padding may sneak in. */
typedef char reply_is_packed[(sizeof(struct reply) ==
                              sizeof(struct pil_reply_head) + (1 + NDIAG) * sizeof(lfjc_real)) ? 1 : -1];

/* Exactly CAL_INSTRUCTIONS instructions (1 + 64 x (1022 nop + subs + bne)): long enough
 * that the host's ticks-per-instruction ratio is good to 1e-6, so that even a 50,000
 * instruction step converts to an exact count. */
#define CAL_INSTRUCTIONS (1u + 64u * 1024u)

static void calibrate(struct pil_hello *h)
{
    uint32_t a, b;
    a = systick_now();
    b = systick_now();
    h->ticks_empty = systick_elapsed(a, b);
    a = systick_now();
    __asm__ volatile("movs r0, #64\n"
                     "1:\n\t"
                     ".rept 1022\n\tnop\n\t.endr\n\t"
                     "subs r0, r0, #1\n\t"
                     "bne 1b"
                     ::: "r0", "cc", "memory");
    b = systick_now();
    h->ticks_cal = systick_elapsed(a, b);
    h->cal_instructions = CAL_INSTRUCTIONS;
}

static void fail(const char *what, int status)
{
    sh_puts("lfjc pil: ");
    sh_puts(what);
    sh_puts("\n");
    sh_exit(status);
}

int main(void)
{
    static struct pil_hello hello;
    static struct reply rep;
    static ctrl_state state;
    lfjc_real frame[9];
    uint32_t samples = 0;
    int rx, tx, rc;
    struct pil_bye bye;

    systick_start();
    memcpy(hello.magic, LFJC_PIL_MAGIC, sizeof hello.magic);
    hello.real_size = (uint32_t)sizeof(lfjc_real);
    hello.nz = NZ;
    hello.ndiag = NDIAG;
    strncpy(hello.controller, STR(LFJC_CTRL), sizeof hello.controller);
    memcpy(hello.config_sha256, LFJC_CONFIG_SHA256, sizeof hello.config_sha256);
    calibrate(&hello);

    /* Same order as the host opens its ends, so neither side waits on the other. */
    rx = sh_open(LFJC_PIL_TO_MCU, 1);
    if (rx < 0) fail("cannot open " LFJC_PIL_TO_MCU, LFJC_MCU_EXIT_IO);
    tx = sh_open(LFJC_PIL_FROM_MCU, 5);
    if (tx < 0) fail("cannot open " LFJC_PIL_FROM_MCU, LFJC_MCU_EXIT_IO);
    if (sh_write_all(tx, &hello, sizeof hello) != 0) fail("hello not sent", LFJC_MCU_EXIT_IO);

    for (;;) {
        lfjc_meas y;
        lfjc_ref r;
        uint32_t t0, t1;

        rc = sh_read_all(rx, frame, sizeof frame);
        if (rc == 1) break;   /* the host closed the link: run complete */
        if (rc != 0) fail("short frame from the host", LFJC_MCU_EXIT_IO);
        y.x_c = frame[0]; y.x_jc = frame[1]; y.v_c = frame[2]; y.v_jc = frame[3];
        r.r = frame[4]; r.r_d1 = frame[5]; r.r_d2 = frame[6]; r.r_d3 = frame[7]; r.r_d4 = frame[8];

        rep.head.status = 0;
        if (samples == 0 && API(_init)(&y, &r, &state) != 0) rep.head.status = 1;
        t0 = systick_now();
        rc = API(_step)(&y, &r, &state, &rep.u, rep.diag);
        t1 = systick_now();
        rep.head.step_ticks = systick_elapsed(t0, t1);
        if (rc != 0) rep.head.status = (uint32_t)rc;
        if (sh_write_all(tx, &rep, sizeof rep) != 0) fail("reply not sent", LFJC_MCU_EXIT_IO);
        ++samples;
        if (rep.head.status != 0) fail("generated function failed", LFJC_MCU_EXIT_STEP);
    }

    memcpy(bye.magic, LFJC_PIL_BYE, sizeof bye.magic);
    bye.samples = samples;
    bye.stack_used = mcu_stack_used_bytes();
    rc = sh_write_all(tx, &bye, sizeof bye);
    sh_close(tx);
    sh_close(rx);
    return rc == 0 ? 0 : LFJC_MCU_EXIT_IO;
}
