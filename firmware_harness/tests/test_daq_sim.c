/* The virtual cart: zero-order hold between reads, encoder and DAC quantization on the
 * rig path, exact pass-through on the ideal path, and each fault as documented. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <string.h>

#include "daq.h"
#include "lfjc_api.h"
#include "lfjc_plant.h"
#include "test_util.h"

extern const daq_ops daq_sim_ops;

static daq_handle *open_sim(int ideal, daq_fault_kind kind, long step)
{
    daq_config c;
    daq_handle *h = NULL;
    memset(&c, 0, sizeof c);
    c.ideal_sensing = ideal;
    c.fault.kind = kind;
    c.fault.step = step;
    CHECK(daq_sim_ops.open(&c, &h) == 0 && h != NULL, "sim opens");
    return h;
}

static int same(const double x[4], const lfjc_real e[4])
{
    int i;
    for (i = 0; i < 4; i++)
        if (x[i] != (double)e[i])
            return 0;
    return 1;
}

static double dac(double u)
{
    const double lsb = 2.0 * LFJC_DAC_RANGE / ldexp(1.0, LFJC_DAC_BITS);
    return lsb * floor(u / lsb + 0.5);
}

int main(void)
{
    const daq_ops *o = &daq_sim_ops;
    int ok = 0, k;
    double x[4], pos[2];
    lfjc_real expect[4];
    int32_t counts[2], prev[2];
    daq_handle *h;

    /* Ideal: the plant sees the command exactly, the loop sees the true state. */
    h = open_sim(1, DAQ_FAULT_NONE, 0);
    CHECK(o->read_state(h, x) == 0 && x[0] == 0 && x[1] == 0 && x[2] == 0 && x[3] == 0,
          "starts at rest at the centre"); ok++;
    CHECK(o->write_volts(h, 1.2345678901) == 0, "write ok");
    memset(expect, 0, sizeof expect);
    lfjc_plant_step(expect, (lfjc_real)1.2345678901, expect);
    CHECK(o->read_state(h, x) == 0 && same(x, expect),
          "ideal: one lfjc_plant_step under the exact voltage"); ok++;
    /* No write: the voltage is held. */
    lfjc_plant_step(expect, (lfjc_real)1.2345678901, expect);
    CHECK(o->read_state(h, x) == 0 && same(x, expect), "voltage held between writes"); ok++;
    o->close(h);

    /* Rig: DAC-quantized voltage, counts = round(x / K_enc). */
    h = open_sim(0, DAQ_FAULT_NONE, 0);
    CHECK(o->read_encoders(h, counts) == 0 && counts[0] == 0 && counts[1] == 0, "zero counts at rest"); ok++;
    memset(expect, 0, sizeof expect);
    for (k = 0; k < 50; k++) {
        o->write_volts(h, 4.56789);
        lfjc_plant_step(expect, (lfjc_real)dac(4.56789), expect);
        o->read_encoders(h, counts);
    }
    CHECK(dac(4.56789) != 4.56789, "test voltage is not a DAC code");
    CHECK(counts[0] == (int32_t)floor(expect[0] / LFJC_ENCODER_M_PER_COUNT + 0.5) &&
              counts[1] == (int32_t)floor(expect[1] / LFJC_ENCODER_M_PER_COUNT + 0.5),
          "rig: counts of the DAC-driven plant (%d %d)", (int)counts[0], (int)counts[1]); ok++;
    CHECK(counts[0] > 100, "the cart moved under 4.6 V (%d counts)", (int)counts[0]); ok++;
    CHECK(dac(0.0) == 0.0 && dac(-3.0e-5) == 0.0, "0 V and sub-LSB commands are exactly 0 V"); ok++;
    o->close(h);

    /* read-error: one read fails, exactly at its step. */
    h = open_sim(0, DAQ_FAULT_READ_ERROR, 3);
    for (k = 0; k < 6; k++) {
        int rc = o->read_encoders(h, counts);
        CHECK((k == 3) == (rc != 0), "read-error@3: read %d rc %d", k, rc);
    }
    ok++;
    o->close(h);

    /* write-error: the write of sample 2 fails. */
    h = open_sim(0, DAQ_FAULT_WRITE_ERROR, 2);
    for (k = 0; k < 5; k++) {
        int rc = o->write_volts(h, 1.0);
        CHECK((k == 2) == (rc != 0), "write-error@2: write %d rc %d", k, rc);
    }
    ok++;
    o->close(h);

    /* sensor-stuck: from its step the counts repeat the last good value. */
    h = open_sim(0, DAQ_FAULT_SENSOR_STUCK, 20);
    memset(expect, 0, sizeof expect);
    for (k = 0; k < 60; k++) {
        o->write_volts(h, 5.0);
        o->read_encoders(h, counts);
        lfjc_plant_step(expect, (lfjc_real)dac(5.0), expect);
        if (k == 19)
            memcpy(prev, counts, sizeof prev);
        if (k >= 20)
            CHECK(counts[0] == prev[0] && counts[1] == prev[1], "stuck counts at %d", k);
    }
    ok++;
    CHECK(expect[0] > (double)(prev[0] + 100) * LFJC_ENCODER_M_PER_COUNT,
          "the cart behind the stuck encoder kept moving"); ok++;
    o->close(h);

    /* sensor-jump: +5 cm on the cart encoder from its step. */
    h = open_sim(0, DAQ_FAULT_SENSOR_JUMP, 2);
    o->read_encoders(h, counts);
    o->read_encoders(h, counts);
    CHECK(counts[0] == 0, "no jump before its step");
    o->read_encoders(h, counts);
    CHECK(counts[0] == (int32_t)floor(0.05 / LFJC_ENCODER_M_PER_COUNT + 0.5),
          "sensor-jump: +5 cm of counts at its step (%d)", (int)counts[0]); ok++;
    o->close(h);

    /* sensor-nan: the converted cart position becomes NaN from its step. */
    h = open_sim(0, DAQ_FAULT_SENSOR_NAN, 4);
    for (k = 0; k < 8; k++) {
        pos[0] = pos[1] = 0.001;
        o->tap_positions(h, k, pos);
        CHECK((k >= 4) == (isnan(pos[0]) != 0) && pos[1] == 0.001, "sensor-nan@4 at sample %d", k);
    }
    ok++;
    o->close(h);
    return tu_finish("test_daq_sim", ok);
}
