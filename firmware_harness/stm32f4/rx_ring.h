/* The host link's receive ring: the USART2 interrupt puts bytes in, the main loop takes them
 * out (one writer, one reader, one core). Shared by fw.c and tests/data/rx_interleave.c,
 * which runs it on the host under a model of the interrupts' timing. Plain C99. */
#ifndef LFJC_STM32_RX_RING_H
#define LFJC_STM32_RX_RING_H

#include <stdint.h>

#define RX_SIZE 512u   /* a power of two; 2.5 ms of bytes at 2 Mbaud */

typedef struct {
    uint8_t b[RX_SIZE];
    volatile uint32_t head;   /* written by the interrupt only */
    volatile uint32_t tail;   /* written by the main loop only */
    volatile uint32_t dropped; /* bytes that found the ring full */
} rx_ring;

/* From the receive interrupt. A full ring drops the byte and counts it. */
static inline void rx_ring_put(rx_ring *r, uint8_t byte)
{
    const uint32_t head = r->head, next = (head + 1u) & (RX_SIZE - 1u);
    if (next == r->tail) {
        r->dropped++;
        return;
    }
    r->b[head] = byte;
    __asm__ volatile("" ::: "memory");   /* the byte before the index that publishes it */
    r->head = next;
}

/* From the main loop: 1 and *byte, or 0 when empty. */
static inline int rx_ring_get(rx_ring *r, uint8_t *byte)
{
    const uint32_t tail = r->tail;
    if (tail == r->head)
        return 0;
    __asm__ volatile("" ::: "memory");   /* the index before the byte it published */
    *byte = r->b[tail];
    r->tail = (tail + 1u) & (RX_SIZE - 1u);
    return 1;
}

static inline int rx_ring_empty(const rx_ring *r) { return r->tail == r->head; }

#endif /* LFJC_STM32_RX_RING_H */
