"""`lfjc tune` checks every result with the margins of the loop as it runs (rig sensing, one
sample of delay, the config's rate) on the nominal and sampled plants: a result that misses a
target is not written unless --allow-unsafe is given, the margins are printed either way and
recorded in the written header, and the header records the command as typed."""

import json
import shlex
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lfjc.cli import main
from lfjc.core.config import load_config
from lfjc.studies.tune import bandwidth_scaled, insert_header, margin_check

# The shipped LQR tuned on the ideal sensor for 4 iterations: its loop on the rig is unstable
# (old spellings on purpose: --scenario sine is --reference sine, --out is --save-config).
UNSAFE = ["tune", "--controller", "lqr", "--scenario", "sine", "--duration", "0.6", "--max-iter", "4",
          "--robust", "1", "--quiet"]

# `lfjc tune --controller agdi --save-config t.toml` from the shipped config (62 iterations,
# about 20 s): the tuned values that enter the loop, as its header prints them.
MEASURED_AGDI = {
    "two_loop": dict(c1=250.89, c3=187.106, w=1.34005, null_gain_inner=4.23902, nu0_inner=6.14526e-05,
                     prefilter_bandwidth=60.4487, prefilter_voltage=16.5276, prefilter_jerk=365.485,
                     prefilter_acceleration=35.9116, prefilter_position_factor=0.920523),
    "agdi": dict(epsilon_o=0.00572962, epsilon_i=0.0746662, eta_o=0.00929047, eta_i=0.0836055, k1=0.410251,
                 k2=0.0120886, k3=1.85025, k4=0.0100025, epsilon_a_o=0.999886, epsilon_a_i=1.00025),
}


def _header(path) -> list:
    lines = path.read_text().splitlines()
    return lines[:next(i for i, ln in enumerate(lines) if not ln.startswith("#"))]


@pytest.mark.slow
def test_the_measured_agdi_result_is_refused(cfg):
    """The gains of the measured AGDI tune are unstable in the rig loop with one sample of delay
    (`lfjc margins --sensor rig --delay 1` on them: spectral radius 1.036072); the shipped
    AGDI meets the targets on the nominal plant."""
    tuned = cfg
    for sec, kv in MEASURED_AGDI.items():
        tuned = tuned.replace(sec, **kv)
    chk = margin_check(tuned, "agdi", plants=0)
    assert not chk.met and not chk.nominal["stable"]
    assert chk.nominal["spectral_radius"] == pytest.approx(1.036072, abs=2e-6)
    assert chk.misses[0].startswith("closed loop unstable, spectral radius 1.03607 >= 1 (nominal plant)")
    assert any(m.startswith("modulus margin 0.292") for m in chk.misses), chk.misses
    assert "\n" not in chk.error() and "targets NOT met" in chk.table()[-1]
    ok = margin_check(cfg, "agdi", plants=0)
    assert ok.met and ok.table()[-1] == "  targets met" and ok.misses == []


