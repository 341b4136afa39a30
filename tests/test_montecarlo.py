"""Monte Carlo: the stated uncertainty is what is sampled, results do not depend on the
threading, each run equals a single twin run of its plant, outputs and progress bar."""

import io
import json

import numpy as np
import pytest

from lfjc.cli import main
from lfjc.derive.lqr import build_lqr
from lfjc.sim.metrics import itae
from lfjc.model import PARAM_NAMES
from lfjc.studies.montecarlo import Progress, plant_thetas, run_montecarlo, sample_factors
from lfjc.sim.twin import MISMATCH_PARAMS, TwinLoop, default_twin_overlay, twin_theta


def test_factors_are_uniform_within_the_spread_and_seeded():
    f = sample_factors(4000, 0.2, seed=5)
    assert f.shape == (4000, 4)
    assert f.min() >= 0.8 and f.max() <= 1.2
    assert np.allclose(f.mean(axis=0), 1.0, atol=0.01)
    assert np.allclose(f.std(axis=0), 0.4 / np.sqrt(12), rtol=0.05)  # uniform on [0.8, 1.2]
    assert np.array_equal(f, sample_factors(4000, 0.2, seed=5))
    with pytest.raises(ValueError):
        sample_factors(3, 1.0, 0)


def test_sampled_plants_vary_only_the_uncertain_parameters(cfg):
    c = cfg.replace("twin", mismatch_K_s=1.2)
    f = sample_factors(5, 0.2, 1)
    th = plant_thetas(c, f)
    base = twin_theta(c)
    for j, n in enumerate(MISMATCH_PARAMS):
        k = PARAM_NAMES.index(n)
        assert np.allclose(th[:, k], base[k] * f[:, j])
    others = [i for i in range(th.shape[1]) if i >= len(PARAM_NAMES) or PARAM_NAMES[i] not in MISMATCH_PARAMS]
    assert np.array_equal(th[:, others], np.tile(base[others], (5, 1)))


@pytest.mark.slow
def test_results_do_not_depend_on_jobs_or_batch_and_match_single_runs(cfg):
    c = cfg.replace("twin", noise_std=2e-5, quantization=True)
    kw = dict(controllers=("lqr",), reference="sine", runs=7, spread=0.2, seed=2, duration=1.2, progress=False)
    a = run_montecarlo(c, jobs=1, batch=3, **kw)
    b = run_montecarlo(c, jobs=2, batch=2, **kw)
    assert np.array_equal(a.runs["lqr"].itae_xc, b.runs["lqr"].itae_xc)
    assert np.array_equal(a.runs["lqr"].peak_u, b.runs["lqr"].peak_u)
    # run 4 against a single twin run of the same plant and noise
    loop = TwinLoop(c, build_lqr(c))
    n = 1200
    noise = 2e-5 * np.random.default_rng([c.twin.noise_seed, 4]).standard_normal((n, 2))
    res = loop.run_refs(_refs(c, n), theta=plant_thetas(c, a.factors)[4], noise=noise)
    assert a.runs["lqr"].itae_xjc[4] == pytest.approx(itae(res.t, res.x[:, 1] - res.ref[:, 0]), rel=1e-12)


def _refs(cfg, n):
    from lfjc.signals.reference import reference_samples
    rc = cfg.reference
    return reference_samples("sine", np.arange(n) * cfg.sampling.T_s, rc.frequency, rc.amplitude, rc.offset)


def test_summary_has_median_p95_and_limit_fractions_for_all_controllers(cfg):
    res = run_montecarlo(cfg, runs=6, duration=1.0, progress=False, reference="square")
    s = res.summary()
    assert set(s) == {"lqr", "gdi", "agdi"}
    for m in s.values():
        assert 0 < m["itae_xc_median"] <= m["itae_xc_p95"] < np.inf
        assert 0 < m["itae_xjc_median"] <= m["itae_xjc_p95"] < np.inf
        assert 0 <= m["within_voltage"] <= 1 and 0 <= m["within_position"] <= 1
        assert m["within_both"] <= min(m["within_position"], m["within_voltage"])
        assert m["diverged"] == 0


def test_progress_bar_is_plain_text_with_counts():
    s = io.StringIO()
    p = Progress("montecarlo lqr", 40, stream=s)
    for _ in range(8):
        p.advance(5)
    lines = s.getvalue().splitlines()
    assert lines[-1].startswith("montecarlo lqr [") and "40/40 runs" in lines[-1]
    assert 1 < len(lines) <= 11 and "\r" not in s.getvalue()


@pytest.mark.slow
def test_cli_writes_tables_figure_and_shows_progress(tmp_path, capsys):
    out = tmp_path / "mc"
    rc = main(["montecarlo", "--out", str(out), "--runs", "4", "--duration", "1", "--controllers", "lqr,agdi",
               "--twin", str(default_twin_overlay())])
    assert rc == 0
    cap = capsys.readouterr()
    assert "4/4 runs" in cap.err and "| LQR |" in cap.out and "| AGDI |" in cap.out
    meta = json.loads((out / "montecarlo.json").read_text())
    assert meta["runs"] == 4 and meta["spread"] == 0.2 and set(meta["summary"]) == {"lqr", "agdi"}
    assert len((out / "montecarlo.csv").read_text().splitlines()) == 1 + 2 * 4
    assert (out / "montecarlo.png").stat().st_size > 0


@pytest.mark.parametrize("args, needle", [
    (["--runs", "0"], "--runs"), (["--spread", "1.5"], "--spread"), (["--twin", "/nonexistent.toml"], "no such file"),
])
def test_cli_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args, needle):
    assert main(["montecarlo", "--out", str(tmp_path / "mc")] + args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
