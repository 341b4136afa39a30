#include "controllers.h"

#include <string.h>

#include "lfjc_agdi.h"
#include "lfjc_gdi.h"
#include "lfjc_lqi.h"
#include "lfjc_lqr.h"
#include "name_list.h"

union ctrl_state {
    lfjc_lqr_state lqr;
    lfjc_gdi_state gdi;
    lfjc_agdi_state agdi;
    lfjc_lqi_state lqi;
};

/* The log and the loop size their diagnostic rows with CTRL_MAX_NDIAG. */
typedef char ctrl_ndiag_fits[(LFJC_LQR_NDIAG <= CTRL_MAX_NDIAG && LFJC_GDI_NDIAG <= CTRL_MAX_NDIAG &&
                              LFJC_AGDI_NDIAG <= CTRL_MAX_NDIAG && LFJC_LQI_NDIAG <= CTRL_MAX_NDIAG) ? 1 : -1];

#define CTRL_ADAPTER(name)                                                                         \
    static int name##_init(const lfjc_meas *y0, const lfjc_ref *r0, void *s)                     \
    {                                                                                            \
        return lfjc_##name##_init(y0, r0, (lfjc_##name##_state *)s);                             \
    }                                                                                            \
    static int name##_step(const lfjc_meas *y, const lfjc_ref *r, void *s, lfjc_real *u,          \
                           lfjc_real *diag)                                                      \
    {                                                                                            \
        return lfjc_##name##_step(y, r, (lfjc_##name##_state *)s, u, diag);                      \
    }                                                                                            \
    static int name##_init_p(const lfjc_meas *y0, const lfjc_ref *r0, void *s, const lfjc_real *p) \
    {                                                                                            \
        return lfjc_##name##_init_p(y0, r0, (lfjc_##name##_state *)s, p);                        \
    }                                                                                            \
    static int name##_step_p(const lfjc_meas *y, const lfjc_ref *r, void *s, lfjc_real *u,        \
                             lfjc_real *diag, const lfjc_real *p)                                \
    {                                                                                            \
        return lfjc_##name##_step_p(y, r, (lfjc_##name##_state *)s, u, diag, p);                 \
    }

CTRL_ADAPTER(agdi)
CTRL_ADAPTER(gdi)
CTRL_ADAPTER(lqi)
CTRL_ADAPTER(lqr)

typedef char ctrl_np_fits[(LFJC_LQR_NP <= CTRL_MAX_NP && LFJC_GDI_NP <= CTRL_MAX_NP &&
                           LFJC_AGDI_NP <= CTRL_MAX_NP && LFJC_LQI_NP <= CTRL_MAX_NP) ? 1 : -1];

#define CTRL_ENTRY(name, NAME)                                                                     \
    {#name, LFJC_##NAME##_NDIAG, lfjc_##name##_diag_names, name##_init, name##_step,             \
     LFJC_##NAME##_NP, lfjc_##name##_param_names, LFJC_##NAME##_STRUCTURE_SHA256, name##_init_p,  \
     name##_step_p}

static const ctrl_adapter adapters[] = {
    CTRL_ENTRY(agdi, AGDI),
    CTRL_ENTRY(gdi, GDI),
    CTRL_ENTRY(lqi, LQI),
    CTRL_ENTRY(lqr, LQR),
};

const ctrl_adapter *ctrl_lookup(const char *name)
{
    size_t i;
    for (i = 0; i < sizeof adapters / sizeof adapters[0]; i++)
        if (strcmp(adapters[i].name, name) == 0)
            return &adapters[i];
    return NULL;
}

const char *ctrl_names(void)
{
    static char names[128];
    size_t i;
    if (names[0] == '\0')
        for (i = 0; i < sizeof adapters / sizeof adapters[0]; i++)
            name_list_append(names, sizeof names, adapters[i].name);
    return names;
}

ctrl_state *ctrl_state_storage(void)
{
    static ctrl_state storage;
    return &storage;
}
