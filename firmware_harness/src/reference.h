/* Reference r(t_k) and its analytic derivatives, per the sampling convention in
 * docs/generated-c-api.md. */
#ifndef LFJC_FW_REFERENCE_H
#define LFJC_FW_REFERENCE_H

#include "lfjc_api.h"

typedef enum { REF_SQUARE, REF_SINE } ref_shape;

typedef struct {
    ref_shape shape;
    double frequency_hz;
    double amplitude_m;
    double offset_m;
    double T_s;
} ref_config;

/* Sample k, t_k = k T_s. */
lfjc_ref ref_sample(const ref_config *c, long k);

#endif
