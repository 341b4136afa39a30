"""One log schema: the simulator's and the harness's logs use lfjc.core.log_schema's names, units
and formats; the generated C header is emitted from the same definition; pre-schema harness
logs still read."""

import json
import re

import numpy as np
import pytest

from lfjc.core import log_schema
from lfjc.derive import build_controller
from lfjc.io.logs import log_metrics, read_log
from lfjc.core.project import GENERATED_DIR
from lfjc.io.logs import write_csv
from lfjc.sim.simulate import ClosedLoop


@pytest.fixture(scope="module")
def rig_run(cfg):
    return ClosedLoop(cfg, build_controller("lqr", cfg), "rig").run("square", 1.0)


def test_simulated_log_has_true_and_measured_columns_with_units(rig_run, tmp_path):
    path = tmp_path / "sim.csv"
    write_csv(rig_run, path, sidecar={})
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header[:7]) == log_schema.SIMULATED
    assert tuple(header[7:11]) == log_schema.MEASURED
    side = json.loads((tmp_path / "sim.csv.json").read_text())
    assert [c["name"] for c in side["columns"]] == header
    units = {c["name"]: c["unit"] for c in side["columns"]}
    assert units["t"] == "s" and units["x_c"] == "m" and units["y_v_jc"] == "m/s" and units["u"] == "V"
    cols = read_log(path)
    # the rig path measures whole encoder counts, the true state is not quantized
    assert not np.array_equal(cols["x_c"], cols["y_x_c"])
    np.testing.assert_allclose(cols["y_x_c"], rig_run.y[:, 0], rtol=5e-9, atol=0)
    np.testing.assert_allclose(cols["x_c"], rig_run.x[:, 0], rtol=5e-9, atol=0)


def test_numbers_use_the_schema_formats(rig_run, tmp_path):
    path = tmp_path / "sim.csv"
    write_csv(rig_run, path)
    lines = path.read_text().splitlines()[1:]
    digits = lambda cell: len(re.sub(r"[-+.]|e.*", "", cell).lstrip("0"))  # noqa: E731
    for line in lines[:200]:
        cells = line.split(",")
        assert digits(cells[0]) <= 17
        assert all(digits(c) <= 9 for c in cells[1:]), line
    full = tmp_path / "full.csv"
    write_csv(rig_run, full, precision="full")
    assert np.array_equal(read_log(full)["u"], rig_run.u)  # %.17g round-trips
    # 9 digits: within half a unit of the 9th digit (5e-9 relative)
    np.testing.assert_allclose(read_log(path)["u"], rig_run.u, rtol=5e-9, atol=0)
    # the file is smaller than with 17 digits
    assert path.stat().st_size < 0.8 * full.stat().st_size


def test_time_column_keeps_a_uniform_step_over_a_long_run(tmp_path):
    """A rate whose period is not a short decimal (1.5 kHz) after 1000 s: t is written as the
    exact double; at 9 digits its step would be off by more than 1e-3 of the period."""
    T_s = 1 / 1500
    t = np.arange(1_500_000, 1_500_010) * T_s
    back = np.array([float(log_schema.column("t").fmt % v) for v in t])
    assert np.array_equal(back, t)
    nine = np.array([float("%.9g" % v) for v in t])
    assert np.max(np.abs(np.diff(nine) / T_s - 1)) > 1e-3


def test_pre_schema_harness_log_reads_as_measured(tmp_path):
    f = tmp_path / "old.csv"
    f.write_text("t,r,x_c,x_jc,v_c,v_jc,u,k\n0,0.01,0.001,0.002,0,0,1,0\n0.001,0.01,0.001,0.002,0,0,1,0\n")
    cols = read_log(f)
    assert "x_c" not in cols and cols["y_x_c"][0] == 0.001 and cols["y_x_jc"][1] == 0.002
    assert log_metrics(cols)["itae_xjc"] > 0


def test_harness_layout_reads_and_metrics_use_measured_positions(tmp_path):
    f = tmp_path / "run.csv"
    f.write_text(",".join(log_schema.MEASURED_LAYOUT) + ",d\n"
                 + "".join(f"{k * 1e-3},0.01,0,0.002,0,0,1,nan\n" for k in range(100)))
    cols = read_log(f)
    assert log_schema.positions(cols) == ("y_x_c", "y_x_jc")
    from lfjc.sim.metrics import compute_metrics
    ref = compute_metrics(cols["t"], cols["r"], cols["y_x_c"], cols["y_x_jc"], cols["u"], square=False)
    assert log_metrics(cols, square=False)["itae_xjc"] == ref["itae_xjc"] > 0


def test_generated_header_is_the_schema():
    text = (GENERATED_DIR / "lfjc_log_schema.h").read_text()
    assert text == log_schema.c_header()
    names = re.findall(r'X\(\w+, "(\w+)", "([^"]*)"', text)
    assert [n for n, _ in names] == list(log_schema.MEASURED_LAYOUT + log_schema.HARNESS_TAIL)
    assert all(u == log_schema.COLUMNS[n].unit for n, u in names)
    assert f'"{",".join(n for n, _ in names)}"' in text
    assert (GENERATED_DIR / "single" / "lfjc_log_schema.h").read_text() == text
