/* Batch drivers for the plant and velocity filter APIs (see lfjc_verify.c). */
#include <stddef.h>

#include "lfjc_api.h"
#include "lfjc_plant.h"
#include "lfjc_vfilter.h"

/* x_next[k] = plant_step(x[k], u[k]) with the config's parameters (theta == NULL) or theta[k]. */
int lfjc_verify_plant_batch(int n, const lfjc_real *x, const lfjc_real *u, const lfjc_real *theta,
                            lfjc_real *xn)
{
    int k, rc;
    for (k = 0; k < n; ++k) {
        rc = theta ? lfjc_plant_step_p(x + 4 * (size_t)k, u[k], theta + (size_t)LFJC_PLANT_NTHETA * k,
                                       xn + 4 * (size_t)k)
                   : lfjc_plant_step(x + 4 * (size_t)k, u[k], xn + 4 * (size_t)k);
        if (rc) return rc;
    }
    return 0;
}

int lfjc_verify_vfilter_init_batch(int n, const lfjc_real *pos, lfjc_real *z)
{
    int k, rc;
    for (k = 0; k < n; ++k)
        if ((rc = lfjc_vfilter_init(pos + 2 * (size_t)k, z + (size_t)LFJC_VFILTER_NZ * k))) return rc;
    return 0;
}

int lfjc_verify_vfilter_step_batch(int n, const lfjc_real *pos, const lfjc_real *z, lfjc_real *vel,
                                   lfjc_real *zn)
{
    int k, i, rc;
    for (k = 0; k < n; ++k) {
        lfjc_real zk[LFJC_VFILTER_NZ];
        for (i = 0; i < LFJC_VFILTER_NZ; ++i) zk[i] = z[(size_t)LFJC_VFILTER_NZ * k + i];
        if ((rc = lfjc_vfilter_step(pos + 2 * (size_t)k, zk, vel + 2 * (size_t)k))) return rc;
        for (i = 0; i < LFJC_VFILTER_NZ; ++i) zn[(size_t)LFJC_VFILTER_NZ * k + i] = zk[i];
    }
    return 0;
}
