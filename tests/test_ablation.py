"""lfjc ablation: the chattering index and the at-bound share on synthetic signals, and the
quick study's structure, targets and report (numbers in report.md are those of results.json)."""

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from lfjc.studies.ablation import ADAPTIVE, bound_share, chattering, fmt, targets
from lfjc.studies.ablation_report import render_report


def test_chattering_total_variation_of_a_sine():
    T_s, f, A = 1e-3, 5.0, 2.0
    t = np.arange(2000) * T_s  # ten whole periods
    c = chattering(A * np.sin(2 * np.pi * f * t), T_s)
    assert c["tv_per_s"] == pytest.approx(4 * A * f, rel=1e-3)   # 4 A per period
    assert c["hf_power"] < 1e-12                                  # nothing above 50 Hz


def test_chattering_power_above_the_cutoff():
    T_s = 1e-3
    t = np.arange(1000) * T_s
    slow = 1.0 * np.sin(2 * np.pi * 5 * t)
    fast = 0.3 * np.sin(2 * np.pi * 200 * t)
    c = chattering(slow + fast + 0.5, T_s)
    assert c["hf_power"] == pytest.approx(0.3**2 / 2, rel=1e-9)   # Parseval, only the 200 Hz part
    # a 40 Hz component is below the cutoff, a 60 Hz one above it
    assert chattering(np.sin(2 * np.pi * 40 * t), T_s)["hf_power"] < 1e-12
    assert chattering(np.sin(2 * np.pi * 60 * t), T_s)["hf_power"] == pytest.approx(0.5, rel=1e-9)
    # an alternating +-1 sequence: all of its power at Nyquist, TV 2 per sample
    alt = np.where(np.arange(1000) % 2 == 0, 1.0, -1.0)
    c = chattering(alt, T_s)
    assert c["hf_power"] == pytest.approx(1.0, rel=1e-9)
    assert c["tv_per_s"] == pytest.approx(2.0 * 999 / (999 * T_s))


