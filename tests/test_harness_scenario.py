"""Scenarios on the C virtual cart: ``lfjc run --daq sim --scenario FILE`` simulates the same
delay, mismatch, friction and disturbances as ``lfjc simulate --scenario FILE`` (the twin),
from generated code (``lfjc_plant_step_f``, ``lfjc_delay_line``, ``lfjc_disturbance_shape``)."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lfjc.hardware import harness
from lfjc.derive import build_controller
from lfjc.io.logs import read_log
from lfjc.sim.metrics import compute_metrics
from lfjc.sim.scenario import SCENARIO_DIR, load_scenario, parse_scenario
from lfjc.sim.twin import TwinLoop

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                reason="firmware tests need cmake and gcc")

DURATION = 10.0
TOL = 1e-12  # m (the runs agree to 4e-16 m: the same generated shapes and delay line, RK4 in C)


@pytest.fixture(scope="module")
def fw(harness_build_dir):
    """The session's harness build directory (conftest.py)."""
    return harness_build_dir


def _harness_run(fw, cfg, scenario, ctrl, ref, tmp_path, sensor=None):
    log = tmp_path / f"{ctrl}_{scenario.name}.csv"
    sc_file = tmp_path / f"{scenario.name}.scn"
    sc_file.write_text(harness.scenario_file_text(scenario, cfg))
    args = ["--daq", "sim", "--controller", ctrl, "--reference", ref, "--duration", repr(DURATION),
            "--log", str(log), "--fast", "--sensor", sensor or scenario.sensor, "--log-precision", "full",
            "--scenario", str(sc_file)]
    assert harness.run(args, build_dir=fw) == 0
    return read_log(log), json.loads((tmp_path / f"{log.name}.json").read_text())


CASES = [(c, "cart_force_step") for c in ("agdi", "gdi", "lqi", "lqr")] + [
    ("agdi", s) for s in ("delay_half", "delay1", "friction", "mismatch", "joint_force_step",
                          "voltage_offset_ramp")]


@pytest.mark.parametrize("ctrl,name", CASES)
@pytest.mark.slow
def test_virtual_cart_runs_the_scenario_the_simulator_runs(cfg, fw, tmp_path, ctrl, name):
    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    cols, side = _harness_run(fw, cfg, sc, ctrl, "square", tmp_path)
    res = TwinLoop(cfg, build_controller(ctrl, cfg), scenario=sc).run("square", DURATION)
    n = res.t.size
    assert cols["t"].size == n
    dx = max(np.abs(cols["y_x_c"] - res.x[:, 0]).max(), np.abs(cols["y_x_jc"] - res.x[:, 1]).max())
    assert dx <= TOL, f"{ctrl}/{name}: harness and simulation differ by {dx:.3g} m"
    fw_itae = compute_metrics(cols["t"], cols["r"], cols["y_x_c"], cols["y_x_jc"], cols["u"])["itae_xjc"]
    py_itae = compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u)["itae_xjc"]
    assert fw_itae == pytest.approx(py_itae, rel=1e-9)
    assert side["scenario"] == {"name": sc.name, "sha256": sc.sha256}


def test_the_scenario_changes_the_run(cfg, fw, tmp_path):
    """Not a vacuous agreement: the disturbance moves the cart away from the nominal run."""
    sc = load_scenario(SCENARIO_DIR / "cart_force_step.toml")
    nominal = load_scenario(SCENARIO_DIR / "nominal.toml")
    a, _ = _harness_run(fw, cfg, sc, "lqr", "square", tmp_path)
    b, _ = _harness_run(fw, cfg, nominal, "lqr", "square", tmp_path)
    k = int(3.0 / cfg.sampling.T_s)
    assert np.array_equal(a["y_x_c"][:k + 1], b["y_x_c"][:k + 1])  # the step starts at 3 s
    assert np.abs(a["y_x_c"] - b["y_x_c"]).max() > 1e-4


def _rig_without_noise():
    text = (SCENARIO_DIR / "rig.toml").read_text().replace("noise_std = 1.0e-5", "noise_std = 0.0")
    assert "noise_std = 0.0" in text
    return parse_scenario(text, "rig_no_noise.toml")


def test_rig_path_scenario_without_noise_agrees(cfg, fw, tmp_path):
    """Encoder counts, DAC step, one-sample delay, friction and mismatch on the rig path."""
    sc = _rig_without_noise()
    cols, _ = _harness_run(fw, cfg, sc, "lqr", "sine", tmp_path)
    res = TwinLoop(cfg, build_controller("lqr", cfg), scenario=sc).run("sine", DURATION)
    dy = max(np.abs(cols["y_x_c"] - res.y[:, 0]).max(), np.abs(cols["y_x_jc"] - res.y[:, 1]).max())
    assert dy <= TOL, f"measured positions differ by {dy:.3g} m"


