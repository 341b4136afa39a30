/* gains_load (src/gains.c) on the flat file of gains.h, for the law the file's controller
 * line names (agdi when it names none of the table). The adapter is a copy whose gain names
 * and gain vector are heap arrays of exactly np entries, so a read or write past the law's
 * gains is caught. A file it accepts must give every one of the np gains a finite value of
 * lfjc_real (in the single-precision tree too); a refused file gets a one-line message. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "controllers.h"
#include "fuzz.h"
#include "gains.h"

#define ERRLEN 512
#define MAX_LAWS 16

static const char *const dict[] = {
    "lfjc_fw_gains", "lfjc_fw_gains 1\n", "controller", "structure_sha256", "gain", "agdi", "gdi", "lqi",
    "lqr", "controller lqr\n", "gain K_xc 1e39\n", "gain K_xc -3.5e38\n", "3.4028235e38", "3.5e38", NULL};

const fuzz_target fuzz_this = {sizeof(lfjc_real) < sizeof(double) ? "gains_single" : "gains", dict, 8192};

static ctrl_adapter laws[MAX_LAWS];
static int n_laws;

static char *dup_str(const char *s)
{
    char *d = malloc(strlen(s) + 1);
    if (d != NULL)
        strcpy(d, s);
    return d;
}

int fuzz_setup(void)
{
    /* The table's laws, from its name list ("agdi, gdi, lqi, lqr"). */
    char names[256], *save = NULL, *tok;
    strncpy(names, ctrl_names(), sizeof names - 1);
    names[sizeof names - 1] = '\0';
    for (tok = strtok_r(names, ", ", &save); tok != NULL && n_laws < MAX_LAWS; tok = strtok_r(NULL, ", ", &save)) {
        const ctrl_adapter *c = ctrl_lookup(tok);
        ctrl_adapter *a = &laws[n_laws];
        const char **pn;
        int i;
        if (c == NULL || c->np <= 0)
            continue;
        *a = *c;
        a->name = dup_str(c->name);
        a->structure_sha256 = dup_str(c->structure_sha256);
        pn = malloc((size_t)c->np * sizeof *pn);
        if (a->name == NULL || a->structure_sha256 == NULL || pn == NULL)
            return -1;
        for (i = 0; i < c->np; i++)
            if ((pn[i] = dup_str(c->param_names[i])) == NULL)
                return -1;
        a->param_names = pn;
        n_laws++;
    }
    return n_laws > 0 ? 0 : -1;
}

/* The law of the first "controller NAME" line; laws[0] when there is none of the table. */
static const ctrl_adapter *law_of(const uint8_t *data, size_t size)
{
    static const char key[] = "controller ";
    size_t i, k;
    for (i = 0; i + sizeof key - 1 < size; i++) {
        if ((i == 0 || data[i - 1] == '\n') && memcmp(data + i, key, sizeof key - 1) == 0) {
            const uint8_t *v = data + i + sizeof key - 1;
            size_t n = 0;
            while (v + n < data + size && v[n] != '\n' && v[n] != ' ' && v[n] != '\r' && v[n] != '\t')
                n++;
            for (k = 0; k < (size_t)n_laws; k++)
                if (strlen(laws[k].name) == n && memcmp(laws[k].name, v, n) == 0)
                    return &laws[k];
            break;
        }
    }
    return &laws[0];
}

void fuzz_one(const uint8_t *data, size_t size)
{
    const ctrl_adapter *c = law_of(data, size);
    const char *path = fuzz_input_path(data, size);
    lfjc_real *p = malloc((size_t)c->np * sizeof *p);
    char *err = malloc(ERRLEN);
    int i;
    if (p == NULL || err == NULL)
        abort();
    for (i = 0; i < c->np; i++)
        p[i] = (lfjc_real)NAN;   /* a gain the parser did not set stays NaN */
    if (gains_load(path, c, p, err, ERRLEN) == 0) {
        for (i = 0; i < c->np; i++)
            if (!isfinite(p[i]))
                fuzz_fail("%s: gain %d (%s) = %g accepted (lfjc_real of %d bytes)", c->name, i, c->param_names[i],
                          (double)p[i], (int)sizeof(lfjc_real));
    } else {
        fuzz_check_error(err, ERRLEN, "--gains: ");
    }
    free(err);
    free(p);
}
