#include "refsig.h"

void ref_prepare(const ref_config *c, ref_prepared *p)
{
    p->shape = c->shape;
    p->T_s = c->T_s;
    p->T_s_r = (lfjc_real)c->T_s;
    p->t_exact = (double)p->T_s_r == c->T_s;
    p->frequency = (lfjc_real)c->frequency_hz;
    p->amplitude = (lfjc_real)c->amplitude_m;
    p->offset = (lfjc_real)c->offset_m;
}

lfjc_ref ref_sample_prepared(const ref_prepared *p, long k)
{
    lfjc_ref r;
    lfjc_real t;
    /* t_k = (lfjc_real)((double)k * T_s). When T_s is an lfjc_real value and |k| <= 2^24,
     * k and T_s have at most 24 significant bits each, so the double product is exact and
     * its one rounding to lfjc_real is the lfjc_real product's: the same t_k without double
     * arithmetic when lfjc_real is float (and the same expression when it is double). */
    if (p->t_exact && k >= -(1L << 24) && k <= (1L << 24))
        t = (lfjc_real)k * p->T_s_r;
    else
        t = (lfjc_real)((double)k * p->T_s);
    /* The shape is one of the two the CLI accepts, so the call cannot fail. */
    lfjc_reference((int)p->shape, t, p->frequency, p->amplitude, p->offset, &r);
    return r;
}

lfjc_ref ref_sample(const ref_config *c, long k)
{
    ref_prepared p;
    ref_prepare(c, &p);
    return ref_sample_prepared(&p, k);
}
