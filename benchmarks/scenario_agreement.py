"""How closely the C virtual cart runs a scenario the simulator runs (tests/test_harness_scenario.py
asserts the bound): ``lfjc_fw --daq sim --scenario`` (built here, ``--log-precision full``)
against ``TwinLoop(...).run`` in memory, square wave, 10 s, max |dx| of both positions.

    .venv/bin/python benchmarks/scenario_agreement.py [--controller agdi] [--build-dir DIR] [--smoke]

``--build-dir``: a harness already built (``lfjc build``'s ``build/fw``) instead of building one
here; ``--smoke``: 0.3 s runs, so that a crash shows quickly.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from lfjc.hardware import harness
from lfjc.core.config import DEFAULT_CONFIG, load_config
from lfjc.derive import build_controller
from lfjc.io.logs import read_log
from lfjc.sim.scenario import SCENARIO_DIR, load_scenario
from lfjc.sim.twin import TwinLoop

from timing import smoke_mode  # benchmarks/timing.py

SCENARIOS = ("cart_force_step", "delay_half", "delay1", "friction", "mismatch", "joint_force_step",
             "voltage_offset_ramp")


def main(argv=None):
    smoke = smoke_mode()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="agdi")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--build-dir", type=Path, help="a built harness (default: build one in a temporary directory)")
    a = ap.parse_args(argv)
    if smoke:
        a.duration = 0.3
    cfg = load_config(DEFAULT_CONFIG)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        fw = a.build_dir or d / "fw"
        if a.build_dir is None:
            harness.build(build_dir=fw)
        worst = 0.0
        for name in SCENARIOS:
            sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
            scn, log = d / f"{name}.scn", d / f"{name}.csv"
            scn.write_text(harness.scenario_file_text(sc, cfg))
            assert harness.run(["--daq", "sim", "--controller", a.controller, "--reference", "square",
                                "--duration", repr(a.duration), "--log", str(log), "--fast", "--sensor",
                                sc.sensor, "--log-precision", "full", "--scenario", str(scn)],
                               build_dir=fw) == 0
            cols = read_log(log)
            res = TwinLoop(cfg, build_controller(a.controller, cfg), scenario=sc).run("square", a.duration)
            dx = max(np.abs(cols["y_x_c"] - res.x[:, 0]).max(), np.abs(cols["y_x_jc"] - res.x[:, 1]).max())
            worst = max(worst, dx)
            print(f"{name:22s} max |dx| = {dx:.2g} m")
        print(f"{'worst':22s} max |dx| = {worst:.2g} m")


if __name__ == "__main__":
    main()
