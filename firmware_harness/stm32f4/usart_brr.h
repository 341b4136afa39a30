/* USART baud-rate register of the STM32F4 (RM0390, 25.4.4 and the BRR description), shared
 * by fw.c and compiled on the host by tests/test_board_link.py. Plain C99: no register is
 * touched. */
#ifndef LFJC_STM32_USART_BRR_H
#define LFJC_STM32_USART_BRR_H

#include <stdint.h>

/* BRR for `baud` from the USART clock fck. Oversampling by 16 when it can (USARTDIV =
 * fck / (16 baud) >= 1, BRR = 16 USARTDIV rounded, the better noise tolerance); by 8 when
 * it cannot (*over8 = 1; USARTDIV = fck / (8 baud) >= 1, BRR[15:4] its mantissa, BRR[3] = 0,
 * BRR[2:0] its eighths). 0 when neither reaches the rate (fck < 8 baud). */
static inline uint32_t usart_brr(uint32_t fck, uint32_t baud, int *over8)
{
    const uint32_t x16 = (uint32_t)(((uint64_t)fck + baud / 2u) / baud);   /* 16 USARTDIV, over16 */
    uint32_t x8;
    *over8 = 0;
    if (x16 >= 16u && x16 <= 0xFFFFu)
        return x16;
    x8 = x16;                                                               /* 8 USARTDIV, over8 */
    if (x8 < 8u || x8 > 0x7FFFu)
        return 0u;
    *over8 = 1;
    return ((x8 >> 3) << 4) | (x8 & 7u);
}

/* The baud rate that BRR and the oversampling give (for the tests). */
static inline double usart_baud(uint32_t fck, uint32_t brr, int over8)
{
    const double div = over8 ? (double)(brr >> 4) + (double)(brr & 7u) / 8.0
                             : (double)(brr >> 4) + (double)(brr & 15u) / 16.0;
    return div > 0.0 ? (double)fck / ((over8 ? 8.0 : 16.0) * div) : 0.0;
}

#endif /* LFJC_STM32_USART_BRR_H */
