/* Virtual cart: the generated plant (lfjc_plant_step) behind the DAQ interface.
 *
 * Timing model: the voltage written at sample k is held (zero-order hold) and the plant
 * advances one T_s when sample k+1 is read, so a skipped write keeps the old voltage as
 * a real DAC would. Rig sensing returns integer encoder counts and quantizes the DAC
 * output; ideal sensing returns the exact state and passes the voltage through. */
#define _POSIX_C_SOURCE 200809L
#include "daq.h"
#include "daq_sim.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "lfjc_api.h"
#include "lfjc_plant.h"
#include "lfjc_scenario.h"
#include "lfjc_sensor.h"

/* Sensor jump: a slipped encoder, +5 cm on the cart. Below the position limit on
 * purpose, so only the plausibility check can catch it. */
#define SIM_JUMP_M 0.05

enum { SIM_ERR_READ = -1, SIM_ERR_WRITE = -2, SIM_ERR_PLANT = -3, SIM_ERR_NOMEM = -4 };

struct daq_handle {
    lfjc_real x[4];    /* true plant state */
    double u_held;     /* volts on the (simulated) motor */
    long reads;        /* samples read so far: the index of the next sample */
    long writes;       /* write calls so far (the shutdown write counts too) */
    int ideal;
    daq_fault fault;
    int have_last;
    int32_t last_counts[2];
    double last_state[4];
    /* Scenario (NULL: nominal lfjc_plant_step, no delay). */
    const sim_scenario *sc;
    lfjc_real theta_f[LFJC_PLANT_NTHETA_F];
    lfjc_real held[LFJC_DELAY_NHOLD]; /* the delay line's storage: c_{k-1}, c_{k-2} */
    unsigned long long rng; /* noise generator state (splitmix64) */
    int have_spare;
    double spare;      /* second Box-Muller deviate */
};

static const sim_scenario *next_scenario;
static long latency_step, latency_us, latency_every = 1;

void daq_sim_set_latency(long step, long us, long every)
{
    latency_step = step;
    latency_us = us;
    latency_every = every < 1 ? 1 : every;
}

void daq_sim_set_scenario(const sim_scenario *s)
{
    next_scenario = s;
}

/* splitmix64, then Box-Muller: N(0, 1) deviates. The same distribution as the Python
 * twin's noise (numpy's generator), not the same numbers. */
