/* The serial links of the STM32F4 image. The frames to the host (struct link_hello, link_end,
 * link_status, link_fault) and LINK_MAGIC are generated from lfjc/core/link_schema.py into
 * lfjc_link_frames.h, which lfjc/hardware/board.py reads too; the constants below and the
 * cart link are mirrored in board.py by hand: change both together.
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

#include "lfjc_link_frames.h"   /* generated: the frames to the host, LINK_MAGIC */

#define LINK_SYNC0 0xA5u
#define LINK_SYNC1 0x5Au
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

struct link_row_head {
    uint32_t k;               /* sample index; t = k T_s */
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

/* ---- cart link (emulation) ----------------------------------------------------------- */
#define CART_OUT_SYNC 0xC5u
#define CART_IN_SYNC  0x3Cu
#define CART_OUT_OPEN  0x01u  /* start of a run: answer with the counts of sample 0 */
#define CART_OUT_FINAL 0x02u  /* the run's closing 0 V write: no answer */
#define CART_OUT_FAULT 0x04u  /* written by a fault handler: no answer */
#define CART_IN_NAN    0x01u  /* test tap: the converted cart position of this sample is NaN */
#define CART_IN_ESTOP  0x02u  /* the virtual cart's E-stop input is open (tripped) from this sample */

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
