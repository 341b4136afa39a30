/* Step-time benchmark of one generated controller (benchmarks/bench_codegen.py builds it with
 * -DLFJC_CTRL=<name> -DLFJC_CTRL_HEADER='"lfjc_<name>.h"' -DLFJC_CTRL_NDIAG=LFJC_<NAME>_NDIAG and likewise _NP, _P_DEFAULT).
 *
 * Inputs are a recorded 10 s closed loop on the generated plant (sine reference), replayed so
 * every step sees realistic, changing measurements. Time is taken per batch of BATCH steps
 * (clock overhead amortized); the median over batches is printed as JSON. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "lfjc_api.h"
#include "lfjc_plant.h"
#include LFJC_CTRL_HEADER

#define CAT3_(a, b, c) a##b##c
#define CAT3(a, b, c) CAT3_(a, b, c)
#define API(fn) CAT3(lfjc_, LFJC_CTRL, fn)
#define STR_(x) #x
#define STR(x) STR_(x)

#define NTRAJ 10000
#define BATCH 1000

static lfjc_meas Y[NTRAJ];
static lfjc_ref R[NTRAJ];

static double now_ns(clockid_t clock)
{
    struct timespec ts;
    clock_gettime(clock, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void record(void)
{
    lfjc_real x[4] = { 0, 0, 0, 0 }, u, diag[LFJC_CTRL_NDIAG];
    API(_state) s;
    const double w = 2 * 3.14159265358979323846 * (double)LFJC_REF_FREQUENCY;
    const double A = (double)LFJC_REF_AMPLITUDE;
    int k;
    for (k = 0; k < NTRAJ; ++k) {
        double t = k * (double)LFJC_T_S, sn = sin(w * t), cs = cos(w * t);
        R[k].r = (lfjc_real)(A * sn);
        R[k].r_d1 = (lfjc_real)(A * w * cs);
        R[k].r_d2 = (lfjc_real)(-A * w * w * sn);
        R[k].r_d3 = (lfjc_real)(-A * w * w * w * cs);
        R[k].r_d4 = (lfjc_real)(A * w * w * w * w * sn);
        Y[k].x_c = x[0]; Y[k].x_jc = x[1]; Y[k].v_c = x[2]; Y[k].v_jc = x[3];
        if (k == 0) API(_init)(&Y[0], &R[0], &s);
        API(_step)(&Y[k], &R[k], &s, &u, diag);
        lfjc_plant_step(x, u, x);
    }
}

/* Median of the per-batch mean step times, ns, on the monotonic clock; into *min the
 * fastest batch, into *cpu the median on this thread's CPU clock (which stops while the
 * thread is descheduled, so it shows the cost without the machine's other load). */
static double median_ns(int use_p, long steps, double *min, double *cpu)
{
    static const lfjc_real p[LFJC_CTRL_NP] = LFJC_CTRL_P_DEFAULT;
    long nb = steps / BATCH, b;
    double *t = malloc(sizeof(double) * (size_t)nb), *c = malloc(sizeof(double) * (size_t)nb), med;
    volatile lfjc_real sink = 0;
    lfjc_real u, diag[LFJC_CTRL_NDIAG];
    API(_state) s;
    long k = 0;
    int i;
    API(_init)(&Y[0], &R[0], &s);
    for (b = 0; b < nb; ++b) {
        double t0 = now_ns(CLOCK_MONOTONIC), c0 = now_ns(CLOCK_THREAD_CPUTIME_ID);
        for (i = 0; i < BATCH; ++i, ++k) {
            int j = (int)(k % NTRAJ);
            if (j == 0) API(_init)(&Y[0], &R[0], &s);
            if (use_p) API(_step_p)(&Y[j], &R[j], &s, &u, diag, p);
            else API(_step)(&Y[j], &R[j], &s, &u, diag);
            sink += u;
        }
        t[b] = (now_ns(CLOCK_MONOTONIC) - t0) / BATCH;
        c[b] = (now_ns(CLOCK_THREAD_CPUTIME_ID) - c0) / BATCH;
    }
    qsort(t, (size_t)nb, sizeof(double), cmp_double);
    med = t[nb / 2];
    *min = t[0];
    qsort(c, (size_t)nb, sizeof(double), cmp_double);
    *cpu = c[nb / 2];
    free(t);
    free(c);
    return med;
}

int main(int argc, char **argv)
{
    long steps = argc > 1 ? atol(argv[1]) : 1000000L;
    double baked, runtime, baked_min, runtime_min, baked_cpu, runtime_cpu;
    record();
    baked = median_ns(0, steps, &baked_min, &baked_cpu);
    runtime = median_ns(1, steps, &runtime_min, &runtime_cpu);
    printf("{\"controller\": \"%s\", \"steps\": %ld, \"ns_per_step\": %.2f, \"ns_per_step_p\": %.2f, "
           "\"ns_per_step_min\": %.2f, \"ns_per_step_p_min\": %.2f, "
           "\"ns_per_step_cpu\": %.2f, \"ns_per_step_p_cpu\": %.2f}\n",
           STR(LFJC_CTRL), steps, baked, runtime, baked_min, runtime_min, baked_cpu, runtime_cpu);
    return 0;
}
