/* Volts to output code, shared by io_board.c and io_emu.c (and compiled on the host by
 * tests/test_board_link.py). Plain C99: no register is touched. */
#ifndef LFJC_STM32_IO_CODE_H
#define LFJC_STM32_IO_CODE_H

#include <math.h>
#include <stdint.h>

/* The code of `volts` for an output of `volts_per_code` per code around `zero`, whose codes
 * run from zero + bottom to zero + top (bottom < 0 < top):
 *   - |volts| <= range_v: rounded to the nearest code, saturated to [bottom, top] (so
 *     +range_v gives the top code even when the top code is one LSB short of it);
 *   - NaN, +-inf, or |volts| > range_v: the 0 V code `zero`. Such a value never comes
 *     from the supervisor (it stops a run on a non-finite command and clamps to the
 *     voltage limit first); here it must not become a rail. */
static inline int32_t io_code_of(double volts, double volts_per_code, double bottom, double top, double range_v,
                                 int32_t zero)
{
    double c;
    if (!(volts >= -range_v && volts <= range_v))   /* also NaN */
        return zero;
    c = volts / volts_per_code;
    if (c < bottom)
        c = bottom;
    if (c > top)
        c = top;
    return zero + (int32_t)(c >= 0.0 ? c + 0.5 : c - 0.5);
}

#endif /* LFJC_STM32_IO_CODE_H */