def test_bound_share():
    c = np.array([0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 0.999, 0.2, 1.0, 0.3])
    b = bound_share(c, 0.0, 1.0)
    assert b["at_max"] == pytest.approx(0.4)
    assert b["at_min"] == pytest.approx(0.2)
    assert (b["min"], b["max"]) == (0.0, 1.0)
    floor = bound_share(np.array([0.01, 0.01, 0.02, 50.0]), 0.01, 50.0)
    assert floor["at_min"] == pytest.approx(0.5) and floor["at_max"] == pytest.approx(0.25)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("ablation")
    r = subprocess.run([sys.executable, "-m", "lfjc.cli", "ablation", "--quick", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return out, json.loads((out / "results.json").read_text()), (out / "report.md").read_text()


@pytest.mark.slow
def test_quick_structure(quick):
    out, res, report = quick
    keys = [v["key"] for v in res["variants"]]
    assert keys == ["lqr", "lqi", "gdi", "gdi_int", "smc_fixed", "agdi_paper", "agdi_plestan",
                    "agdi_active_paper", "agdi_active_plestan"]
    scen = [s["name"] for s in res["scenarios"]]
    assert len(res["rows"]) == len(keys) * len(scen)
    for name in ("fig_disturbance.png", "fig_chat.png", "fig_S.png"):
        assert (out / name).stat().st_size > 1000
    for r in res["rows"]:
        assert all(math.isfinite(r[k]) for k in ("itae_xc", "itae_xjc", "peak_u", "rms_u", "tv_per_s", "hf_power"))
        assert r["peak_u"] <= 10.0 + 1e-9
        assert ("C_hat_o" in r) == (r["variant"] in ADAPTIVE + ("gdi_int", "smc_fixed"))
    by = {(r["variant"], r["scenario"]): r for r in res["rows"]}
    # adaptation off: the gains stay at 0 (never at the lower bound share < 1)
    assert by[("smc_fixed", "cart_force_step")]["C_hat_i"]["max"] == 0.0
    # gdi_int is linear in S throughout (its boundary layer is never reached)
    assert max(by[("gdi_int", s)]["max_S_over_eps"]["i"] for s in scen) < 1
    # a disturbance changes the run
    assert by[("gdi", "cart_force_step")]["itae_xc"] != by[("gdi", "nominal")]["itae_xc"]
    # targets recomputed from the rows agree with the stored ones
    assert targets(res) == res["targets"]


@pytest.mark.slow
def test_report_numbers_are_the_results(quick):
    _, res, report = quick
    by = {(r["variant"], r["scenario"]): r for r in res["rows"]}
    for (v, s), r in by.items():
        assert f"{fmt(r['itae_xc'])} / {fmt(r['itae_xjc'])}" in report
        assert f"{fmt(r['tv_per_s'])} / {fmt(r['hf_power'])}" in report
    for k, t in res["targets"]["alive"].items():
        assert fmt(t["rise_i"]) in report
    # every number of the report's tables is a number of results.json (as fmt writes it)
    pool = set()

    def walk(o):
        if isinstance(o, dict):
            for x in o.values():
                walk(x)
        elif isinstance(o, list):
            for x in o:
                walk(x)
        elif isinstance(o, (int, float)) and not isinstance(o, bool):
            pool.add(fmt(float(o)))
    walk(res)
    tables = [ln for ln in report.splitlines() if ln.startswith("| ") and not ln.startswith("| key")
              and not ln.startswith("| variant") and not ln.startswith("| eta") and not ln.startswith("| AGDI variant")]
    nums = re.findall(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e[+-]\d+)?(?![\w.])", "\n".join(tables))
    missing = [n for n in nums if n not in pool]
    assert not missing, missing[:10]
    # re-rendering gives the same report
    assert render_report(res) == report


def test_bad_overlay(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[agdi]\neta_i = -1.0\n")
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "lfjc.cli", "ablation", "--quick", "--out", str(out), "--overlay", str(bad)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    assert r.stderr.startswith("lfjc: error:") and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


# --- the search for an alive adaptive term (lfjc.studies.alive_search) ---------------------

def test_search_gains_resolve_the_resting_gain_and_a_fixed_outer_gain():
    from lfjc.studies.alive_search import SEARCH_BOX, search_gains
    u = {k: math.sqrt(a * b) for k, (a, b) in SEARCH_BOX["plestan"].items()}
    g = search_gains("plestan", u)
    assert g["plestan_floor_i"] == pytest.approx(u["rest_i"] * u["epsilon_i"])
    assert g["plestan_max_i"] >= max(u["max_over_eps_i"] * u["epsilon_i"], 2 * g["plestan_floor_i"])
    # the outer gain is not searched: |S_o| always inside a 100 m/s band, K_o at its floor
    assert g["plestan_band_o"] == 100.0 and g["plestan_max_o"] == 2 * g["plestan_floor_o"]
    assert not any(k.startswith(("rest_", "max_over_eps_")) for k in g)
    up = {k: math.sqrt(a * b) for k, (a, b) in SEARCH_BOX["paper"].items()}
    gp = search_gains("paper", up)
    assert gp["eta_i"] == pytest.approx(up["rest_i"] * up["epsilon_i"]) and gp["C_hat0_i"] == 0.0


@pytest.fixture(scope="module")
def alive_overlay(cfg):
    """The overlay the search found (configs/tuning/agdi_alive_plestan.toml) on the shipped config."""
    from lfjc.studies.ablation import load_overlay
    from lfjc.core.config import PROJECT_ROOT
    return load_overlay(cfg, PROJECT_ROOT / "configs" / "tuning" / "agdi_alive_plestan.toml")


@pytest.mark.slow
def test_alive_overlay_meets_the_targets_its_file_states_and_loses_margin_when_risen(cfg, alive_overlay):
    """What configs/tuning/agdi_alive_plestan.toml says of itself: alive (>= 10x, back within
    2 s), matched rejection within 10 %, and with the gain risen the rig loop with one sample
    of delay keeps less than one further sample of delay margin (why it is not shipped)."""
    from lfjc.studies.ablation import Runner, Variant, alive_test, risen_margins, run_metrics, scenario_files
    c = alive_overlay
    assert c.agdi.adaptation == "plestan"
    v = Variant("alive", "agdi", c)
    runner = Runner()
    a = alive_test(runner, v, c)
    assert a["i"]["alive"] and a["i"]["rise"] >= 10 and a["i"]["return_s"] <= 2.0, a["i"]
    scen = {s.name: s for s in scenario_files()}
    m = {n: run_metrics(*runner.run(v, scen[n]), c) for n in ("nominal", "cart_force_step")}
    for k in ("itae_xc", "itae_xjc"):
        assert m["cart_force_step"][k] / m["nominal"][k] <= 1.10, (k, m)
    assert m["cart_force_step"]["C_hat_i"]["at_max"] < 0.05
    mg = risen_margins(c, "plestan", {}, a)
    assert mg["rest"]["targets_met"]
    assert mg["risen_gains"]["plestan_floor_i"] == pytest.approx(a["i"]["C_peak"])
    assert not mg["risen"]["targets_met"] and mg["risen"]["delay_margin_samples"] < 1.0
    # the shipped law (paper adaptation, dead): its risen gain moves the margins by < 1 %
    shipped = risen_margins(cfg, "paper", {}, alive_test(runner, Variant("s", "agdi", cfg), cfg))
    assert shipped["risen"]["targets_met"]
    assert shipped["risen"]["modulus_margin"] == pytest.approx(shipped["rest"]["modulus_margin"], rel=0.01)


@pytest.mark.slow
def test_alive_search_small_run_structure(cfg):
    from lfjc.studies.alive_search import alive_search
    r = alive_search(cfg, samples=2, seed=0, keep=1, refine=0, box_overrides={"rest_o": (0.01, 0.5)})
    assert set(r["laws"]) == {"paper", "plestan"} and r["box"]["plestan"]["rest_o"] == (0.01, 0.5)
    for law, pts in r["laws"].items():
        assert len(pts) == 2
        full = [p for p in pts if "targets" in p]
        assert len(full) == 1
        p = full[0]
        assert set(p["targets"]) == {"alive_inner", "alive_outer", "rejection", "bounded", "margins_at_rest"}
        assert p["feasible"] == (p["completed"] and all(v for k, v in p["targets"].items() if k != "alive_outer"))
        assert len(p["at_max"]) == 9 and p["margins"]["rest"]["stable"] in (True, False)


def test_search_cli_bad_box_is_an_error(tmp_path):
    out = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "lfjc.cli", "search", "alive", "--out", str(out), "--box", "nope=1:2"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.startswith("lfjc: error: --box nope=1:2") and r.stderr.count("\n") == 1
    # the older spelling runs the same command
    old = subprocess.run([sys.executable, "-m", "lfjc.studies.ablation", "--out", str(out), "--box", "nope=1:2"],
                         capture_output=True, text=True)
    assert (old.returncode, old.stderr) == (2, r.stderr) and not out.exists()
