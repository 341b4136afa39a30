"""The one closed-loop sample (lfjc.sim.loop): the simulator and the twin paths reproduce the
logs written by the separate sample functions they replace (tests/data/loop_golden.npz,
written by tests/data/make_loop_golden.py before the consolidation), fractional delays
split the held command exactly, disturbances enter as generalized forces."""

from pathlib import Path

import numpy as np
import pytest

from lfjc.derive import build_controller
from lfjc.sim.simulate import ClosedLoop
from lfjc.sim.twin import TwinLoop, apply_twin_overlay, default_twin_overlay

GOLDEN = Path(__file__).parent / "data" / "loop_golden.npz"
D = 1.5


@pytest.fixture(scope="module")
def cfg():
    """The config the golden logs were written with (the defaults of 2026-12-13)."""
    from lfjc.core.config import PROJECT_ROOT, load_config
    return load_config(PROJECT_ROOT / "configs" / "tuning" / "defaults_2026-12-13.toml")


@pytest.fixture(scope="module")
def golden():
    return np.load(GOLDEN)


@pytest.mark.parametrize("name", ["lqr", "gdi", "agdi"])
def test_old_and_new_paths_agree(cfg, golden, name):
    law = build_controller(name, cfg)
    rig = apply_twin_overlay(cfg, default_twin_overlay())
    runs = {f"sim_{s}_{name}": ClosedLoop(cfg, law, s).run("square", D) for s in ("ideal", "rig")}
    for tag, c in (("twinrig", rig),
                   ("twindelay", cfg.replace("twin", computation_delay=True)),
                   ("twinnoise", cfg.replace("twin", noise_std=2e-5, quantization=True, mismatch_K_s=0.9))):
        runs[f"{tag}_{name}"] = TwinLoop(c, law).run("square", D)
    for key, r in runs.items():
        new = np.column_stack([r.x, r.u])
        err = np.max(np.abs(new - golden[key]))
        assert err <= 1e-12, (key, err)
