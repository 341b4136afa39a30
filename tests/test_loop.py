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


# The golden logs were computed on another machine, with gains and filter coefficients
# derived there in double precision. A double-precision derivation is off its exact
# (extended precision) value by about 1e-12 relative: 6.6e-13 for this config's LQR gain
# here (|K_double - K_exact| / |K|, derive/lqr.py), and the golden's LQR log is as far from
# the exact gains' log as a 1.5e-12 change of the gains would move it. REL_CONSTANTS bounds
# that with a factor of about 3 (a change of the loop, 1e-9 and up, stays far above it).
REL_CONSTANTS = 5e-12
EPS = 1e-8  # the relative change of every gain that measures the run's sensitivity to them


def _runs(cfg, law, name):
    rig = apply_twin_overlay(cfg, default_twin_overlay())
    runs = {f"sim_{s}_{name}": ClosedLoop(cfg, law, s).run("square", D) for s in ("ideal", "rig")}
    for tag, c in (("twinrig", rig),
                   ("twindelay", cfg.replace("twin", computation_delay=True)),
                   ("twinnoise", cfg.replace("twin", noise_std=2e-5, quantization=True, mismatch_K_s=0.9))):
        runs[f"{tag}_{name}"] = TwinLoop(c, law).run("square", D)
    return {k: np.column_stack([r.x, r.u]) for k, r in runs.items()}


@pytest.mark.parametrize("name", ["lqr", "gdi", "agdi"])
@pytest.mark.slow
def test_old_and_new_paths_agree(cfg, golden, name):
    """Each log equals its golden to ``max(1e-12, S * REL_CONSTANTS)``, with S the largest
    change of the log per relative change of the law's gains, measured here (the closed
    loop's conditioning with respect to its constants). Runs through the encoder
    quantization are discontinuous in the constants: where a change of EPS crosses no count,
    S is 0 and the bound 1e-12."""
    law = build_controller(name, cfg)
    runs = _runs(cfg, law, name)
    moved = _runs(cfg, law.with_params(np.asarray(law.p) * (1 + EPS)), name)
    for key, new in runs.items():
        tol = max(1e-12, np.max(np.abs(moved[key] - new)) / EPS * REL_CONSTANTS)
        err = np.max(np.abs(new - golden[key]))
        assert err <= tol, (key, err, tol)
