/* The reference as the loops sample it: r(t_k) with t_k = k T_s, from the generated
 * lfjc_reference (generated_c/lfjc_reference.h, from lfjc/signals/reference.py). Plain C99 with no OS
 * headers: the host harness and the microcontroller images (stm32f4/) share it. */
#ifndef LFJC_FW_REFSIG_H
#define LFJC_FW_REFSIG_H

#include "lfjc_reference.h"

/* The reference, sampled per docs/generated-c-api.md: r(t_k) with t_k = k T_s from the
 * generated lfjc_reference (generated_c/lfjc_reference.h, from lfjc/signals/reference.py). */
typedef enum { REF_SQUARE = LFJC_REF_SQUARE, REF_SINE = LFJC_REF_SINE } ref_shape;

typedef struct {
    ref_shape shape;
    double frequency_hz;
    double amplitude_m;
    double offset_m;
    double T_s;
} ref_config;

/* Sample k, t_k = k T_s. */
lfjc_ref ref_sample(const ref_config *c, long k);

/* The same samples from the config's values converted once (ref_prepare, after every change
 * of the config): what ref_sample does without the per-sample conversions from double. */
typedef struct {
    ref_shape shape;
    double T_s;
    lfjc_real T_s_r, frequency, amplitude, offset;
    int t_exact;   /* T_s is an lfjc_real value */
} ref_prepared;
void ref_prepare(const ref_config *c, ref_prepared *p);
lfjc_ref ref_sample_prepared(const ref_prepared *p, long k);

#endif
