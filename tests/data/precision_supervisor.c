/* Runs the shared supervisor (firmware_harness/src/supervisor.c, included here; built once
 * in double and once with -DLFJC_SUP_SINGLE, as the STM32 images build it) over the samples
 * read from stdin, against the single-precision generated code (float measurements and
 * commands, as on the board). tests/test_board_precision.py compares the two outputs. Build with -I firmware_harness/src
 * -I generated_c/single and the generated lfjc_plant sources (the braking zone's coasting).
 *
 * Input, one per line:
 *   init                        sup_init (T_s = LFJC_T_S) with the board's rig checks
 *   info                        prints "info COAST_M_PER_MPS MAX_STEP_M STALL_SAMPLES"
 *   skip N                      sup_note_skipped(N)
 *   limit V                     sup_limit_voltage(V)
 *   m X_C X_JC V_C V_JC         sup_check_measurement; prints "m CAUSE"
 *   c RC U                      sup_check_command;     prints "c CAUSE U_OUT MEAN_SQUARE"
 *   sq                          (single only) sup_square against the double product on every
 *                               positive finite float; prints "sq MISMATCHES"
 * Numbers are C99 hexadecimal or decimal; values are printed as hexadecimal doubles. */
#include <stdio.h>
#include <string.h>

#include "supervisor.c"

static int estop_open(void *ctx)
{
    (void)ctx;
    return 0;
}

int main(void)
{
    const sup_extras rig = {1, 1.5, 6.0, 10.0, estop_open, NULL};
    supervisor s;
    char op[16];
    sup_configure(&rig);
    sup_init(&s, LFJC_T_S);
    while (scanf("%15s", op) == 1) {
        if (strcmp(op, "init") == 0) {
            sup_init(&s, LFJC_T_S);
        } else if (strcmp(op, "info") == 0) {
            printf("info %a %a %ld\n", s.coast_m_per_mps, s.max_step_m, s.stall_samples);
        } else if (strcmp(op, "skip") == 0) {
            long n;
            if (scanf("%ld", &n) != 1)
                return 2;
            sup_note_skipped(&s, n);
        } else if (strcmp(op, "limit") == 0) {
            double v;
            if (scanf("%lf", &v) != 1)
                return 2;
            sup_limit_voltage(&s, v);
        } else if (strcmp(op, "m") == 0) {
            float v[4];
            lfjc_meas y;
            if (scanf("%f %f %f %f", &v[0], &v[1], &v[2], &v[3]) != 4)
                return 2;
            y.x_c = v[0];
            y.x_jc = v[1];
            y.v_c = v[2];
            y.v_jc = v[3];
            printf("m %d\n", (int)sup_check_measurement(&s, &y));
        } else if (strcmp(op, "c") == 0) {
            int rc;
            float u;
            sup_real out;
            fw_cause c;
            if (scanf("%d %f", &rc, &u) != 2)
                return 2;
            c = sup_check_command(&s, rc, (sup_real)u, &out);
            printf("c %d %a %a\n", (int)c, (double)out, s.mean_square);
        } else if (strcmp(op, "sq") == 0) {
#ifdef LFJC_SUP_SINGLE
            unsigned long bad = 0;
            uint32_t w;
            for (w = 0; w < 0x7F800000u; w++) {
                float u;
                double a, b;
                memcpy(&u, &w, sizeof u);
                a = sup_square(u);
                b = (double)u * (double)u;
                bad += memcmp(&a, &b, sizeof a) != 0;
            }
            printf("sq %lu\n", bad);
#else
            printf("sq 0\n");
#endif
        } else {
            return 2;
        }
    }
    return 0;
}
