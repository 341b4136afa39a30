/* The serial links of the STM32F4 image. lfjc/hardware/board.py mirrors every layout here; change
 * both together (LINK_MAGIC names the version).
 *
 * Host link (USART2: the ST-LINK virtual COM port on the board, a QEMU chardev in
 * emulation), identical in both builds.
 *
 *   host -> board: text lines ending in '\n' (see README.md "Commands"). Every command is
 *                  answered, LINK_OK or LINK_ERR. An empty line is the host's heartbeat:
 *                  no answer; during a run any received byte proves the host alive, and
 *                  a run with no byte for host_timeout_ms ends (LINK_DETAIL_HOST_SILENT).
 *   board -> host: binary frames  0xA5 0x5A type len_lo len_hi payload[len] f16_lo f16_hi
 *                  where f16 is the Fletcher-16 checksum (mod 255) of type, len and payload.
 *
 * Cart link (emulation build only, USART3): the encoder/DAC layer as frames to the
 * host-side virtual cart. One exchange per sample, the board speaking first:
 *
 *   board -> cart: struct cart_out   the output code written at sample k (seq = k & 0xFF)
 *   cart -> board: struct cart_in    the encoder counts of sample k+1 (seq = (k+1) & 0xFF)
 *
 * A run opens with a cart_out of the 0 V code and CART_OUT_OPEN, answered with the counts
 * of sample 0. */
#ifndef LFJC_STM32_LINK_H
#define LFJC_STM32_LINK_H

#include <stdint.h>

#define LINK_SYNC0 0xA5u
#define LINK_SYNC1 0x5Au
#define LINK_MAGIC "LFJCSTM2"
#define LINK_MAX_PAYLOAD 256u

/* Frame types (board -> host). */
#define LINK_HELLO 'H'   /* struct link_hello */
#define LINK_ROW   'R'   /* struct link_row_head, then float r,x_c,x_jc,v_c,v_jc,u,diag[ndiag] */
#define LINK_END   'E'   /* struct link_end */
#define LINK_OK    'A'   /* text: a command was accepted */
#define LINK_ERR   'X'   /* text: a command was refused (nothing changed) */
#define LINK_FAULT 'F'   /* struct link_fault: a CPU fault; the output is at its 0 V code */
#define LINK_STATUS 'S'  /* struct link_status: answer to 'status' */

/* Builds and their time stamps. */
#define LINK_IO_BOARD 1u   /* encoders on TIM2/TIM5, output on the DAC or PWM */
#define LINK_IO_EMU   2u   /* encoder/DAC layer replaced by the cart link (QEMU) */
#define LINK_OUT_DAC  1u
#define LINK_OUT_PWM  2u

struct link_hello {
    char magic[8];            /* LINK_MAGIC */
    uint32_t io;              /* LINK_IO_* */
    uint32_t output;          /* LINK_OUT_* */
    uint32_t real_size;       /* sizeof(lfjc_real) */
    uint32_t ndiag_max;       /* largest ndiag of the controllers in the image */
    uint32_t runtime_gains;   /* 1: the image runs lfjc_<ctrl>_step_p with settable gains */
    uint32_t sample_rate_hz;  /* the timer interrupt's rate */
    float T_s;                /* LFJC_T_S */
    uint32_t stamp_hz;        /* time stamps: cycles (board) or virtual ns (QEMU) per second */
    uint32_t cpu_hz;          /* core clock the image set up (0: the clock setup failed) */
    uint32_t zero_code;       /* the output code of 0 V */
    float volts_per_code;     /* output LSB, V */
    float ref_offset;         /* LFJC_REF_OFFSET */
    char controllers[24];     /* the laws the image runs ("agdi,gdi,lqi,lqr": src/controller_list.h), NUL-padded */
    char config_sha256[64];   /* LFJC_CONFIG_SHA256, hex */
    uint32_t host_timeout_ms; /* a run ends after this long without a byte from the host */
    float braking_margin;     /* the supervisor's braking zone: factor on the coasting distance, 0 = off */
    float rms_limit_v;        /* the supervisor's RMS voltage limit, 0 = off */
    float rms_window_s;       /* its time constant */
};

