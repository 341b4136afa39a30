"""`lfjc tune` and `lfjc sensitivity`: the tuner improves the cost within its constraints,
writes a config that loads and reproduces the tuned gains, and rejects bad input in one line."""

import json

import numpy as np
import pytest

from lfjc.cli import main
from lfjc.core.config import load_config, parse_config
from lfjc.derive import build_controller
from lfjc.model import PARAM_NAMES, param_vector
from lfjc.sim.twin import UNCERTAINTY
from lfjc.studies.tune import UNCERTAIN_PARAMS, TuneError, sample_plants, tune

SHORT = "0.6"


def _one_line_error(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, f"exit code {rc}, stderr: {err}"
    assert err.startswith("lfjc: error: ") and "\n" not in err, err
    return err


def test_tune_lqr_improves_cost_and_writes_loadable_config(tmp_path, capsys):
    out = tmp_path / "tuned.toml"
    # tuned on the ideal sensor, the LQR misses the rig-loop margin targets: --allow-unsafe writes it
    rc = main(["tune", "--controller", "lqr", "--scenario", "sine", "--duration", SHORT,
               "--max-iter", "30", "--out", str(out), "--json", "--allow-unsafe"])
    assert rc == 0, capsys.readouterr().err
    r = json.loads(capsys.readouterr().out)
    assert r["written"] and not r["margin_check"]["met"], r["margin_check"]
    assert r["cost"] < r["cost0"], r
    assert r["rho"] <= r["rho_max"]
    assert r["metrics"]["sine"]["peak_u"] <= 10.0 + 1e-12
    cfg = load_config(out)
    pb, vb = r["tuned"]["lqr.position_budget"][1], r["tuned"]["lqr.velocity_budget"][1]
    assert cfg.lqr.position_budget == pytest.approx(pb) and cfg.lqr.velocity_budget == pytest.approx(vb)
    # every bound holds
    pb0, vb0 = load_config(None).lqr.position_budget, load_config(None).lqr.velocity_budget
    assert pb0 / 10 * (1 - 1e-9) <= pb <= pb0 * 10 * (1 + 1e-9) and vb0 / 10 * (1 - 1e-9) <= vb <= vb0 * 10 * (1 + 1e-9)


@pytest.mark.slow
def test_tune_two_loop_maps_every_tuned_gain_to_its_config_key(cfg):
    r = tune(cfg, "gdi", "sine", duration=0.3, max_iter=3)
    tuned_cfg = parse_config(r.config_text, "<tuned>")
    law = build_controller("gdi", tuned_cfg)
    np.testing.assert_allclose(law.p, r.p, rtol=1e-12)
    assert r.cost < r.cost0, (r.cost, r.cost0)  # three iterations must improve on the start
    assert all(k.split(".")[0] in ("two_loop", "agdi") for k in r.keys)
    # damping = "critical": c2 and c4 follow c1 and c3 (not tuned), and the tuned config keeps the rule
    assert cfg.two_loop.damping == "critical" and {"two_loop.c1", "two_loop.c3"} <= set(r.keys)
    assert not {"two_loop.c2", "two_loop.c4"} & set(r.keys)
    t = tuned_cfg.two_loop
    assert t.damping == "critical" and t.c1 != cfg.two_loop.c1 and (t.c2, t.c4) == (t.c1**2 / 4, t.c3**2 / 4)
    held = [n for n, v in zip(law.param_names, build_controller("gdi", cfg).p) if v == 0]
    assert sorted(r.held) == sorted(held)


def test_bad_bounds_are_one_line_errors(tmp_path, capsys):
    out = str(tmp_path / "t.toml")
    base = ["tune", "--controller", "gdi", "--scenario", "sine", "--duration", "0.2", "--out", out]
    assert "lower bound" in _one_line_error(capsys, base + ["--bound", "c1=200:100"])
    assert "outside its bounds" in _one_line_error(capsys, base + ["--bound", "c1=1:2"])
    assert "NAME=LO:HI" in _one_line_error(capsys, base + ["--bound", "c1:1:2"])
    assert "no gain" in _one_line_error(capsys, base + ["--bound", "nope=1:2"])
    assert 'computed from c1 (damping = "critical")' in _one_line_error(capsys, base + ["--bound", "c2=1000:5000"])
    assert not (tmp_path / "t.toml").exists()


@pytest.mark.slow
def test_infeasible_start_is_a_one_line_error(tmp_path, capsys):
    out = str(tmp_path / "t.toml")
    err = _one_line_error(capsys, ["tune", "--controller", "lqr", "--scenario", "sine", "--duration",
                                   "0.2", "--rms-limit", "0.001", "--out", out])
    assert "infeasible start" in err
    assert not (tmp_path / "t.toml").exists()


@pytest.mark.slow
def test_unstable_start_is_rejected(cfg):
    bad = cfg.replace("two_loop", c1=5000.0)  # inner loop far beyond what 1 kHz sampling supports
    from lfjc.sim.diffsim import spectral_radius
    assert spectral_radius(bad, build_controller("gdi", bad)) > 1
    with pytest.raises(TuneError, match="infeasible start"):
        tune(bad, "gdi", "sine", duration=0.2, max_iter=2)


def test_robust_plants_are_seeded_and_inside_the_box(cfg):
    a, b = sample_plants(cfg, 16, seed=3), sample_plants(cfg, 16, seed=3)
    np.testing.assert_array_equal(a, b)
    th0 = param_vector(cfg)
    ratio = a / th0[:, None]
    for i, n in enumerate(PARAM_NAMES):
        if n in UNCERTAIN_PARAMS:
            assert np.all(np.abs(ratio[i] - 1) <= UNCERTAINTY) and np.ptp(ratio[i]) > 0, n
        else:
            np.testing.assert_array_equal(ratio[i], 1.0, err_msg=n)


@pytest.mark.slow
def test_robust_tune_runs_and_reports_the_mean(cfg):
    r = tune(cfg, "lqr", "sine", robust=2, duration=0.3, max_iter=5)
    assert r.settings["robust"] == 2 and np.isfinite(r.cost) and r.cost < r.cost0, (r.cost, r.cost0)


def test_sensitivity_json_is_ranked_and_covers_gains_and_plant(capsys):
    assert main(["sensitivity", "--controller", "lqr", "--reference", "sine", "--duration", SHORT,
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    names = [r["name"] for r in d["rows"]]
    assert set(PARAM_NAMES) <= set(names) and {"K_xc", "K_xjc", "K_vc", "K_vjc"} <= set(names)
    keys = [max(abs(r["s_xc"]), abs(r["s_xjc"])) for r in d["rows"]]
    assert keys == sorted(keys, reverse=True)


@pytest.mark.slow
def test_tuned_compare_takes_each_controller_from_its_own_config(tmp_path, capsys, cfg):
    from lfjc.core.config import DEFAULT_CONFIG
    slow = tmp_path / "lqr.toml"
    slow.write_text(cfg.replace("lqr", position_budget=0.02).to_toml())
    d = str(DEFAULT_CONFIG)
    rc = main(["tuned-compare", "--lqr", str(slow), "--gdi", d, "--agdi", d, "--twin", "none",
               "--duration", "0.3", "--out", str(tmp_path / "cmp")])
    assert rc == 0, capsys.readouterr().err
    res = json.loads((tmp_path / "cmp" / "tuned_compare.json").read_text())
    rows = res["rows"]
    assert set(rows) == {"default", "tuned", "tuned_rig"}
    # the LQR row of "tuned" comes from the gentler config, GDI/AGDI equal the defaults
    assert rows["tuned"]["sine"]["LQR"]["itae_xjc"] > rows["default"]["sine"]["LQR"]["itae_xjc"]
    assert rows["tuned"]["sine"]["GDI"] == rows["default"]["sine"]["GDI"]
    assert (tmp_path / "cmp" / "tuned_compare.md").read_text().startswith("T = 0.3 s")


@pytest.mark.slow
def test_margin_line_search_stops_at_the_edge_of_the_targets():
    """The bandwidth scale found meets every margin target on every plant and 0.5 % more
    does not (the bisection's 0.1 % width plus rounding), for the LQR on 2 sampled plants."""
    from lfjc.studies.tune import bandwidth_scaled, margin_line_search, plant_configs, worst_margins
    cfg = load_config(None)
    r = margin_line_search(cfg, "lqr", plants=2, s_max=2.0)
    s = r["scale"]
    assert r["worst"]["met"] and 0.5 < s < 2.0
    pcs = plant_configs(cfg, 2, 0)
    over = worst_margins(bandwidth_scaled(cfg, "lqr", s * 1.005), "lqr",
                         [bandwidth_scaled(pc, "lqr", s * 1.005) for pc in pcs])
    assert not over["met"]
    assert r["config"].lqr.position_budget == pytest.approx(cfg.lqr.position_budget / s)
    with pytest.raises(TuneError, match="bandwidth scale"):
        bandwidth_scaled(cfg, "gdi", 0.0)


def test_lqr_delay_design_tunes_through_the_riccati_graph():
    """lfjc.studies.tune's differentiable DARE (doubling) on the delay-augmented plant gives the
    5 gains of derive/lqr.py's scipy solution."""
    import casadi as ca
    from lfjc.derive import build_controller
    from lfjc.studies.tune import lqr_gain_expr
    cfg = load_config(None)
    assert cfg.lqr.design == "delay"
    K = np.array(ca.evalf(lqr_gain_expr(cfg, cfg.lqr.position_budget, cfg.lqr.velocity_budget))).ravel()
    np.testing.assert_allclose(K, build_controller("lqr", cfg).p, rtol=1e-8)


def test_tune_margins_cli_writes_the_scaled_config(tmp_path, capsys):
    out = tmp_path / "m.toml"
    assert main(["tune", "--controller", "lqr", "--margins", "--robust", "1", "--out", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    cfg0, cfg = load_config(None), load_config(out)
    assert r["worst"]["met"] and r["plants"] == 1
    assert cfg.lqr.position_budget == pytest.approx(cfg0.lqr.position_budget / r["scale"], rel=1e-12)
    assert cfg.two_loop == cfg0.two_loop
    bad = tmp_path / "bad.toml"
    assert main(["tune", "--controller", "gdi", "--margins", "--path", "twin", "--out", str(bad)]) == 2
    assert "--margins takes only" in capsys.readouterr().err and not bad.exists()


@pytest.mark.slow
def test_tune_prints_a_progress_line_per_iteration(tmp_path, capsys):
    """New spellings (--reference, --save-config); one stderr line per IPOPT iteration,
    none with --quiet; the same tuned config either way. (The result misses the rig-loop
    margin targets: written with --allow-unsafe, one warning line after the progress.)"""
    out, quiet = tmp_path / "a.toml", tmp_path / "b.toml"
    base = ["tune", "--controller", "lqr", "--reference", "sine", "--duration", SHORT, "--max-iter", "4", "--json",
            "--allow-unsafe"]
    assert main(base + ["--save-config", str(out)]) == 0
    cap = capsys.readouterr()
    r = json.loads(cap.out)
    lines = cap.err.splitlines()
    assert lines[-1].startswith("lfjc: warning: lqr: the tuned gains miss the margin targets"), lines[-1]
    lines = lines[:-1]
    assert lines and all(ln.startswith("lfjc tune: iteration ") for ln in lines), cap.err
    # IPOPT calls back once per iteration, iteration 0 (the start) included
    assert len(lines) == r["iterations"] + 1, (len(lines), r["iterations"])
    assert [int(ln.split()[3].rstrip(":")) for ln in lines] == list(range(len(lines)))
    best = float(lines[-1].rsplit("best ", 1)[1])
    assert best == pytest.approx(r["cost"], rel=1e-5)  # printed with 6 digits
    assert main(base + ["--save-config", str(quiet), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert len(cap.err.splitlines()) == 1 and cap.err.startswith("lfjc: warning: ")
    # the same config; the header records each command as typed
    body = lambda f: f.read_text().split("\n", 1)[1].replace(str(quiet), str(out))  # noqa: E731
    assert body(out) == body(quiet)
