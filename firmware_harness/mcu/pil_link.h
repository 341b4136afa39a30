/* The PIL link between the host (plant) and this image (controller): two host FIFOs opened
 * through semihosting, one fixed-size little-endian frame each way per sample.
 * lfjc/studies/pil.py mirrors these layouts; change both together (LFJC_PIL_MAGIC names the version).
 *
 *   image -> host, once:      struct pil_hello
 *   host  -> image, sample k: lfjc_real y[4], ref[5]   (measurement and reference at t_k)
 *   image -> host, sample k:  struct pil_reply_head, then lfjc_real u, diag[NDIAG]
 *   host closes its FIFO:     image answers struct pil_bye and exits with status 0
 */
#ifndef LFJC_PIL_LINK_H
#define LFJC_PIL_LINK_H

#include <stdint.h>

/* FIFO names, relative to QEMU's working directory (the host makes them). */
#define LFJC_PIL_TO_MCU   "to_mcu.fifo"
#define LFJC_PIL_FROM_MCU "from_mcu.fifo"

#define LFJC_PIL_MAGIC "LFJCPIL1"
#define LFJC_PIL_BYE   "LFJCBYE1"

struct pil_hello {
    char magic[8];            /* LFJC_PIL_MAGIC */
    uint32_t real_size;       /* sizeof(lfjc_real): 8 or 4 */
    uint32_t nz, ndiag;       /* controller state size and diagnostic count */
    uint32_t ticks_empty;     /* SysTick ticks across an empty measurement */
    uint32_t ticks_cal;       /* ... across a block of cal_instructions instructions */
    uint32_t cal_instructions;
    char controller[8];       /* "agdi", NUL-padded */
    char config_sha256[64];   /* LFJC_CONFIG_SHA256 of the generated code, hex */
};

struct pil_reply_head {
    uint32_t status;          /* 0, or the non-zero return of the generated function */
    uint32_t step_ticks;      /* SysTick ticks across lfjc_<name>_step (init excluded) */
};

struct pil_bye {
    char magic[8];            /* LFJC_PIL_BYE */
    uint32_t samples;         /* samples served */
    uint32_t stack_used;      /* bytes, high-water mark of the stack */
};

#endif /* LFJC_PIL_LINK_H */
