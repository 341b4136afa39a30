"""Processor in the loop: the generated controller on an emulated Cortex-M4F (QEMU
mps2-an386) computes what the host computes.

The images are the session's (conftest.py, ``pil_images``), built once from the project's copy
of ``generated_c/``; that it is what the current config generates is tests/test_codegen.py's
drift check.
Sensing is ideal: the measurement sent to the MCU is the true plant state.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from lfjc.studies import pil
from lfjc.derive import CONTROLLERS, build_controller
from lfjc.io.logs import read_log
from lfjc.sim.metrics import compute_metrics
from lfjc.sim.simulate import ClosedLoop

_why = pil.missing_tools()
if _why:  # one line naming the packages; in CI (CI=true) a skip fails the run
    pytest.skip(_why, allow_module_level=True)

DURATION = 1.5      # s per run: both square (first jump at t = 0) and sine
LOOP_TOL = 1e-9     # m, m/s, V: double PIL vs the host simulation
ITAE_BOUND = 0.01   # the goal for the single-precision ITAE deviation
AGDI_SINGLE_BUDGET = 3000  # instructions per lfjc_agdi_step in single precision (goal)


@pytest.fixture(scope="module")
def trees(project_root, pil_images):
    return {"gen": project_root / "generated_c", "build": pil_images}


@pytest.fixture(scope="module")
def pil_run(cfg, trees):
    cache = {}

    def run(controller, precision, reference, duration=DURATION):
        key = (controller, precision, reference, duration)
        if key not in cache:
            cache[key] = pil.run_pil(cfg, controller, reference, duration, precision, build_dir=trees["build"],
                                     generated_dir=trees["gen"], build=False)
        return cache[key]
    return run


def _itae_xc(r):
    s = r.sim
    return compute_metrics(s.t, s.ref[:, 0], s.x[:, 0], s.x[:, 1], s.u)["itae_xc"]


@pytest.mark.parametrize("reference", ["square", "sine"])
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.slow
def test_double_pil_trajectory_equals_host_simulation(cfg, pil_run, controller, reference):
    res = pil_run(controller, "double", reference)
    host = ClosedLoop(cfg, build_controller(controller, cfg), "ideal").run_refs(res.sim.ref)
    for name, a, b in (("x", res.sim.x, host.x), ("u", res.sim.u, host.u), ("diag", res.sim.diag, host.diag)):
        err = float(np.abs(a - b).max())
        assert err <= LOOP_TOL, f"{controller}/{reference}: PIL {name} differs from lfjc.sim.simulate by {err:.3g} > {LOOP_TOL}"


@pytest.mark.parametrize("reference", ["square", "sine"])
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.slow
def test_single_pil_itae_close_to_double(pil_run, controller, reference):
    d, s = pil_run(controller, "double", reference), pil_run(controller, "single", reference)
    dev = abs(_itae_xc(s) / _itae_xc(d) - 1.0)
    print(f"{controller}/{reference}: single-precision ITAE x_c deviation from double {dev:.3e}")
    assert dev <= ITAE_BOUND, (f"{controller}/{reference}: single-precision ITAE deviates {dev:.3%} from double "
                               f"(bound {ITAE_BOUND:.0%}, goal 1%)")


def test_instruction_counts_are_exact_and_deterministic(cfg, trees, pil_run):
    a = pil_run("agdi", "single", "sine")
    b = pil.run_pil(cfg, "agdi", "sine", DURATION, "single", build_dir=trees["build"], generated_dir=trees["gen"],
                    build=False)
    assert np.array_equal(a.step_instructions, b.step_instructions), "instruction counts differ between two runs"
    # -icount shift=10 (1024 ns per instruction) against the 25 MHz SysTick: 25.6 ticks each.
    assert abs(a.ticks_per_instruction - 25.6) < 1e-4, f"ticks per instruction {a.ticks_per_instruction}"


def test_single_agdi_step_within_instruction_budget(pil_run):
    n = pil_run("agdi", "single", "square").step_instructions
    assert n.max() <= AGDI_SINGLE_BUDGET, \
        f"lfjc_agdi_step takes up to {n.max()} instructions (goal {AGDI_SINGLE_BUDGET})"


def test_images_fit_and_report_sizes(trees):
    for c in CONTROLLERS:
        for p in pil.PRECISIONS:
            sz = pil.image_size(pil.image_path(c, p, trees["build"]))
            assert 0 < sz["text"] <= 256 * 1024 and sz["data"] + sz["bss"] <= 48 * 1024, f"{c}/{p}: {sz}"


def test_cli_pil_writes_a_simulate_format_log(trees, tmp_path, monkeypatch, capsys):
    from lfjc.cli import main

    monkeypatch.setattr(pil, "GENERATED_DIR", trees["gen"])
    monkeypatch.setattr(pil, "BUILD_DIR", trees["build"])
    log = tmp_path / "pil.csv"
    rc = main(["pil", "--controller", "agdi", "--reference", "square", "--duration", "0.2", "--precision", "single",
               "--log", str(log)])
    assert rc == 0, capsys.readouterr().err
    cols = read_log(log)
    names = list(cols)
    assert names[:7] == ["t", "r", "x_c", "x_jc", "v_c", "v_jc", "u"] and names[-1] == "mcu_step_instructions", names
    assert len(cols["t"]) == 200
    assert "instructions" in capsys.readouterr().out


def test_qemu_is_killed_when_the_mcu_stops_answering(trees):
    with pytest.raises(pil.PilError, match="no answer"):
        with pil.McuSession(pil.image_path("lqr", "double", trees["build"]), timeout=0.5) as mcu:
            proc = mcu.proc
            os.write(mcu._tx, bytes(8))  # part of a frame: the image waits for the rest
            mcu._read_exact(mcu._reply_len, "serving a sample")
    assert proc.poll() is not None, "QEMU still running after a timeout"


def test_missing_toolchain_names_the_packages(monkeypatch):
    monkeypatch.setattr(pil.shutil, "which", lambda name: None)
    msg = pil.missing_tools()
    assert msg and "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm" in msg and "\n" not in msg