def test_rig_noise_is_seeded_and_of_the_scenarios_size(cfg, fw, tmp_path):
    """Noise is not bit-equal with Python (another generator), but seeded and of the same
    distribution: the same seed gives the same run, another seed another one, and the ITAE
    stays near the simulator's."""
    sc = load_scenario(SCENARIO_DIR / "rig.toml")
    for d in "abc":
        (tmp_path / d).mkdir()
    a, _ = _harness_run(fw, cfg, sc, "lqr", "sine", tmp_path / "a")
    b, _ = _harness_run(fw, cfg, sc, "lqr", "sine", tmp_path / "b")
    c, _ = _harness_run(fw, cfg, sc.replace(noise_seed=sc.noise_seed + 1), "lqr", "sine", tmp_path / "c")
    quiet, _ = _harness_run(fw, cfg, _rig_without_noise(), "lqr", "sine", tmp_path)
    assert np.array_equal(a["y_x_c"], b["y_x_c"])
    assert not np.array_equal(a["y_x_c"], c["y_x_c"])
    assert not np.array_equal(a["y_x_c"], quiet["y_x_c"])
    res = TwinLoop(cfg, build_controller("lqr", cfg), scenario=sc).run("sine", DURATION)
    fw_itae = compute_metrics(a["t"], a["r"], a["y_x_c"], a["y_x_jc"], a["u"])["itae_xjc"]
    py_itae = compute_metrics(res.t, res.ref[:, 0], res.y[:, 0], res.y[:, 1], res.u)["itae_xjc"]
    assert fw_itae == pytest.approx(py_itae, rel=0.3)


def _lfjc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "lfjc.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("extra,needle", [
    (["--daq", "quanser", "--scenario", "cart_force_step"], "only the virtual cart"),
    (["--daq", "sim", "--sensor", "ideal", "--scenario", "cart_force_step"], "both given"),
])
def test_lfjc_run_refuses_a_scenario_it_cannot_simulate(tmp_path, extra, needle):
    p = _lfjc("run", *extra, "--controller", "lqr", "--reference", "square", "--duration", "1",
              "--log", str(tmp_path / "x.csv"), "--fast")
    assert p.returncode == 2 and needle in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert list(tmp_path.iterdir()) == []


def test_lfjc_fw_refuses_a_malformed_scenario_file(fw, tmp_path):
    bad = tmp_path / "bad.scn"
    for text, needle in (("name x\n", "not an lfjc_fw scenario"),
                         ("lfjc_fw_scenario 1\ndelay 3\n", "delay"),
                         ("lfjc_fw_scenario 1\ndelay 0\ntheta 1 2\n", "theta"),
                         ("lfjc_fw_scenario 1\ndelay 0\n", "needs")):
        bad.write_text(text)
        log = tmp_path / "x.csv"
        p = subprocess.run([str(fw / harness.BINARY), "--daq", "sim", "--controller", "lqr", "--reference",
                            "square", "--duration", "1", "--log", str(log), "--fast", "--scenario", str(bad)],
                           capture_output=True, text=True)
        assert p.returncode == 2 and needle in p.stderr, p.stderr
        assert not log.exists()


@pytest.mark.slow
def test_lfjc_run_scenario_agrees_with_lfjc_simulate_scenario(built_project, tmp_path):
    """The commands themselves: ``lfjc run --daq sim --fast --scenario`` (in a project whose
    harness ``lfjc build`` built, conftest.py) against ``lfjc simulate --scenario``,
    trajectories and ITAE."""
    sc = str(SCENARIO_DIR / "cart_force_step.toml")
    common = ["--controller", "agdi", "--reference", "square", "--duration", "10", "--scenario", sc]
    p = _lfjc("run", "--daq", "sim", "--fast", "--log", str(tmp_path / "run.csv"), *common, cwd=built_project)
    assert p.returncode == 0, p.stderr
    p = _lfjc("simulate", "--out", str(tmp_path / "sim.csv"), "--json", *common, cwd=built_project)
    assert p.returncode == 0, p.stderr
    sim_metrics = json.loads(p.stdout)
    run, sim = read_log(tmp_path / "run.csv"), read_log(tmp_path / "sim.csv")
    # both logs hold 9 significant digits (lfjc.core.log_schema): |x| < 0.3 m, so within 1.5e-9 m
    for k in ("x_c", "x_jc"):
        assert np.abs(run[f"y_{k}"] - sim[k]).max() <= 1.5e-9
    m = compute_metrics(run["t"], run["r"], run["y_x_c"], run["y_x_jc"], run["u"], square=True)
    assert m["itae_xjc"] == pytest.approx(sim_metrics["itae_xjc"], rel=1e-7)
    side = json.loads((tmp_path / "run.csv.json").read_text())
    assert side["scenario"]["name"] == "cart_force_step" and side["sensor"] == "ideal"
