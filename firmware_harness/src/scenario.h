/* A plant scenario for the virtual cart (lfjc/sim/scenario.py), read from the flat file that
 * `lfjc run --scenario` writes (lfjc/hardware/harness.py, write_scenario_file):
 *
 *     lfjc_fw_scenario 1
 *     name NAME
 *     sha256 HEX                      the scenario TOML's SHA-256
 *     delay SAMPLES                   computation delay, 0 <= SAMPLES <= 2
 *     theta V1 ... V15                simulated plant: lfjc_plant_theta_names, coulomb_c, coulomb_jc
 *     coulomb_velocity V              m/s
 *     noise_std V                     m, Gaussian on both positions (rig sensing only)
 *     noise_seed N
 *     disturbance KIND SHAPE AMPLITUDE TIME DURATION   (any number up to SCN_MAX_DIST)
 *
 * KIND: cart_force | joint_force | voltage; SHAPE: step | ramp | pulse (as lfjc.sim.scenario). */
#ifndef LFJC_FW_SCENARIO_H
#define LFJC_FW_SCENARIO_H

#include <stddef.h>

#include "lfjc_plant.h"
#include "lfjc_scenario.h"

#define SCN_MAX_DIST 32

typedef enum { SCN_CART_FORCE = 0, SCN_JOINT_FORCE = 1, SCN_VOLTAGE = 2 } scn_kind;
/* The generated shapes' codes (lfjc_scenario.h, model/disturbance.py). */
typedef enum { SCN_STEP = LFJC_DIST_STEP, SCN_RAMP = LFJC_DIST_RAMP, SCN_PULSE = LFJC_DIST_PULSE } scn_shape;

typedef struct {
    scn_kind kind;
    scn_shape shape;
    double amplitude, time, duration;
} scn_disturbance;

typedef struct {
    char name[64];
    char sha256[65];
    double delay;
    double theta[LFJC_PLANT_NTHETA_F];
    double coulomb_velocity;
    double noise_std;
    unsigned long noise_seed;
    int n_dist;
    scn_disturbance dist[SCN_MAX_DIST];
} sim_scenario;

/* Reads and checks the file; returns 0, or -1 with a one-line message in err. */
int scenario_load(const char *path, sim_scenario *s, char *err, size_t errlen);
/* [cart force N, joint-cart force N, voltage offset V] at time t (held over the sample): the
 * generated shapes (lfjc_disturbance_shape) summed per kind in file order, as
 * lfjc.sim.scenario.Scenario.disturbance_samples does. Returns 0, or -1 if a shape fails. */
int scenario_disturbance(const sim_scenario *s, double t, double out[3]);

#endif