@pytest.mark.slow
def test_an_unsafe_result_is_not_written(tmp_path, capsys):
    out = tmp_path / "t.toml"
    rc = main(UNSAFE + ["--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 1, cap.err
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary file left
    err = cap.err.strip()
    assert "\n" not in err, err  # one line: the deprecation notes are dropped as for any error
    assert err.startswith("lfjc: error: lqr: the tuned gains miss the margin targets of the rig loop "
                          "(1 sample of delay, nominal and 1 sampled plant): closed loop unstable, spectral radius ")
    assert "modulus margin" in err and err.endswith(f"{out} not written (--allow-unsafe writes it anyway)")
    assert "; not written" in cap.out  # the summary line
    table = cap.out[cap.out.index("margin check: lqr, rig loop"):].splitlines()
    assert [ln.split()[0] for ln in table[2:5]] == ["nominal", "worst", "target"]
    assert table[5].startswith("  targets NOT met: closed loop unstable")


@pytest.mark.slow
def test_allow_unsafe_writes_with_the_margins_and_the_command_as_typed(tmp_path, capsys):
    out = tmp_path / "t.toml"
    argv = UNSAFE + ["--out", str(out), "--allow-unsafe", "--json"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    r = json.loads(cap.out)
    chk = r["margin_check"]
    assert r["written"] and not chk["met"] and chk["plants"] == 2 and chk["sensor"] == "rig"
    err = cap.err.splitlines()
    assert err[0].startswith("lfjc: warning: lqr: the tuned gains miss the margin targets")
    assert err[0].endswith(f"wrote {out} anyway (--allow-unsafe)")
    assert any(ln.startswith("lfjc: --out is deprecated") for ln in err[1:]), err
    head = _header(out)
    assert head[0] == f"# Tuned by `{shlex.join(['lfjc', *argv])}`"  # as typed, old spellings and all
    assert head[0].count("--scenario sine") == 1 and "--path" not in head[0]
    assert any(ln.startswith("# margin check: lqr, rig loop") for ln in head)
    assert f"{chk['worst']['spectral_radius']:.6f}" in next(ln for ln in head if ln.startswith("#   worst of 2"))
    assert any(ln.startswith("#   targets NOT met: closed loop unstable") for ln in head)
    assert head[-1] == "# written with --allow-unsafe although the targets are not met"
    c = load_config(out)
    assert c.lqr.position_budget == pytest.approx(r["tuned"]["lqr.position_budget"][1])


@pytest.mark.slow
def test_a_safe_result_is_written_and_its_margins_printed(tmp_path, capsys, cfg):
    start, out = tmp_path / "start.toml", tmp_path / "tuned.toml"
    start.write_text(bandwidth_scaled(cfg, "lqr", 0.5).to_toml())  # modulus margin 0.65 on the rig
    argv = ["tune", "--controller", "lqr", "--reference", "sine", "--duration", "0.3", "--max-iter", "2",
            "--bound-factor", "1.2", "--robust", "1", "--config", str(start), "--save-config", str(out), "--quiet"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and f"wrote {out}" in cap.out
    assert "margin check: lqr, rig loop" in cap.out and cap.out.rstrip().endswith("  targets met")
    head = _header(out)
    assert head[0] == f"# Tuned by `{shlex.join(['lfjc', *argv])}`"
    assert "#   targets met" in head and not any("allow-unsafe" in ln for ln in head)
    load_config(out)


class _FakeRobust(SimpleNamespace):
    pass


@pytest.mark.parametrize("mode", ["--margins", "--margin-constraints"])
def test_every_mode_checks_its_result(tmp_path, capsys, monkeypatch, mode):
    """The line search and the robust tuner (replaced here by stand-ins that return the
    previous defaults, unstable in the rig loop) go through the same check."""
    import lfjc.studies.robust_tune as rt
    import lfjc.studies.tune as tu
    prev = load_config(Path(__file__).resolve().parents[1] / "configs" / "tuning" / "defaults_2026-12-13.toml")
    worst = {"stable": True, "spectral_radius": 0.99, "delay_margin_samples": 6.0, "gain_margin_up_db": 9.0,
             "gain_margin_down_db": np.inf, "modulus_margin": 0.51, "gain_crossover_hz": 17.0, "met": True}
    monkeypatch.setattr(tu, "margin_line_search", lambda cfg, c, **kw: {
        "scale": 1.0, "config": prev, "worst": worst, "evaluations": [], "wall_s": 0.0})
    monkeypatch.setattr(rt, "robust_tune", lambda cfg, c, **kw: _FakeRobust(
        controller=c, config_text="# Tuned by `stand-in`\n" + prev.to_toml(), status="-", success=True,
        iterations=0, wall_s=0.0, cost0=0.0, cost=0.0, names=("s",), factors=np.ones(1), keys=[],
        values0=np.zeros(0), values=np.zeros(0), metrics0={}, metrics={}, worst0=worst, worst=worst,
        min_mod1=0.51, min_mod2=0.51, backoff=1.0, n_samples=2, rejected=0, evaluations={}, settings={}))
    out = tmp_path / "t.toml"
    argv = ["tune", "--controller", "gdi", mode, "--robust", "1", "--save-config", str(out), "--json"]
    assert main(argv) == 1
    cap = capsys.readouterr()
    r = json.loads(cap.out)
    assert not r["written"] and not r["margin_check"]["met"] and not out.exists()
    assert cap.err.startswith("lfjc: error: gdi: the tuned gains miss the margin targets") and cap.err.count("\n") == 1
    assert main(argv + ["--allow-unsafe"]) == 0
    head = _header(out)
    assert head[0].startswith("# Tuned by `") and head[-1].startswith("# written with --allow-unsafe")
    if mode == "--margins":
        assert head[0].startswith(f"# Tuned by `{shlex.join(['lfjc', *argv, '--allow-unsafe'])}`")


def test_help_does_not_advertise_old_spellings(capsys):
    with pytest.raises(SystemExit) as e:
        main(["tune", "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "--allow-unsafe" in text and "--save-config" in text and "--sensor" in text
    for old in ("--out ", "--path", "--plant-scenario", "deprecated"):
        assert old not in text, old


def test_a_typed_newline_cannot_become_a_config_line():
    text = insert_header("# Tuned by `x`\n\n[plant]\n", ["# margins", "# a\n[lqr]\nposition_budget = 1"])
    assert text.splitlines() == ["# Tuned by `x`", "# margins", "# a\\x0a[lqr]\\x0aposition_budget = 1", "",
                                 "[plant]"]
