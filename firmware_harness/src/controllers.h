/* Adapters over the generated controllers lfjc_<name>_init/step, so the loop can pick
 * one by name and hold its state in one fixed-size buffer. The laws are those of
 * controller_list.h, the one list every image expands. */
#ifndef LFJC_FW_CONTROLLERS_H
#define LFJC_FW_CONTROLLERS_H

#include "controller_list.h"
#include "lfjc_api.h"

#define CTRL_MAX_NDIAG 64
#define CTRL_MAX_NP 64

/* The largest diagnostic row and gain vector of the laws in the list (constant
 * expressions, for array sizes): the size of a union of one array per law. */
#define CTRL_NDIAG_MEMBER_(name, NAME) char name[LFJC_##NAME##_NDIAG + 1];
#define CTRL_NP_MEMBER_(name, NAME) char name[LFJC_##NAME##_NP + 1];
union ctrl_ndiag_sizes_ { LFJC_CONTROLLER_LIST(CTRL_NDIAG_MEMBER_) };
union ctrl_np_sizes_ { LFJC_CONTROLLER_LIST(CTRL_NP_MEMBER_) };
#define CTRL_NDIAG_LARGEST ((int)sizeof(union ctrl_ndiag_sizes_) - 1)
#define CTRL_NP_LARGEST ((int)sizeof(union ctrl_np_sizes_) - 1)

/* The names of the list, each followed by a comma, as one string constant
 * ("agdi,gdi,lqi,lqr,"): for compile-time checks of the room a name list needs. */
#define CTRL_NAME_COMMA_(name, NAME) #name ","
#define CTRL_NAMES_COMMA LFJC_CONTROLLER_LIST(CTRL_NAME_COMMA_)

typedef struct {
    const char *name;
    int ndiag;
    const char *const *diag_names;
    int (*init)(const lfjc_meas *y0, const lfjc_ref *r0, void *state);
    int (*step)(const lfjc_meas *y, const lfjc_ref *r, void *state, lfjc_real *u, lfjc_real *diag);
    /* The runtime-gain entry points lfjc_<name>_init_p/_step_p, their gains and structure. */
    int np;
    const char *const *param_names;
    const char *structure_sha256;
    int (*init_p)(const lfjc_meas *y0, const lfjc_ref *r0, void *state, const lfjc_real *p);
    int (*step_p)(const lfjc_meas *y, const lfjc_ref *r, void *state, lfjc_real *u, lfjc_real *diag,
                  const lfjc_real *p);
    /* The config's gains (LFJC_<NAME>_P_DEFAULT, those baked into init/step), np of them. */
    const lfjc_real *p_default;
    /* The config's rules for the gains (LFJC_<NAME>_P_RULE_FLAGS ..., lfjc.core.config.gain_rules):
     * checked by ctrl_gains_check. */
    const int *p_rule_flags;
    const double *p_lo, *p_hi;
    int n_ordered;
    const int (*ordered)[2];
    int n_squared;
    const int (*squared)[2];
} ctrl_adapter;

/* Results of ctrl_gains_check: the kind of rule the first broken one is. */
enum { CTRL_GAINS_OK = 0, CTRL_GAINS_NONFINITE, CTRL_GAINS_INTERVAL, CTRL_GAINS_ORDER, CTRL_GAINS_SQUARED };
/* Bits of p_rule_flags (codegen/wrappers.py RULE_*). */
#define CTRL_RULE_BOUNDED 1
#define CTRL_RULE_LO_OPEN 2
#define CTRL_RULE_HI_OPEN 4
/* p[j] = p[i]^2 / 4 to this relative tolerance (lfjc.core.config.SQUARED_RTOL). */
#define CTRL_SQUARED_RTOL 1e-12

/* Whether the gains v[0 .. c->np) keep the config's rules for them, checked in the order
 * of lfjc.core.config.gain_rules_problem (every gain finite and in its interval, then the
 * ordered pairs, then the squared pairs): CTRL_GAINS_OK, or the kind of the first rule
 * broken with *gain its gain's index and *other the other gain of a pair (-1 for an
 * interval). */
int ctrl_gains_check(const ctrl_adapter *c, const double *v, int *gain, int *other);

/* Storage large and aligned enough for any generated controller state. */
typedef union ctrl_state ctrl_state;

/* The adapter of that name, or NULL: a name not in the list is never mapped to another law. */
const ctrl_adapter *ctrl_lookup(const char *name);
/* The table in list order: ctrl_at(i) for 0 <= i < ctrl_count(), NULL outside. */
int ctrl_count(void);
const ctrl_adapter *ctrl_at(int i);
/* "agdi, gdi, lqi, lqr": the names for usage and error messages. */
const char *ctrl_names(void);
ctrl_state *ctrl_state_storage(void);

#endif
