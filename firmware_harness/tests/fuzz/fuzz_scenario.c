/* scenario_load (src/scenario.c) on the flat file of scenario.h. A file it accepts must hold
 * what the format declares: the magic line, a delay in [0, 2], theta of finite numbers
 * (parameters > 0, Coulomb forces >= 0), coulomb_velocity > 0, noise_std >= 0, an integer
 * noise_seed <= 4e9, at most SCN_MAX_DIST disturbances of a known kind and shape with finite
 * AMPLITUDE TIME DURATION (time >= 0, duration >= 0, > 0 for a ramp or pulse), and
 * NUL-terminated name and sha256; the disturbances it loaded then evaluate
 * (scenario_disturbance) without an error. A refused file gets a one-line message. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz.h"
#include "scenario.h"

#define ERRLEN 512

static const char *const dict[] = {
    "lfjc_fw_scenario", "lfjc_fw_scenario 1\n", "name", "sha256", "delay", "theta", "coulomb_velocity",
    "noise_std", "noise_seed", "disturbance", "cart_force", "joint_force", "voltage", "step", "ramp",
    "pulse", "disturbance cart_force step 1.0 0.5 0.0\n", "disturbance voltage ramp -1 0 1e-300\n",
    "disturbance joint_force pulse 1e308 0 1e308\n",
    "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855", NULL};

const fuzz_target fuzz_this = {"scenario", dict, 16384};

int fuzz_setup(void) { return 0; }

static void check_loaded(const sim_scenario *s)
{
    int i;
    if (memchr(s->name, '\0', sizeof s->name) == NULL || memchr(s->sha256, '\0', sizeof s->sha256) == NULL)
        fuzz_fail("name or sha256 not NUL-terminated");
    if (!(s->delay >= 0.0 && s->delay <= 2.0))
        fuzz_fail("delay %g outside [0, 2]", s->delay);
    for (i = 0; i < LFJC_PLANT_NTHETA_F; i++) {
        if (!isfinite(s->theta[i]) || s->theta[i] < 0.0 || (i < LFJC_PLANT_NTHETA && s->theta[i] <= 0.0))
            fuzz_fail("theta[%d] = %g accepted", i, s->theta[i]);
    }
    if (!isfinite(s->coulomb_velocity) || !(s->coulomb_velocity > 0.0))
        fuzz_fail("coulomb_velocity %g accepted", s->coulomb_velocity);
    if (!isfinite(s->noise_std) || !(s->noise_std >= 0.0))
        fuzz_fail("noise_std %g accepted", s->noise_std);
    if (s->noise_seed > 4000000000ul)
        fuzz_fail("noise_seed %lu accepted", s->noise_seed);
    if (s->n_dist < 0 || s->n_dist > SCN_MAX_DIST)
        fuzz_fail("n_dist %d", s->n_dist);
    for (i = 0; i < s->n_dist; i++) {
        const scn_disturbance *d = &s->dist[i];
        if (d->kind != SCN_CART_FORCE && d->kind != SCN_JOINT_FORCE && d->kind != SCN_VOLTAGE)
            fuzz_fail("disturbance %d: kind %d", i, (int)d->kind);
        if (d->shape != SCN_STEP && d->shape != SCN_RAMP && d->shape != SCN_PULSE)
            fuzz_fail("disturbance %d: shape %d", i, (int)d->shape);
        if (!isfinite(d->amplitude) || !isfinite(d->time) || !isfinite(d->duration) || d->time < 0.0 ||
            d->duration < 0.0 || (d->shape != SCN_STEP && !(d->duration > 0.0)))
            fuzz_fail("disturbance %d: amplitude %g time %g duration %g accepted", i, d->amplitude, d->time,
                      d->duration);
    }
    /* The loaded disturbances evaluate: before, at and after each one's window. */
    for (i = 0; i < s->n_dist; i++) {
        const double ts[3] = {s->dist[i].time * 0.5, s->dist[i].time, s->dist[i].time + s->dist[i].duration};
        int k;
        for (k = 0; k < 3; k++) {
            double out[3];
            if (scenario_disturbance(s, ts[k], out) != 0)
                fuzz_fail("scenario_disturbance(t = %g) failed on a loaded scenario", ts[k]);
        }
    }
}

void fuzz_one(const uint8_t *data, size_t size)
{
    const char *path = fuzz_input_path(data, size);
    sim_scenario *s = malloc(sizeof *s);   /* heap: an overrun of the struct is caught */
    char *err = malloc(ERRLEN);
    if (s == NULL || err == NULL)
        abort();
    if (scenario_load(path, s, err, ERRLEN) == 0)
        check_loaded(s);
    else
        fuzz_check_error(err, ERRLEN, "--scenario: ");
    free(err);
    free(s);
}
