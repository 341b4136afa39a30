"""lfjc ablation: the chattering index and the at-bound share on synthetic signals, and the
quick study's structure, targets and report (numbers in report.md are those of results.json)."""

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from lfjc.studies.ablation import ADAPTIVE, bound_share, chattering, fmt, render_report, targets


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
