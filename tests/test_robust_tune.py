"""The robust tuner (lfjc.studies.robust_tune, `lfjc tune --margin-constraints`): its symbolic
|1 + L| is lfjc.studies.margins' loop, its result meets the margin targets on its samples, and bad
input is one line."""

import json

import numpy as np
import pytest

from lfjc.cli import main
from lfjc.core.config import load_config
from lfjc.derive import build_controller
from lfjc.studies.margins import build_loop, margins
from lfjc.studies.robust_tune import (GRID_MARGIN_PAD, RigLoopStability, config_of, frequency_grid,
                              modulus_function, robust_tune, samples, shape_parameterization)
from lfjc.studies.tune import TuneError, bandwidth_scaled

PREVIOUS = "configs/tuning/defaults_2026-12-13.toml"


def _one_line_error(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, f"exit code {rc}, stderr: {err}"
    assert err.startswith("lfjc: error: ") and "\n" not in err, err
    return err


@pytest.mark.parametrize("name", ["lqr", "gdi", "agdi"])
@pytest.mark.slow
def test_symbolic_modulus_equals_lfjc_margins(cfg, name):
    """|1 + L| and |2 + L| of the CasADi expression, at gains away from the config's (the
    shape factors change every tuned gain), equal build_loop's frequency response of the
    controller built from the changed config, around two sampled plants; and the minimum
    on a fine grid around lfjc.studies.margins' modulus-margin frequency is its modulus margin."""
    law = build_controller(name, cfg)
    shape = shape_parameterization(cfg, law)
    factors = np.linspace(0.8, 1.25, len(shape.names))
    tuned = config_of(cfg, shape, factors)
    law_t = build_controller(name, tuned)
    p = np.array(shape.p(factors)).ravel()
    np.testing.assert_allclose(p, law_t.p, rtol=1e-9)
    pcs = [s[0] for s in samples(cfg, 1, seed=3)]
    w = frequency_grid(cfg.sampling.T_s, 40)
    m1, m2 = (np.array(a) for a in modulus_function(cfg, law, pcs, w)(p))
    for i, pc in enumerate(pcs):
        loop = build_loop(config_of(pc, shape, factors), law_t, "rig", 1)
        Lw = loop.response(w)
        np.testing.assert_allclose(m1[:, i], np.abs(1 + Lw), rtol=1e-9)
        np.testing.assert_allclose(m2[:, i], np.abs(2 + Lw), rtol=1e-9)
        m = margins(loop)
        fine = 2 * np.pi * m["modulus_margin_hz"] * np.linspace(0.8, 1.2, 401)
        fine = fine[fine <= np.pi / cfg.sampling.T_s]
        mm = float(np.array(modulus_function(cfg, law, [pc], fine)(p)[0]).min())
        assert mm == pytest.approx(m["modulus_margin"], abs=1e-5)
    radii = RigLoopStability(cfg, law, pcs).radii(p)
    np.testing.assert_allclose(radii, [build_loop(config_of(pc, shape, factors), law_t, "rig", 1).spectral_radius()
                                       for pc in pcs], rtol=1e-10)


@pytest.mark.slow
def test_tiny_budget_result_meets_the_margins_on_its_samples(cfg):
    r = robust_tune(cfg, "gdi", n=1, max_iter=3, duration=0.5, backend="vm")
    assert r.n_samples == 2 and r.iterations <= 3
    assert r.worst["met"] and r.worst["stable"]
    assert r.worst["modulus_margin"] >= 0.5 and r.worst["delay_margin_samples"] >= 1
    assert r.worst["gain_margin_up_db"] >= 6 and r.worst["gain_margin_down_db"] >= 6
    if r.backoff == 1.0:  # IPOPT's best feasible iterate: the grid constraints hold
        assert r.min_mod1 >= 0.5 + GRID_MARGIN_PAD - 1e-9 and r.min_mod2 >= 0.5 + GRID_MARGIN_PAD - 1e-9
    assert r.cost <= r.cost0 + 1e-12
    loaded = load_config_text(r.config_text)
    np.testing.assert_allclose(build_controller("gdi", loaded).p[:5],
                               [loaded.two_loop.c1, loaded.two_loop.c2, loaded.two_loop.c3,
                                loaded.two_loop.c4, loaded.two_loop.w])


def load_config_text(text):
    from lfjc.core.config import parse_config
    return parse_config(text, "<robust>")


def test_unstable_start_is_rejected():
    with pytest.raises(TuneError, match="infeasible start"):
        robust_tune(load_config(PREVIOUS), "gdi", n=1, max_iter=1, duration=0.2, backend="vm")


@pytest.mark.slow
def test_start_and_result_missing_the_targets_is_infeasible(cfg):
    """A stable start with too little margin (LQR at 2x the bandwidth) and no iteration left
    to fix it: reported, not written."""
    fast = bandwidth_scaled(cfg, "lqr", 2.0)
    assert build_loop(fast, "lqr", "rig", 1).spectral_radius() < 1
    with pytest.raises(TuneError, match="infeasible: neither"):
        robust_tune(fast, "lqr", n=1, max_iter=1, max_wall_s=0.01, duration=0.2, backend="vm")


def test_cli_bad_input_is_one_line(tmp_path, capsys):
    out = tmp_path / "t.toml"
    base = ["tune", "--controller", "gdi", "--margin-constraints", "--duration", "0.2", "--save-config", str(out)]
    assert "--robust" in _one_line_error(capsys, base + ["--robust", "-1"])
    assert "--max-wall" in _one_line_error(capsys, base + ["--max-wall", "0"])
    assert "--max-wall" in _one_line_error(capsys, base + ["--max-wall", "nan"])
    assert "does not take" in _one_line_error(capsys, base + ["--margins"])
    assert "does not take" in _one_line_error(capsys, base + ["--rms-limit", "3"])
    assert "scenario FILE" in _one_line_error(capsys, base + ["--scenario", "sine"])
    _one_line_error(capsys, base + ["--scenario", str(tmp_path / "missing.toml")])
    (tmp_path / "bad.toml").write_text("[scenario]\nname = 'x'\n[delay]\nsamples = 9\n")
    _one_line_error(capsys, base + ["--scenario", str(tmp_path / "bad.toml")])
    assert "robust tuner takes" in _one_line_error(capsys, ["tune", "--controller", "lqi", "--margin-constraints",
                                                            "--save-config", str(out)])
    plain = ["tune", "--controller", "gdi", "--duration", "0.2", "--save-config", str(out)]
    assert "--max-wall" in _one_line_error(capsys, plain + ["--max-wall", "5"])
    assert "more than once" in _one_line_error(capsys, plain + ["--sensor", "twin", "--scenario",
                                                                "configs/scenarios/delay1.toml", "--scenario",
                                                                "configs/scenarios/delay1.toml"])
    assert not out.exists()


@pytest.mark.slow
def test_cli_writes_the_tuned_config(tmp_path, capsys):
    out = tmp_path / "t.toml"
    rc = main(["tune", "--controller", "lqr", "--margin-constraints", "--robust", "1", "--duration", "0.3",
               "--max-iter", "2", "--scenario", "configs/scenarios/delay1.toml", "--save-config", str(out),
               "--json"])
    assert rc == 0, capsys.readouterr().err
    r = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert r["worst"]["met"] and r["samples"] == 2 and r["settings"]["scenarios"] == ["delay1"]
    c = load_config(out)
    assert c.lqr.position_budget == pytest.approx(r["tuned"]["lqr.position_budget"][1])
    assert "--margin-constraints" in out.read_text().splitlines()[0]
