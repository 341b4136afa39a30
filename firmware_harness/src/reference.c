#include "reference.h"

#include <math.h>

#define REF_TWO_PI 6.283185307179586476925

lfjc_ref ref_sample(const ref_config *c, long k)
{
    const double t = (double)k * c->T_s;
    lfjc_ref r;
    if (c->shape == REF_SINE) {
        const double w = REF_TWO_PI * c->frequency_hz;
        const double s = sin(w * t), co = cos(w * t), a = c->amplitude_m;
        /* Products grouped, and powers taken with pow(), as in lfjc/reference.py, so the
         * two agree to the last bit where the libm does. */
        r.r = c->offset_m + a * s;
        r.r_d1 = a * w * co;
        r.r_d2 = -a * pow(w, 2) * s;
        r.r_d3 = -a * pow(w, 3) * co;
        r.r_d4 = a * pow(w, 4) * s;
    } else {
        const double ft = c->frequency_hz * t;
        const double frac = ft - floor(ft);
        r.r = frac < 0.5 ? c->offset_m + c->amplitude_m : c->offset_m - c->amplitude_m;
        /* Derivatives are zero between jumps; any prefilter is controller state. */
        r.r_d1 = r.r_d2 = r.r_d3 = r.r_d4 = 0.0;
    }
    return r;
}