struct link_row_head {
    uint32_t k;               /* sample index; t = k T_s */
};

struct link_end {
    uint32_t cause;           /* fw_cause of firmware_harness/src/supervisor.h */
    int32_t exit_code;        /* fw_cause_exit_code(cause) */
    uint32_t steps;           /* rows sent */
    int32_t stop_step;        /* sample of a stop cause, or -1 */
    uint32_t interrupts;      /* timer interrupts taken while the run was active */
    uint32_t missed;          /* interrupts that found the previous exchange incomplete */
    uint32_t rows_dropped;    /* rows lost to a full transmit buffer */
    float last_voltage;       /* volts of the last output code written */
    int32_t last_code;        /* that code */
    uint32_t worst_isr;       /* stamps: ISR entry to ISR end, worst */
    uint32_t worst_output;    /* stamps: ISR entry to the output write, worst */
    uint32_t worst_step;      /* stamps: across lfjc_<ctrl>_step, worst */
    uint32_t detail;          /* LINK_DETAIL_* */
    uint32_t worst_wait;      /* stamps: output write to the cart's answer complete (QEMU), worst */
};

#define LINK_DETAIL_NONE      0u
#define LINK_DETAIL_CART_LATE 1u   /* the cart's frame had not arrived by the next interrupt */
#define LINK_DETAIL_CART_BAD  2u   /* a cart frame failed its checksum or sequence */
#define LINK_DETAIL_ROWS_LOST 3u   /* the transmit buffer overflowed */
#define LINK_DETAIL_HOST_SILENT 4u /* no byte from the host for host_timeout_ms (cause watchdog_expired) */

/* Run states of struct link_status. */
#define LINK_STATE_IDLE   0u
#define LINK_STATE_ARMED  1u      /* started, waiting for the output to open (emulation) */
#define LINK_STATE_ACTIVE 2u
#define LINK_STATE_ENDED  3u      /* ended, its end frame not sent yet */

struct link_status {
    uint32_t state;           /* LINK_STATE_* */
    int32_t code;             /* the output code written last (the 0 V code between runs) */
    uint32_t host_timeout_ms; /* as in the hello frame */
    uint32_t runs_ended;      /* runs ended since reset; 0: `end` is all zero */
    int32_t last_rx_step;     /* sample at which the last byte from the host arrived in the last run */
    struct link_end end;      /* the end frame of the last run that ended */
};

struct link_fault {
    uint32_t ipsr;            /* exception number */
    uint32_t cfsr;            /* SCB->CFSR */
    uint32_t pc;              /* stacked PC */
    int32_t zero_code;        /* the code written */
};

/* ---- cart link (emulation) ----------------------------------------------------------- */
#define CART_OUT_SYNC 0xC5u
#define CART_IN_SYNC  0x3Cu
#define CART_OUT_OPEN  0x01u  /* start of a run: answer with the counts of sample 0 */
#define CART_OUT_FINAL 0x02u  /* the run's closing 0 V write: no answer */
#define CART_OUT_FAULT 0x04u  /* written by a fault handler: no answer */
#define CART_IN_NAN    0x01u  /* test tap: the converted cart position of this sample is NaN */

struct cart_out {             /* 6 bytes on the wire */
    uint8_t sync, seq;
    uint8_t code_lo, code_hi;
    uint8_t flags, sum;       /* sum: the low byte of the sum of the first five bytes */
};

struct cart_in {              /* 12 bytes on the wire */
    uint8_t sync, seq;
    uint8_t counts[8];        /* int32 cart, int32 joint cart, little-endian */
    uint8_t flags, sum;       /* sum: the low byte of the sum of the first eleven bytes */
};

#endif /* LFJC_STM32_LINK_H */
