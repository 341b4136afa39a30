/* gains_check CONTROLLER FILE...: gains_load on each FILE, one line each on stdout, "ok" or
 * the error message: tests/test_gain_rules.py compares it with the Python check of the same
 * files (lfjc.core.config.gain_rules_problem). Exit 2 for an unknown controller. */
#include <stdio.h>

#include "controllers.h"
#include "gains.h"

int main(int argc, char **argv)
{
    const ctrl_adapter *c = argc > 1 ? ctrl_lookup(argv[1]) : NULL;
    lfjc_real p[CTRL_MAX_NP];
    char err[1024];
    int i;
    if (c == NULL) {
        fprintf(stderr, "usage: gains_check CONTROLLER FILE...\n");
        return 2;
    }
    for (i = 2; i < argc; i++) {
        if (gains_load(argv[i], c, p, err, sizeof err) == 0)
            puts("ok");
        else
            puts(err);
    }
    return 0;
}
