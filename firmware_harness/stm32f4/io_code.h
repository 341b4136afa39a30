/* Volts to output code, shared by io_board.c and io_emu.c (and compiled on the host by
 * tests/test_board_link.py and tests/test_board_precision.py). Plain C99: no register is
 * touched. */
#ifndef LFJC_STM32_IO_CODE_H
#define LFJC_STM32_IO_CODE_H

#include <math.h>
#include <stdint.h>
#include <string.h>

/* The code of `volts` for an output of `volts_per_code` per code around `zero`, whose codes
 * run from zero + bottom to zero + top (bottom < 0 < top):
 *   - |volts| <= range_v: rounded to the nearest code, saturated to [bottom, top] (so
 *     +range_v gives the top code even when the top code is one LSB short of it);
 *   - NaN, +-inf, or |volts| > range_v: the 0 V code `zero`. Such a value never comes
 *     from the supervisor (it stops a run on a non-finite command and clamps to the
 *     voltage limit first); here it must not become a rail.
 * This is the definition, in double: */
static inline int32_t io_code_of_double(double volts, double volts_per_code, double bottom, double top,
                                        double range_v, int32_t zero)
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

/* Whether d is a normal float value or zero; if so *f = d. From the bits (no double
 * arithmetic, which the Cortex-M4F does in software). */
static inline int io_double_as_float(double d, float *f)
{
    uint64_t b;
    uint32_t e, w;
    memcpy(&b, &d, sizeof b);
    if ((b << 1) == 0u) {           /* +-0 */
        *f = (b >> 63) != 0u ? -0.0f : 0.0f;
        return 1;
    }
    e = (uint32_t)(b >> 52) & 0x7FFu;
    if ((b & ((1ull << 29) - 1u)) != 0u || e < 1023u - 126u || e > 1023u + 127u)
        return 0;
    w = ((uint32_t)(b >> 63) << 31) | ((e - 1023u + 127u) << 23) | ((uint32_t)(b >> 29) & 0x7FFFFFu);
    memcpy(f, &w, sizeof *f);
    return 1;
}

/* io_code_of_double's code, the same for every input. The controller's commands are
 * floats (single-precision law and supervisor): for those it works in float, with the
 * rounding decided exactly. The float quotient q = |volts| / volts_per_code (volts_per_code
 * rounded to float, then the division rounded) differs from the double quotient by less than
 * 2^-23 (1 + 2^-20) q, so the code is n = floor(q) or n + 1; which one is decided
 *   - when volts_per_code is a float and (n + 1/2) volts_per_code is exact in float (the
 *     DAC's 5 / 1024 V: every boundary is a float): by |volts| >= (n + 1/2) volts_per_code,
 *     which for a float |volts| is the double comparison (a float off the boundary is at
 *     least 2^-24 from it in relative terms, the double quotient's rounding 2^-53);
 *   - otherwise (PWM's 1 / 420 V): by the float quotient, unless it lies within 2^-9 of
 *     n + 1/2 (for q < 8192 its error is below 2^-10 (1 + 2^-20)), where the double
 *     computation decides.
 * Anything that is not a normal float or zero, and quotients of 8192 or more, take the
 * double definition. tests/test_board_precision.py compares the two on every float in
 * [-1.01 range_v, 1.01 range_v] for the DAC and PWM parameters. */
static inline int32_t io_code_of(double volts, double volts_per_code, double bottom, double top, double range_v,
                                 int32_t zero)
{
    const float vpc = (float)volts_per_code;
    float range_f = (float)range_v;
    float v, a, q, frac;
    int32_t n;
    if ((double)range_f > range_v)   /* the largest float <= range_v (constant-folded) */
        range_f = nextafterf(range_f, 0.0f);
    if (bottom != (double)(int32_t)bottom || top != (double)(int32_t)top || !io_double_as_float(volts, &v))
        return io_code_of_double(volts, volts_per_code, bottom, top, range_v, zero);
    a = fabsf(v);
    if (!(a <= range_f))
        return zero;
    q = a / vpc;
    if (!(q < 8192.0f))
        return io_code_of_double(volts, volts_per_code, bottom, top, range_v, zero);
    n = (int32_t)q;
    if ((double)vpc == volts_per_code) {
        const float half = (float)n + 0.5f;
        const float b = half * vpc;
        if (fmaf(half, vpc, -b) != 0.0f)
            return io_code_of_double(volts, volts_per_code, bottom, top, range_v, zero);
        n += a >= b;
    } else {
        frac = q - (float)n;   /* exact: n <= q < n + 1 */
        if (fabsf(frac - 0.5f) < 0x1p-9f)
            return io_code_of_double(volts, volts_per_code, bottom, top, range_v, zero);
        n += frac > 0.5f;
    }
    if (v < 0.0f)
        n = -n;
    if (n < (int32_t)bottom)
        n = (int32_t)bottom;
    if (n > (int32_t)top)
        n = (int32_t)top;
    return zero + n;
}

#endif /* LFJC_STM32_IO_CODE_H */
