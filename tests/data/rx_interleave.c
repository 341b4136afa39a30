/* The host link's receive path (firmware_harness/stm32f4/rx_ring.h and link_parse.c, the
 * code fw.c runs) under a cycle model of the STM32F4's interrupts, for what QEMU cannot show:
 * its USART applies back-pressure, the silicon's overruns.
 *
 * Model (168 MHz core cycles): a byte completes every BYTE_CYCLES (10 bits at 2 Mbaud); the
 * USART holds one in DR, and a byte that completes while DR is unread is lost (ORE). The
 * receive interrupt takes the byte ENTRY_CYCLES after it is pending and may run, and ends
 * RX_ISR_CYCLES later. The 1 kHz control interrupt runs CTRL_CYCLES (argv[2]) every
 * 168,000 cycles; with RX_ABOVE (argv[1] = "above", fw.c's PRIO_USART2 0 against PRIO_TIM3
 * 1) the receive interrupt preempts it, with "below" it waits for it to end. The main loop,
 * when no interrupt runs, takes a byte from the ring every MAIN_BYTE_CYCLES and runs a
 * complete line's command in MAIN_LINE_CYCLES.
 *
 * Each try: a flood of the lines a host sends (heartbeats, status, hello, gains, a garbage
 * line) without a gap, and in it one "stop" line whose bytes arrive during a control
 * interrupt, at a random phase. The try counts as obeyed when the main loop parses that line
 * as "stop", once. Prints "tries N obeyed K overruns O dropped D". */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "link_parse.h"
#include "rx_ring.h"

#define BYTE_CYCLES 840L         /* 10 bits / 2 Mbaud x 168 MHz */
#define PERIOD_CYCLES 168000L    /* 1 kHz */
#define ENTRY_CYCLES 12L         /* exception entry */
#define RX_ISR_CYCLES 40L        /* read SR and DR, rx_ring_put, return */
#define MAIN_BYTE_CYCLES 150L    /* rx_ring_get + link_line_feed */
#define MAIN_LINE_CYCLES 3000L   /* a command and its answer into the transmit ring */

static unsigned long rng = 88172645463325252ul;
static unsigned long next_rand(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}

int main(int argc, char **argv)
{
    static const char *flood[] = {"\n", "status\n", "hello\n", "gain 0 1.5e-3\n", "host_timeout 250\n", "xq z\n", "\n"};
    const int above = argc > 1 && strcmp(argv[1], "above") == 0;
    const long ctrl_cycles = argc > 2 ? atol(argv[2]) : 4842L;
    const int tries = argc > 3 ? atoi(argv[3]) : 1000;
    long overruns = 0, obeyed = 0;
    unsigned long dropped = 0;
    int t;
    for (t = 0; t < tries; t++) {
        static rx_ring rx;
        static char stream[1024];
        link_line in;
        size_t len = 0, stop_at;
        long now, ctrl_start, stop_first_byte_t;
        long usart_ready_t;     /* when the byte in DR became pending; -1: DR empty */
        uint8_t dr = 0;
        long rx_busy_until = -1, main_busy_until = 0;
        size_t next_byte = 0;
        int stops = 0;
        memset(&rx, 0, sizeof rx);
        memset(&in, 0, sizeof in);
        /* the stream: flood, "stop\n", flood */
        while (len < 300) {
            const char *l = flood[next_rand() % (sizeof flood / sizeof flood[0])];
            memcpy(stream + len, l, strlen(l));
            len += strlen(l);
        }
        stop_at = len;
        memcpy(stream + len, "stop\n", 5);
        len += 5;
        while (len < 600) {
            const char *l = flood[next_rand() % (sizeof flood / sizeof flood[0])];
            memcpy(stream + len, l, strlen(l));
            len += strlen(l);
        }
        /* the stop's first byte completes inside a control interrupt, at a random phase */
        stop_first_byte_t = (long)stop_at * BYTE_CYCLES + BYTE_CYCLES;
        ctrl_start = stop_first_byte_t - (long)(next_rand() % (unsigned long)ctrl_cycles);
        ctrl_start %= PERIOD_CYCLES;
        usart_ready_t = -1;
        for (now = 0; now < (long)(len + 2) * BYTE_CYCLES + 4 * MAIN_LINE_CYCLES; now++) {
            const long ph = ((now - ctrl_start) % PERIOD_CYCLES + PERIOD_CYCLES) % PERIOD_CYCLES;
            const int ctrl_active = ph < ctrl_cycles;
            /* a byte completes */
            if (next_byte < len && now == (long)(next_byte + 1) * BYTE_CYCLES) {
                if (usart_ready_t >= 0) {
                    overruns++;           /* ORE: DR keeps the old byte, this one is lost */
                } else {
                    dr = (uint8_t)stream[next_byte];
                    usart_ready_t = now;
                }
                next_byte++;
            }
            /* the receive interrupt */
            if (rx_busy_until >= 0) {
                if (now >= rx_busy_until)
                    rx_busy_until = -1;
            } else if (usart_ready_t >= 0 && (above || !ctrl_active) && now >= usart_ready_t + ENTRY_CYCLES) {
                rx_ring_put(&rx, dr);     /* reading DR clears RXNE */
                usart_ready_t = -1;
                rx_busy_until = now + RX_ISR_CYCLES;
            }
            /* the main loop: only when no interrupt runs */
            if (!ctrl_active && rx_busy_until < 0 && now >= main_busy_until) {
                uint8_t c;
                if (rx_ring_get(&rx, &c)) {
                    const int r = link_line_feed(&in, (char)c);
                    main_busy_until = now + MAIN_BYTE_CYCLES;
                    if (r == LINK_LINE_DONE) {
                        if (strcmp(in.line, "stop") == 0)
                            stops++;
                        main_busy_until += MAIN_LINE_CYCLES;
                    }
                }
            }
        }
        dropped += rx.dropped;
        obeyed += stops == 1;
    }
    printf("tries %d obeyed %ld overruns %ld dropped %lu\n", tries, obeyed, overruns, dropped);
    return 0;
}