static double uniform01(daq_handle *h)
{
    unsigned long long z = (h->rng += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    z ^= z >> 31;
    return ((double)(z >> 11) + 0.5) * (1.0 / 9007199254740992.0); /* in (0, 1) */
}

static double gauss(daq_handle *h)
{
    double u1, u2, r;
    if (h->have_spare) {
        h->have_spare = 0;
        return h->spare;
    }
    u1 = uniform01(h);
    u2 = uniform01(h);
    r = sqrt(-2.0 * log(u1));
    h->spare = r * sin(6.283185307179586 * u2);
    h->have_spare = 1;
    return r * cos(6.283185307179586 * u2);
}

static int sim_open(const daq_config *cfg, daq_handle **out)
{
    daq_handle *h = calloc(1, sizeof *h);
    *out = NULL;
    if (h == NULL)
        return SIM_ERR_NOMEM;
    h->ideal = cfg->ideal_sensing;
    h->fault = cfg->fault;
    h->sc = next_scenario;
    if (h->sc != NULL) {
        int i;
        for (i = 0; i < LFJC_PLANT_NTHETA_F; i++)
            h->theta_f[i] = (lfjc_real)h->sc->theta[i];
        h->rng = (unsigned long long)h->sc->noise_seed;
    }
    *out = h; /* state and u_held are 0: at rest at the centre, 0 V */
    return 0;
}

static int fault_active(const daq_handle *h, daq_fault_kind kind, long k)
{
    return h->fault.kind == kind && k >= h->fault.step;
}

/* One period of a scenario's plant from sample j to j + 1 (lfjc/sim/loop.py, loop_sample): the
 * command in effect at j joins the generated delay line (lfjc_delay_line, from
 * model/delay.py), which says which held command the plant sees for how long; the
 * disturbance d(t_j) (lfjc_disturbance_shape, model/disturbance.py) is held over the
 * period. Only the line's storage is kept here. */
static int advance_scenario(daq_handle *h, long j)
{
    const sim_scenario *s = h->sc;
    double d[3];
    lfjc_real forces[2], u[2], dt[2];
    const lfjc_real vs = (lfjc_real)s->coulomb_velocity;
    int i;
    if (lfjc_delay_line((lfjc_real)h->u_held, h->held, (lfjc_real)s->delay, h->held, u, dt) != 0 ||
        scenario_disturbance(s, (double)j * LFJC_T_S, d) != 0)
        return -1;
    forces[0] = (lfjc_real)d[0];
    forces[1] = (lfjc_real)d[1];
    for (i = 0; i < 2; i++) /* a segment of no length would leave the state as it is */
        if (dt[i] > 0 && lfjc_plant_step_f(h->x, (lfjc_real)(u[i] + d[2]), h->theta_f, forces, dt[i],
                                           vs, h->x) != 0)
            return -1;
    return 0;
}

/* Advances the plant to the sample about to be read; returns its index or < 0. */
static long advance(daq_handle *h)
{
    long k = h->reads;
    if (k > 0 && h->sc != NULL) {
        if (advance_scenario(h, k - 1) != 0)
            return SIM_ERR_PLANT;
    } else if (k > 0) {
        lfjc_real next[4];
        if (lfjc_plant_step(h->x, (lfjc_real)h->u_held, next) != 0)
            return SIM_ERR_PLANT;
        memcpy(h->x, next, sizeof next);
    }
    h->reads++;
    return k;
}

/* The generated encoder (lfjc_encoder_counts, from model/sensor.py), then the count's
 * integer type: clamped to int32 (a position that far out is past every limit anyway). */
static void to_counts(const lfjc_real x[2], int32_t counts[2])
{
    lfjc_real c[2];
    int i;
    lfjc_encoder_counts(x, c);
    for (i = 0; i < 2; i++)
        counts[i] = (double)c[i] > INT32_MAX ? INT32_MAX
                    : (double)c[i] < INT32_MIN ? INT32_MIN : (int32_t)c[i];
}

static int sim_read_encoders(daq_handle *h, int32_t counts[2])
{
    long k = advance(h);
    if (k < 0)
        return (int)k;
    if (h->fault.kind == DAQ_FAULT_READ_ERROR && k == h->fault.step)
        return SIM_ERR_READ;
    if (fault_active(h, DAQ_FAULT_SENSOR_STUCK, k) && h->have_last) {
        counts[0] = h->last_counts[0];
        counts[1] = h->last_counts[1];
        return 0;
    }
    if (h->sc != NULL && h->sc->noise_std > 0.0) {
        /* Position noise before the encoder (lfjc/sim/loop.py: pos = x + n, then counts). */
        lfjc_real noisy[2];
        noisy[0] = (lfjc_real)((double)h->x[0] + h->sc->noise_std * gauss(h));
        noisy[1] = (lfjc_real)((double)h->x[1] + h->sc->noise_std * gauss(h));
        to_counts(noisy, counts);
    } else {
        to_counts(h->x, counts);
    }
    if (fault_active(h, DAQ_FAULT_SENSOR_JUMP, k)) {
        const lfjc_real jump[2] = {(lfjc_real)SIM_JUMP_M, 0};
        int32_t dj[2];
        to_counts(jump, dj);
        counts[0] += dj[0];
    }
    h->last_counts[0] = counts[0];
    h->last_counts[1] = counts[1];
    h->have_last = 1;
    return 0;
}

static int sim_read_state(daq_handle *h, double x[4])
{
    long k = advance(h);
    int i;
    if (k < 0)
        return (int)k;
    if (h->fault.kind == DAQ_FAULT_READ_ERROR && k == h->fault.step)
        return SIM_ERR_READ;
    if (fault_active(h, DAQ_FAULT_SENSOR_STUCK, k) && h->have_last) {
        memcpy(x, h->last_state, sizeof h->last_state);
        return 0;
    }
    for (i = 0; i < 4; i++)
        x[i] = (double)h->x[i];
    if (fault_active(h, DAQ_FAULT_SENSOR_JUMP, k))
        x[0] += SIM_JUMP_M;
    /* Finite, so the supervisor lets it through (it bounds positions, not velocities);
     * only the controller's own finite guard can catch what it does to the law. */
    if (fault_active(h, DAQ_FAULT_VELOCITY_HUGE, k))
        x[3] = sizeof(lfjc_real) == sizeof(float) ? (double)FLT_MAX : DBL_MAX;
    memcpy(h->last_state, x, sizeof h->last_state);
    h->have_last = 1;
    return 0;
}

/* NaN cannot travel as an integer count, so the sensor-nan fault corrupts the
 * converted position instead, as a broken conversion or a bad DMA buffer would. */
static void sim_tap_positions(daq_handle *h, long k, double pos[2])
{
    if (fault_active(h, DAQ_FAULT_SENSOR_NAN, k))
        pos[0] = NAN;
}

static int sim_write_volts(daq_handle *h, double volts)
{
    long n = h->writes++;
    if (latency_us > 0 && n >= latency_step && (n - latency_step) % latency_every == 0) {
        struct timespec d;
        d.tv_sec = latency_us / 1000000L;
        d.tv_nsec = (latency_us % 1000000L) * 1000L;
        while (nanosleep(&d, &d) != 0 && errno == EINTR)
            ;
    }
    if (h->fault.kind == DAQ_FAULT_WRITE_ERROR && n == h->fault.step)
        return SIM_ERR_WRITE;
    if (h->fault.kind == DAQ_FAULT_WRITE_ERROR_STICKY && n >= h->fault.step)
        return SIM_ERR_WRITE;
    if (!isfinite(volts))
        return SIM_ERR_WRITE;
    /* The generated DAC (lfjc_dac_output, from model/sensor.py). Ideal sensing:
     * saturation only (a no-op for clamped commands), so the plant sees exactly what the
     * controller returned. */
    {
        lfjc_real v;
        if (h->ideal)
            lfjc_dac_saturate((lfjc_real)volts, &v);
        else
            lfjc_dac_output((lfjc_real)volts, &v);
        h->u_held = (double)v;
    }
    return 0;
}

/* The virtual cart has no hardware watchdog; a dead process stops the plant too. */
static int sim_watchdog_arm(daq_handle *h, double timeout_s, double expiration_volts)
{
    (void)h;
    (void)timeout_s;
    (void)expiration_volts;
    return 0;
}

static int sim_watchdog_reload(daq_handle *h)
{
    (void)h;
    return 0;
}

static void sim_close(daq_handle *h)
{
    if (h == NULL)
        return;
    h->u_held = 0.0;
    free(h);
}

static void sim_describe_error(daq_handle *h, int err, char *buf, size_t len)
{
    const char *what;
    (void)h;
    switch (err) {
    case SIM_ERR_READ: what = "simulated encoder read error (fault injection)"; break;
    case SIM_ERR_WRITE: what = "simulated analog write error (fault injection or non-finite volts)"; break;
    case SIM_ERR_PLANT: what = "lfjc_plant_step failed"; break;
    case SIM_ERR_NOMEM: what = "out of memory"; break;
    default: what = "unknown virtual cart error"; break;
    }
    snprintf(buf, len, "%s", what);
}

const daq_ops daq_sim_ops = {
    "sim",
    DAQ_CAP_UNPACED | DAQ_CAP_FAULTS,
    NULL,
    sim_open,
    sim_read_encoders,
    sim_read_state,
    sim_tap_positions,
    sim_write_volts,
    sim_watchdog_arm,
    sim_watchdog_reload,
    sim_close,
    sim_describe_error,
    NULL, /* estop_tripped: the virtual cart has no switches */
    NULL, /* emergency_zero: a dead process stops the virtual cart too */
    NULL, /* paced_by_device: the host paces the virtual cart */
    NULL,
};
