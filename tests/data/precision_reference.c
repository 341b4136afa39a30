/* firmware_harness/src/refsig.c's ref_sample_prepared (the STM32 images' reference) against
 * the computation it replaced, t_k = (lfjc_real)((double)k * T_s) and the config's values
 * converted at each sample, with the single-precision generated lfjc_reference: every k up
 * to 2^20, every 997th up to 2^24 + 2^12, and every k within 2^12 of 2^24, both shapes.
 * Prints "checked N mismatches M". */
#include <stdio.h>
#include <string.h>

#include "refsig.h"

static lfjc_ref old_sample(const ref_config *c, long k)
{
    lfjc_ref r;
    lfjc_reference((int)c->shape, (lfjc_real)((double)k * c->T_s), (lfjc_real)c->frequency_hz,
                   (lfjc_real)c->amplitude_m, (lfjc_real)c->offset_m, &r);
    return r;
}

int main(void)
{
    unsigned long n = 0, bad = 0;
    int shape;
    for (shape = 0; shape < 2; shape++) {
        ref_config c = {shape ? REF_SINE : REF_SQUARE, 0.2, 0.02, 0.01, (double)LFJC_T_S};
        ref_prepared p;
        long k;
        ref_prepare(&c, &p);
        for (k = 0; k <= (1L << 24) + (1L << 12); k += k < (1L << 20) || (k > (1L << 24) - (1L << 12)) ? 1 : 997) {
            lfjc_ref a = ref_sample_prepared(&p, k), b = old_sample(&c, k);
            n++;
            if (memcmp(&a, &b, sizeof a) != 0) {
                if (bad < 10)
                    printf("mismatch shape %d k %ld\n", shape, k);
                bad++;
            }
        }
    }
    printf("checked %lu mismatches %lu\n", n, bad);
    return bad != 0;
}
