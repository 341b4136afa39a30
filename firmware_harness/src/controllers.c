#include "controllers.h"

#include <math.h>
#include <string.h>

#include "name_list.h"

/* Every law of controller_list.h: its state in the union, its adapters, its table row. */
#define CTRL_STATE_MEMBER(name, NAME) lfjc_##name##_state name;
union ctrl_state {
    LFJC_CONTROLLER_LIST(CTRL_STATE_MEMBER)
};

/* The log and the loop size their diagnostic rows with CTRL_MAX_NDIAG, gain vectors with
 * CTRL_MAX_NP. */
typedef char ctrl_ndiag_fits[(CTRL_NDIAG_LARGEST <= CTRL_MAX_NDIAG) ? 1 : -1];
typedef char ctrl_np_fits[(CTRL_NP_LARGEST <= CTRL_MAX_NP) ? 1 : -1];

#define CTRL_ADAPTER(name, NAME)                                                                   \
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
    }                                                                                            \
    static const lfjc_real name##_p_default[LFJC_##NAME##_NP] = LFJC_##NAME##_P_DEFAULT;          \
    static const int name##_p_rule_flags[LFJC_##NAME##_NP] = LFJC_##NAME##_P_RULE_FLAGS;           \
    static const double name##_p_lo[LFJC_##NAME##_NP] = LFJC_##NAME##_P_LO;                        \
    static const double name##_p_hi[LFJC_##NAME##_NP] = LFJC_##NAME##_P_HI;                        \
    static const int name##_p_ordered[][2] = LFJC_##NAME##_P_ORDERED;                              \
    static const int name##_p_squared[][2] = LFJC_##NAME##_P_SQUARED;

LFJC_CONTROLLER_LIST(CTRL_ADAPTER)

#define CTRL_ENTRY(name, NAME)                                                                     \
    {#name, LFJC_##NAME##_NDIAG, lfjc_##name##_diag_names, name##_init, name##_step,             \
     LFJC_##NAME##_NP, lfjc_##name##_param_names, LFJC_##NAME##_STRUCTURE_SHA256, name##_init_p,  \
     name##_step_p, name##_p_default, name##_p_rule_flags, name##_p_lo, name##_p_hi,              \
     LFJC_##NAME##_P_NORDERED, name##_p_ordered, LFJC_##NAME##_P_NSQUARED, name##_p_squared},

static const ctrl_adapter adapters[] = {
    LFJC_CONTROLLER_LIST(CTRL_ENTRY)
};

#define N_ADAPTERS ((int)(sizeof adapters / sizeof adapters[0]))

const ctrl_adapter *ctrl_lookup(const char *name)
{
    int i;
    for (i = 0; i < N_ADAPTERS; i++)
        if (strcmp(adapters[i].name, name) == 0)
            return &adapters[i];
    return NULL;
}

int ctrl_count(void)
{
    return N_ADAPTERS;
}

const ctrl_adapter *ctrl_at(int i)
{
    return i >= 0 && i < N_ADAPTERS ? &adapters[i] : NULL;
}

const char *ctrl_names(void)
{
    static char names[128];
    int i;
    if (names[0] == '\0')
        for (i = 0; i < N_ADAPTERS; i++)
            name_list_append(names, sizeof names, adapters[i].name);
    return names;
}

int ctrl_gains_check(const ctrl_adapter *c, const double *v, int *gain, int *other)
{
    int i;
    *other = -1;
    for (i = 0; i < c->np; i++)
        if (!isfinite(v[i])) {
            *gain = i;
            return CTRL_GAINS_NONFINITE;
        }
    for (i = 0; i < c->np; i++) {
        int f = c->p_rule_flags[i];
        *gain = i;
        if ((f & CTRL_RULE_BOUNDED) &&
            (v[i] < c->p_lo[i] || ((f & CTRL_RULE_LO_OPEN) && v[i] == c->p_lo[i]) || v[i] > c->p_hi[i] ||
             ((f & CTRL_RULE_HI_OPEN) && v[i] == c->p_hi[i])))
            return CTRL_GAINS_INTERVAL;
    }
    for (i = 0; i < c->n_ordered; i++)
        if (v[c->ordered[i][0]] > v[c->ordered[i][1]]) {
            *gain = c->ordered[i][0];
            *other = c->ordered[i][1];
            return CTRL_GAINS_ORDER;
        }
    for (i = 0; i < c->n_squared; i++) {
        double a = v[c->squared[i][0]], b = v[c->squared[i][1]];
        if (fabs(b - a * a / 4) > CTRL_SQUARED_RTOL * fabs(b)) {
            *gain = c->squared[i][1];
            *other = c->squared[i][0];
            return CTRL_GAINS_SQUARED;
        }
    }
    return CTRL_GAINS_OK;
}

ctrl_state *ctrl_state_storage(void)
{
    static ctrl_state storage;
    return &storage;
}
