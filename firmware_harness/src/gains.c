#define _POSIX_C_SOURCE 200809L /* strtok_r */
#include "gains.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


#define FAIL(...)                                                                                  \
    do {                                                                                           \
        snprintf(err, errlen, __VA_ARGS__);                                                        \
        fclose(f);                                                                                 \
        return -1;                                                                                 \
    } while (0)

int gains_load(const char *path, const ctrl_adapter *ctrl, lfjc_real *p, char *err, size_t errlen)
{
    char line[1024];
    double vals[CTRL_MAX_NP];
    int lineno = 0, have_magic = 0, have_ctrl = 0, have_sha = 0, n = 0, i, gain, other;
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        snprintf(err, errlen, "--gains: cannot read %s: %s", path, strerror(errno));
        return -1;
    }
    while (fgets(line, sizeof line, f) != NULL) {
        char *save = NULL, *key, *a, *b;
        lineno++;
        if (strchr(line, '\n') == NULL && !feof(f))
            FAIL("--gains: %s:%d: line too long", path, lineno);
        key = strtok_r(line, " \t\r\n", &save);
        if (key == NULL || key[0] == '#')
            continue;
        a = strtok_r(NULL, " \t\r\n", &save);
        b = strtok_r(NULL, " \t\r\n", &save);
        if (!have_magic) {
            if (strcmp(key, "lfjc_fw_gains") != 0 || a == NULL || strcmp(a, "1") != 0)
                FAIL("--gains: %s:%d: not an lfjc_fw gains file (written by lfjc run)", path, lineno);
            have_magic = 1;
        } else if (strcmp(key, "controller") == 0) {
            if (a == NULL || strcmp(a, ctrl->name) != 0)
                FAIL("--gains: %s: gains for controller '%s', the run is %s", path, a ? a : "", ctrl->name);
            have_ctrl = 1;
        } else if (strcmp(key, "structure_sha256") == 0) {
            if (a == NULL || strcmp(a, ctrl->structure_sha256) != 0)
                FAIL("--gains: %s: gains for another structure of %s (structure_sha256 %.12s..., this "
                     "build has %.12s...)", path, ctrl->name, a ? a : "", ctrl->structure_sha256);
            have_sha = 1;
        } else if (strcmp(key, "gain") == 0) {
            char *end;
            double v;
            if (n >= ctrl->np)
                FAIL("--gains: %s:%d: more than the %d gains of %s", path, lineno, ctrl->np, ctrl->name);
            if (a == NULL || strcmp(a, ctrl->param_names[n]) != 0)
                FAIL("--gains: %s:%d: gain %d is '%s', %s's is '%s'", path, lineno, n + 1, a ? a : "",
                     ctrl->name, ctrl->param_names[n]);
            errno = 0;
            v = b != NULL ? strtod(b, &end) : 0.0;
            /* Finite as an lfjc_real too: beyond FLT_MAX a float gain would be infinite. */
            /* ERANGE: an overflow (then v is +-HUGE_VAL, not finite) or an underflow to a
             * subnormal or zero, which is a number (5e-324 is written as such). */
            if (b == NULL || end == b || *end != '\0' || (errno != 0 && errno != ERANGE) || !isfinite(v) ||
                (sizeof(lfjc_real) < sizeof(double) && fabs(v) > FLT_MAX))
                FAIL("--gains: %s:%d: %s: not a finite number", path, lineno, a);
            vals[n++] = v;
        } else {
            FAIL("--gains: %s:%d: unknown key '%.40s'", path, lineno, key);
        }
    }
    if (ferror(f))
        FAIL("--gains: cannot read %s", path);
    if (!have_magic || !have_ctrl || !have_sha)
        FAIL("--gains: %s: needs the lfjc_fw_gains line, controller and structure_sha256", path);
    if (n != ctrl->np)
        FAIL("--gains: %s: %d gains, %s has %d", path, n, ctrl->name, ctrl->np);
    /* The config's rules (lfjc.core.config.gain_rules_problem gives the same first broken
     * rule): nothing of a file that breaks one is used. */
    switch (ctrl_gains_check(ctrl, vals, &gain, &other)) {
    case CTRL_GAINS_OK:
        break;
    case CTRL_GAINS_NONFINITE:
        FAIL("--gains: %s: %s: not a finite number", path, ctrl->param_names[gain]);
    case CTRL_GAINS_INTERVAL:
        FAIL("--gains: %s: %s = %.17g: outside %s%.17g, %.17g%s, the config's bounds", path,
             ctrl->param_names[gain], vals[gain], (ctrl->p_rule_flags[gain] & CTRL_RULE_LO_OPEN) ? "(" : "[",
             ctrl->p_lo[gain], ctrl->p_hi[gain], (ctrl->p_rule_flags[gain] & CTRL_RULE_HI_OPEN) ? ")" : "]");
    case CTRL_GAINS_ORDER:
        FAIL("--gains: %s: %s = %.17g: must not exceed %s = %.17g", path, ctrl->param_names[gain], vals[gain],
             ctrl->param_names[other], vals[other]);
    default:
        FAIL("--gains: %s: %s = %.17g: must be %s^2/4 = %.17g (damping = \"critical\")", path,
             ctrl->param_names[gain], vals[gain], ctrl->param_names[other], vals[other] * vals[other] / 4);
    }
    for (i = 0; i < n; i++)
        p[i] = (lfjc_real)vals[i];
    fclose(f);
    return 0;
}
