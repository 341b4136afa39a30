#define _POSIX_C_SOURCE 200809L
#include "scenario.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int num(const char *tok, double *v)
{
    char *end;
    if (tok == NULL)
        return -1;
    errno = 0;
    *v = strtod(tok, &end);
    return end != tok && *end == '\0' && errno == 0 && isfinite(*v) ? 0 : -1;
}

#define FAIL(...)                                                                                  \
    do {                                                                                           \
        snprintf(err, errlen, __VA_ARGS__);                                                        \
        fclose(f);                                                                                 \
        return -1;                                                                                 \
    } while (0)

int scenario_load(const char *path, sim_scenario *s, char *err, size_t errlen)
{
    char line[4096];
    int lineno = 0, have_magic = 0, have_theta = 0, have_delay = 0;
    FILE *f = fopen(path, "r");
    memset(s, 0, sizeof *s);
    s->coulomb_velocity = 0.002;
    if (f == NULL) {
        snprintf(err, errlen, "--scenario: cannot read %s: %s", path, strerror(errno));
        return -1;
    }
    while (fgets(line, sizeof line, f) != NULL) {
        char *save = NULL, *key, *tok;
        lineno++;
        if (strchr(line, '\n') == NULL && !feof(f))
            FAIL("--scenario: %s:%d: line too long", path, lineno);
        key = strtok_r(line, " \t\r\n", &save);
        if (key == NULL || key[0] == '#')
            continue;
        if (!have_magic) {
            tok = strtok_r(NULL, " \t\r\n", &save);
            if (strcmp(key, "lfjc_fw_scenario") != 0 || tok == NULL || strcmp(tok, "1") != 0)
                FAIL("--scenario: %s:%d: not an lfjc_fw scenario file (written by lfjc run)", path, lineno);
            have_magic = 1;
        } else if (strcmp(key, "name") == 0 || strcmp(key, "sha256") == 0) {
            char *dst = key[0] == 'n' ? s->name : s->sha256;
            size_t cap = key[0] == 'n' ? sizeof s->name : sizeof s->sha256;
            tok = strtok_r(NULL, " \t\r\n", &save);
            if (tok == NULL || strlen(tok) >= cap)
                FAIL("--scenario: %s:%d: %s: missing or too long", path, lineno, key);
            memcpy(dst, tok, strlen(tok) + 1);
        } else if (strcmp(key, "delay") == 0) {
            if (num(strtok_r(NULL, " \t\r\n", &save), &s->delay) != 0 || s->delay < 0.0 || s->delay > 2.0)
                FAIL("--scenario: %s:%d: delay: not a number of samples in [0, 2]", path, lineno);
            have_delay = 1;
        } else if (strcmp(key, "theta") == 0) {
            int i;
            for (i = 0; i < LFJC_PLANT_NTHETA_F; i++)
                if (num(strtok_r(NULL, " \t\r\n", &save), &s->theta[i]) != 0 ||
                    (i < LFJC_PLANT_NTHETA && s->theta[i] <= 0.0) || s->theta[i] < 0.0)
                    FAIL("--scenario: %s:%d: theta: expected %d finite numbers (parameters > 0, "
                         "Coulomb forces >= 0)", path, lineno, LFJC_PLANT_NTHETA_F);
            if (strtok_r(NULL, " \t\r\n", &save) != NULL)
                FAIL("--scenario: %s:%d: theta: more than %d numbers", path, lineno, LFJC_PLANT_NTHETA_F);
            have_theta = 1;
        } else if (strcmp(key, "coulomb_velocity") == 0) {
            if (num(strtok_r(NULL, " \t\r\n", &save), &s->coulomb_velocity) != 0 || s->coulomb_velocity <= 0.0)
                FAIL("--scenario: %s:%d: coulomb_velocity: not a number > 0", path, lineno);
        } else if (strcmp(key, "noise_std") == 0) {
            if (num(strtok_r(NULL, " \t\r\n", &save), &s->noise_std) != 0 || s->noise_std < 0.0)
                FAIL("--scenario: %s:%d: noise_std: not a number >= 0", path, lineno);
        } else if (strcmp(key, "noise_seed") == 0) {
            double v;
            if (num(strtok_r(NULL, " \t\r\n", &save), &v) != 0 || v < 0.0 || v != floor(v) || v > 4e9)
                FAIL("--scenario: %s:%d: noise_seed: not an integer >= 0", path, lineno);
            s->noise_seed = (unsigned long)v;
        } else if (strcmp(key, "disturbance") == 0) {
            scn_disturbance d;
            const char *kind = strtok_r(NULL, " \t\r\n", &save);
            const char *shape = strtok_r(NULL, " \t\r\n", &save);
            if (s->n_dist >= SCN_MAX_DIST)
                FAIL("--scenario: %s:%d: more than %d disturbances", path, lineno, SCN_MAX_DIST);
            if (kind != NULL && strcmp(kind, "cart_force") == 0)
                d.kind = SCN_CART_FORCE;
            else if (kind != NULL && strcmp(kind, "joint_force") == 0)
                d.kind = SCN_JOINT_FORCE;
            else if (kind != NULL && strcmp(kind, "voltage") == 0)
                d.kind = SCN_VOLTAGE;
            else
                FAIL("--scenario: %s:%d: disturbance kind: cart_force, joint_force or voltage", path, lineno);
            if (shape != NULL && strcmp(shape, "step") == 0)
                d.shape = SCN_STEP;
            else if (shape != NULL && strcmp(shape, "ramp") == 0)
                d.shape = SCN_RAMP;
            else if (shape != NULL && strcmp(shape, "pulse") == 0)
                d.shape = SCN_PULSE;
            else
                FAIL("--scenario: %s:%d: disturbance shape: step, ramp or pulse", path, lineno);
            if (num(strtok_r(NULL, " \t\r\n", &save), &d.amplitude) != 0 ||
                num(strtok_r(NULL, " \t\r\n", &save), &d.time) != 0 ||
                num(strtok_r(NULL, " \t\r\n", &save), &d.duration) != 0 || d.time < 0.0 ||
                d.duration < 0.0 || (d.shape != SCN_STEP && d.duration <= 0.0))
                FAIL("--scenario: %s:%d: disturbance: AMPLITUDE TIME DURATION (time >= 0, "
                     "duration > 0 for a ramp or pulse)", path, lineno);
            s->dist[s->n_dist++] = d;
        } else {
            FAIL("--scenario: %s:%d: unknown key '%.40s'", path, lineno, key);
        }
    }
    if (ferror(f))
        FAIL("--scenario: cannot read %s", path);
    if (!have_magic || !have_theta || !have_delay)
        FAIL("--scenario: %s: needs the lfjc_fw_scenario line, delay and theta", path);
    fclose(f);
    return 0;
}

int scenario_disturbance(const sim_scenario *s, double t, double out[3])
{
    int i;
    out[0] = out[1] = out[2] = 0.0;
    for (i = 0; i < s->n_dist; i++) {
        const scn_disturbance *d = &s->dist[i];
        lfjc_real v;
        if (lfjc_disturbance_shape((int)d->shape, (lfjc_real)t, (lfjc_real)d->amplitude, (lfjc_real)d->time,
                                   (lfjc_real)d->duration, &v) != 0)
            return -1;
        out[d->kind] += (double)v;
    }
    return 0;
}
