"""The firmware harness: its C tests (ctest) pass, and the generated loop it runs on the
virtual cart agrees with the Python simulation of the same law."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lfjc.hardware import harness
from lfjc.derive import CONTROLLERS, build_controller
from lfjc.io.logs import log_metrics, read_log
from lfjc.sim.metrics import compute_metrics
from lfjc.sim.simulate import ClosedLoop

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                reason="firmware tests need cmake and gcc: apt-get install cmake gcc")


@pytest.fixture(scope="module")
def fw_build(harness_build_dir, harness_binary):
    """The session's harness build (conftest.py), built once."""
    return harness_build_dir, harness_binary


@pytest.mark.slow
def test_ctest_suite_passes(fw_build):
    d, _ = fw_build
    # Several C tests pace real 1 ms cycles against a 50 ms watchdog (the rig check over the
    # HIL test double, paced and board-clocked runs). A shared virtual machine is sometimes
    # descheduled for longer than that; such a test then fails as on a stalled rig. A failed
    # test is run once more (a deterministic failure fails both times).
    p = subprocess.run(["ctest", "--test-dir", str(d), "--output-on-failure", "-j2", "--repeat", "until-pass:2"],
                       capture_output=True, text=True, timeout=900)
    tail = "\n".join(p.stdout.strip().splitlines()[-15:])
    assert p.returncode == 0, f"ctest failed:\n{tail}\n{p.stderr[-2000:]}"
    assert "100% tests passed" in p.stdout, tail


def _run_fw(binary, tmp_path, ctrl, ref, sensor, duration, extra=()):
    log = tmp_path / f"{ctrl}_{ref}_{sensor}.csv"
    p = subprocess.run([str(binary), "--daq", "sim", "--controller", ctrl, "--reference", ref, "--duration",
                        str(duration), "--log", str(log), "--fast", "--sensor", sensor, *extra],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return log


@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.slow
def test_fast_ideal_run_matches_python_simulation(cfg, fw_build, tmp_path, ctrl):
    _, binary = fw_build
    # %.17g: the 9-digit schema format would itself differ from the simulation by up to 5e-9 V.
    log = _run_fw(binary, tmp_path, ctrl, "sine", "ideal", 10.0, ("--log-precision", "full"))
    cols = read_log(log)
    res = ClosedLoop(cfg, build_controller(ctrl, cfg), "ideal").run("sine", 10.0)
    n = res.t.size
    assert cols["t"].size == n == 10000, (cols["t"].size, n)
    dx = max(np.max(np.abs(cols[k][:n] - res.x[:n, i])) for i, k in enumerate(("y_x_c", "y_x_jc", "y_v_c", "y_v_jc")))
    assert dx <= 1e-9, f"{ctrl}: harness and Python trajectories differ by {dx:.3e}"
    assert np.max(np.abs(cols["u"][:n] - res.u[:n])) <= 1e-9
    side = json.loads((tmp_path / f"{log.name}.json").read_text()) if (tmp_path / f"{log.name}.json").exists() \
        else json.loads(log.with_suffix(".json").read_text())
    assert side["last_voltage"] == 0.0 and side["exit_reason"]
    # the schema's columns with their units, in CSV order (lfjc.core.log_schema)
    assert [c["name"] for c in side["columns"]] == list(cols)
    assert {c["name"]: c["unit"] for c in side["columns"]}["y_v_c"] == "m/s"


@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.parametrize("ref", ("square", "sine"))
@pytest.mark.slow
def test_rig_sensing_itae_within_one_percent_of_python(cfg, fw_build, tmp_path, ctrl, ref):
    _, binary = fw_build
    fw = log_metrics(read_log(_run_fw(binary, tmp_path, ctrl, ref, "rig", 10.0)), square=(ref == "square"))
    res = ClosedLoop(cfg, build_controller(ctrl, cfg), "rig").run(ref, 10.0)
    # The harness logs what it measured (encoder positions), so compare with what the
    # simulated controller measured, not the simulator's true state.
    py = compute_metrics(res.t, res.ref[:, 0], res.y[:, 0], res.y[:, 1], res.u)
    for k in ("itae_xc", "itae_xjc"):
        # The requirement is 1 %; the same generated arithmetic gives far closer agreement.
        assert fw[k] == pytest.approx(py[k], rel=1e-6), f"{ctrl}/{ref} {k}: harness {fw[k]:.9g}, Python {py[k]:.9g}"


def test_lfjc_run_refuses_a_config_generated_c_was_not_made_from(tmp_path, default_text):
    other = tmp_path / "other.toml"
    other.write_text(default_text.replace("K_s = 363.0", "K_s = 400.0"))
    p = subprocess.run([sys.executable, "-m", "lfjc.cli", "run", "--daq", "sim", "--controller", "agdi",
                        "--reference", "sine", "--duration", "1", "--log", str(tmp_path / "x.csv"), "--config",
                        str(other)], capture_output=True, text=True)
    assert p.returncode == 2 and "lfjc codegen --config" in p.stderr, p.stderr
    assert not (tmp_path / "x.csv").exists()
