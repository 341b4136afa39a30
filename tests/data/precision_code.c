/* firmware_harness/stm32f4/io_code.h's io_code_of against the volts-to-code conversion it
 * replaced (ref_code below, the double computation as it was), for the DAC (20/4096 V per
 * code, codes -2048..2047 around 2048) and the PWM (10/4200 V, -4200..4200 around 0)
 * parameters. Prints "checked N mismatches M".
 *   every        every float in [-1.01 range, 1.01 range]
 *   boundaries   every float within 256 floats of each code boundary (n + 1/2) volts_per_code
 *                and of +-range, every 61st float in between, and the doubles read from stdin */
#include <float.h>
#include <stdio.h>
#include <string.h>

#include "io_code.h"

static int32_t ref_code(double volts, double volts_per_code, double bottom, double top, double range_v, int32_t zero)
{
    double c;
    if (!(volts >= -range_v && volts <= range_v))
        return zero;
    c = volts / volts_per_code;
    if (c < bottom)
        c = bottom;
    if (c > top)
        c = top;
    return zero + (int32_t)(c >= 0.0 ? c + 0.5 : c - 0.5);
}

static unsigned long n_checked, n_bad;

static void check(double v, int pwm)
{
    int32_t a, b;
    if (pwm) {
        a = io_code_of(v, 10.0 / 4200.0, -4200.0, 4200.0, 10.0, 0);
        b = ref_code(v, 10.0 / 4200.0, -4200.0, 4200.0, 10.0, 0);
    } else {
        a = io_code_of(v, 20.0 / 4096.0, -2048.0, 2047.0, 10.0, 2048);
        b = ref_code(v, 20.0 / 4096.0, -2048.0, 2047.0, 10.0, 2048);
    }
    n_checked++;
    if (a != b) {
        if (n_bad < 10)
            printf("mismatch %s %a: %ld, was %ld\n", pwm ? "pwm" : "dac", v, (long)a, (long)b);
        n_bad++;
    }
}

static float from_bits(uint32_t w)
{
    float f;
    memcpy(&f, &w, sizeof f);
    return f;
}

static uint32_t bits_of(float f)
{
    uint32_t w;
    memcpy(&w, &f, sizeof w);
    return w;
}

/* the floats within 256 of |x|, both signs */
static void around(double x, int pwm)
{
    const uint32_t w = bits_of((float)(x < 0 ? -x : x));
    uint32_t d;
    for (d = (w > 256u ? w - 256u : 0u); d <= w + 256u; d++) {
        check((double)from_bits(d), pwm);
        check(-(double)from_bits(d), pwm);
    }
}

int main(int argc, char **argv)
{
    const int every = argc > 1 && strcmp(argv[1], "every") == 0;
    const uint32_t top = bits_of(10.1f);
    int pwm;
    for (pwm = 0; pwm < 2; pwm++) {
        const double vpc = pwm ? 10.0 / 4200.0 : 20.0 / 4096.0;
        const int n_codes = pwm ? 4200 : 2048;
        uint32_t w;
        int n;
        for (w = 0; w <= top; w += every ? 1u : 61u) {
            check((double)from_bits(w), pwm);
            check(-(double)from_bits(w), pwm);
        }
        if (!every) {
            for (n = 0; n <= n_codes; n++)
                around((n + 0.5) * vpc, pwm);
            around(10.0, pwm);
            around(FLT_MIN, pwm);
        }
    }
    if (!every) {
        double v;
        while (scanf("%lf", &v) == 1) {
            check(v, 0);
            check(v, 1);
        }
    }
    printf("checked %lu mismatches %lu\n", n_checked, n_bad);
    return n_bad != 0;
}
