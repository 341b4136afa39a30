"""Configuration validation: each bad input gives one line naming the file and the key."""

import math
import re
import subprocess
import sys

import pytest

from lfjc.core.config import ConfigError, parse_config


def _edit(text, section, key, value):
    """Replace ``key = ...`` inside ``[section]`` by ``key = value`` (value as TOML text)."""
    out, cur, done = [], None, False
    for line in text.splitlines():
        m = re.match(r"\[(\w+)\]", line)
        if m:
            cur = m.group(1)
        if cur == section and re.match(rf"{key}\s*=", line) and not done:
            line = f"{key} = {value}" if value is not None else ""
            done = True
        out.append(line)
    assert done, f"{section}.{key} not in the default config"
    return "\n".join(out) + "\n"


def test_default_config_loads_with_derived_quantities(cfg):
    assert cfg.plant.J_eq == pytest.approx(0.7031, abs=1e-4)
    assert cfg.plant.force_per_volt == pytest.approx(1.726, abs=1e-3)
    assert cfg.plant.back_emf_damping == pytest.approx(7.74, abs=1e-2)
    assert cfg.sampling.T_s == pytest.approx(1e-3)


def test_config_objects_are_frozen(cfg):
    with pytest.raises(Exception):
        cfg.plant.K_s = 1.0


BAD = [
    ("plant", "K_s", "-1.0", "below 1 N/m"),
    ("plant", "m_jc", "0.0", "below 0.01 kg"),
    ("plant", "R_m", "0", "below 0.1 Ohm"),
    ("plant", "K_g", "-3.71", "below 1: gear ratio"),
    ("plant", "B_eq", "-0.1", "below 0 N s/m"),
    ("plant", "B_eqjc", "-1e-3", "below 0 N s/m"),
    ("plant", "M_c", '"heavy"', "expected a number"),
    ("plant", "K_s", "nan", "must be finite"),
    ("plant", "K_s", "inf", "must be finite"),
    ("sampling", "sample_rate", "0.0", "below 100 Hz"),
    ("sampling", "rk4_substeps", "2.5", "expected an integer"),
    ("limits", "voltage_limit", "0.0", "below 0.1 V"),
    ("limits", "voltage_limit", "-5.0", "below 0.1 V"),
    ("lqr", "discrete", "1", "expected true or false"),
]


@pytest.mark.parametrize("section,key,value,msg", BAD, ids=[f"{s}.{k}={v}" for s, k, v, _ in BAD])
def test_bad_value_names_file_and_key(default_text, section, key, value, msg):
    text = _edit(default_text, section, key, value)
    with pytest.raises(ConfigError) as exc:
        parse_config(text, "cfg.toml")
    s = str(exc.value)
    assert "\n" not in s
    assert s.startswith(f"cfg.toml: [{section}].{key}"), s
    assert msg in s, s


def test_missing_key_is_named(default_text):
    text = _edit(default_text, "plant", "K_s", None)
    with pytest.raises(ConfigError, match=r"cfg.toml: \[plant\].K_s: missing key"):
        parse_config(text, "cfg.toml")


def test_unknown_key_is_named(default_text):
    text = default_text.replace("[plant]\n", "[plant]\nK_spring = 3.0\n")
    with pytest.raises(ConfigError, match=r"\[plant\].K_spring: unknown key"):
        parse_config(text, "cfg.toml")


def test_unknown_section_is_named(default_text):
    with pytest.raises(ConfigError, match=r"\[plnat\]: unknown section"):
        parse_config(default_text + "\n[plnat]\nx = 1\n", "cfg.toml")


def test_invalid_toml_is_one_line(default_text):
    with pytest.raises(ConfigError) as exc:
        parse_config(default_text + "\nthis is not toml\n", "cfg.toml")
    assert "\n" not in str(exc.value) and "not valid TOML" in str(exc.value)


def test_to_toml_round_trips(cfg):
    again = parse_config(cfg.to_toml(), "again.toml")
    assert again.sections == cfg.sections
    assert math.isclose(again.plant.K_s, cfg.plant.K_s)


def test_replace_validates(cfg):
    assert cfg.replace("plant", K_s=400.0).plant.K_s == 400.0
    with pytest.raises(ConfigError, match=r"\[plant\].K_s"):
        cfg.replace("plant", K_s=-1.0)


def test_cli_bad_config_exits_2_with_one_line_and_writes_nothing(tmp_path, default_text):
    bad = tmp_path / "bad.toml"
    bad.write_text(_edit(default_text, "plant", "K_s", "-363.0"))
    out = tmp_path / "run.csv"
    p = subprocess.run([sys.executable, "-m", "lfjc.cli", "simulate", "--controller", "lqr", "--reference", "sine",
                        "--config", str(bad), "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "[plant].K_s" in lines[0] and str(bad) in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists()


# --- physical bounds, cross-checks, budgets (issue 14) --------------------------------------

def test_bound_errors_give_the_value_and_the_reason(default_text):
    with pytest.raises(ConfigError) as exc:
        parse_config(_edit(default_text, "sampling", "sample_rate", "2.0"), "cfg.toml")
    s = str(exc.value)
    assert s.startswith("cfg.toml: [sampling].sample_rate = 2.0: below 100 Hz:"), s
    assert "velocity filter" in s and "\n" not in s


@pytest.mark.parametrize("section,key,value,needle", [
    ("reference", "offset", "1e300", "[reference].offset = 1e+300: above 0.4 m"),
    ("agdi", "C_hat_max_o", "1e300", "[agdi].C_hat_max_o = 1e+300: above 1000"),
    ("sampling", "rk4_substeps", "1000000000", "[sampling].rk4_substeps = 1000000000: above 64"),
    ("hardware", "dac_bits", "2000", "[hardware].dac_bits = 2000: above 24 bits"),
    ("reference", "duration", "1e7", "[reference].duration = 10000000.0: above 3600 s"),
])
def test_issue_14_values_are_refused(default_text, section, key, value, needle):
    with pytest.raises(ConfigError, match=re.escape(needle)):
        parse_config(_edit(default_text, section, key, value), "cfg.toml")


def test_the_default_and_rig_overlay_are_inside_every_bound(cfg):
    from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
    apply_twin_overlay(cfg, default_twin_overlay())


def test_plant_modes_are_the_documented_ones(cfg):
    from lfjc.core.config import plant_modes
    lam = plant_modes(cfg.plant)
    # coupled mode sqrt(K_s (1/J_eq + 1/m_jc)) = 37.7 rad/s undamped (plant-and-hardware.md)
    assert max(abs(lam)) == pytest.approx(37.1, abs=0.2)
    assert min(abs(lam)) < 1e-9  # the cart's position is an integrator
    # the twin's mismatch factors act as the changed parameters would
    import numpy as np
    twin = plant_modes(cfg.plant, 1.5, 0.5, 2.0, 0.3)
    changed = cfg.replace("plant", K_s=1.5 * cfg.plant.K_s, m_jc=0.5 * cfg.plant.m_jc,
                          B_eq=cfg.plant.B_eq + 2.0, B_eqjc=cfg.plant.B_eqjc + 0.3).plant
    np.testing.assert_allclose(np.sort_complex(twin), np.sort_complex(plant_modes(changed)), rtol=1e-12, atol=1e-12)
    assert max(abs(twin)) > max(abs(lam)) * 1.2


def test_a_spring_mode_above_nyquist_is_refused_for_simulate_and_codegen_alike(default_text, tmp_path, capsys):
    from lfjc.cli import main
    text = _edit(_edit(default_text, "plant", "K_s", "1e5"), "plant", "m_jc", "0.01")
    bad = tmp_path / "stiff.toml"
    bad.write_text(text)
    for argv in (["simulate", "--controller", "agdi", "--reference", "sine", "--out", str(tmp_path / "o.csv")],
                 ["codegen", "--out", str(tmp_path / "gen")]):
        assert main(argv + ["--config", str(bad)]) == 2
        err = capsys.readouterr().err
        assert "Nyquist" in err and len(err.splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stiff.toml"]


def test_rk4_substeps_must_resolve_the_fastest_mode(default_text):
    text = _edit(_edit(_edit(default_text, "plant", "K_s", "1e5"), "plant", "m_jc", "0.05"),
                 "sampling", "rk4_substeps", "1")
    with pytest.raises(ConfigError, match=r"\[sampling\]\.rk4_substeps = 1: .* 2 substeps at least"):
        parse_config(text, "cfg.toml")
    parse_config(_edit(text, "sampling", "rk4_substeps", "2"), "cfg.toml")  # and 2 are enough


def test_run_budgets_are_checked_before_a_run(cfg):
    from lfjc.core.config import MAX_SAMPLES, check_run, run_budget_problem
    assert run_budget_problem(1000.0, 4, 3600.0) is None
    assert "samples" in run_budget_problem(10000.0, 4, 3600.0)
    assert "plant steps" in run_budget_problem(1000.0, 64, 3000.0)
    assert MAX_SAMPLES == 3_600_000
    check_run(cfg, duration=10.0, frequency=1.0, amplitude=0.1)
    with pytest.raises(ConfigError, match=r"^--amplitude 0.35: amplitude \+ \|offset\|"):
        check_run(cfg, amplitude=0.35)
    fast = cfg.replace("sampling", sample_rate=10000.0)
    with pytest.raises(ConfigError, match=r"^--duration 3600: 3.6e\+07 samples"):
        check_run(fast, duration=3600.0)


def test_replace_runs_the_choice_and_type_checks_and_hashes_again(cfg):
    with pytest.raises(ConfigError, match=r"\[two_loop\].prefilter: must be one of"):
        cfg.replace("two_loop", prefilter="bogus")
    with pytest.raises(ConfigError, match=r"\[plant\].K_s: expected a number"):
        cfg.replace("plant", K_s="stiff")
    with pytest.raises(ConfigError, match=r"\[plant\].K_spring: unknown key"):
        cfg.replace("plant", K_spring=1.0)
    with pytest.raises(ConfigError, match=r"\[sampling\].rk4_substeps: expected an integer"):
        cfg.replace("sampling", rk4_substeps=2.5)
    with pytest.raises(ConfigError, match=r"\[velocity_filter\].cutoff_hz"):  # a cross-check
        cfg.replace("sampling", sample_rate=100.0)
    assert cfg.replace("plant", K_s=cfg.plant.K_s) is cfg  # nothing changed: same config, same hash
    new = cfg.replace("plant", K_s=400)
    assert isinstance(new.plant.K_s, float) and new.plant.K_s == 400.0
    assert new.sha256 != cfg.sha256
    import hashlib
    assert new.sha256 == hashlib.sha256(new.to_toml().encode()).hexdigest()
    assert parse_config(new.to_toml()).sha256 == new.sha256  # the file it would be written as


def test_special_files_are_refused_as_configs(tmp_path):
    import os
    from lfjc.core.config import load_config
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for p, needle in ((fifo, "not a regular file"), ("/dev/zero", "not a regular file"),
                      (tmp_path, "is a directory")):
        with pytest.raises(ConfigError, match=needle):
            load_config(p)


def test_critical_damping_computes_c2_c4_and_free_reads_them(cfg, default_text):
    """damping = "critical": c2 = c1^2/4, c4 = c3^2/4 exactly (one rule, lfjc.core.config);
    "free": the stored values, which for the 2026-12-13 defaults differ in the 5th digit."""
    from lfjc.core.config import PROJECT_ROOT, critically_damped, load_config
    t = cfg.two_loop
    assert t.damping == "critical"
    assert (t.c2, t.c4) == (critically_damped(t.c1), critically_damped(t.c3)) == (t.c1**2 / 4, t.c3**2 / 4)
    old = load_config(PROJECT_ROOT / "configs/tuning/defaults_2026-12-13.toml").two_loop
    assert old.damping == "free" and (old.c2, old.c4) == (12822.0, 2500.5)
    assert old.c2 != old.c1**2 / 4 and old.c2 == pytest.approx(old.c1**2 / 4, rel=1e-4)
    free = default_text.replace('\ndamping = "critical"', '\ndamping = "free"', 1).replace(
        "[two_loop]\n", "[two_loop]\nc2 = 2000.0\nc4 = 500.0\n", 1)
    f = parse_config(free, "f.toml").two_loop
    assert (f.c1, f.c2, f.c3, f.c4) == (t.c1, 2000.0, t.c3, 500.0)
    # the file written back does not give the derived keys, and reads back the same
    assert "c2 =" not in cfg.to_toml() and "c2 = 2000.0" in parse_config(free, "f.toml").to_toml()
    assert parse_config(cfg.to_toml(), "t.toml").two_loop == t


def test_derived_gains_given_twice_are_refused(cfg, default_text):
    text = default_text.replace("[two_loop]\n", "[two_loop]\nc4 = 513.13\n", 1)
    with pytest.raises(ConfigError, match=r'\[two_loop\]\.c4: computed from c3 \(damping = "critical"\)'):
        parse_config(text, "c.toml")
    # replace: a new c1 moves c2; a c2 that follows the rule (a bandwidth scaling) is
    # accepted, another one refused; switching to "free" keeps the values and frees them
    t = cfg.two_loop
    r = cfg.replace("two_loop", c1=2 * t.c1).two_loop
    assert (r.c2, r.c4) == ((2 * t.c1) ** 2 / 4, t.c4)
    s = cfg.replace("two_loop", c1=t.c1 * 0.7, c2=t.c2 * 0.49, c3=t.c3 * 0.7, c4=t.c4 * 0.49).two_loop
    assert s.c2 == pytest.approx(t.c2 * 0.49, rel=1e-12)
    # a c2 off the rule (lfjc tune moves it on its own) frees the section: the file written
    # from it says damping = "free" and gives c2, c4 once
    off = cfg.replace("two_loop", c2=t.c2 * 1.01)
    assert (off.two_loop.damping, off.two_loop.c2, off.two_loop.c4) == ("free", t.c2 * 1.01, t.c4)
    assert parse_config(off.to_toml(), "off.toml").two_loop == off.two_loop
    with pytest.raises(ConfigError, match=r"\[two_loop\]\.c2: computed from c1"):
        cfg.replace("two_loop", damping="critical", c2=t.c2 * 1.01)
    fr = cfg.replace("two_loop", damping="free", c2=1000.0).two_loop
    assert (fr.damping, fr.c2, fr.c4) == ("free", 1000.0, t.c4)
    back = cfg.replace("two_loop", damping="free", c2=1000.0).replace("two_loop", damping="critical").two_loop
    assert back == t


def test_lqr_design_is_a_checked_choice(default_text):
    text = default_text.replace('design = "delay"', 'design = "kalman"', 1)
    with pytest.raises(ConfigError, match=r"\[lqr\]\.design"):
        parse_config(text, "c.toml")
    text = default_text.replace("discrete = true ", "discrete = false", 1)
    with pytest.raises(ConfigError, match=r'design = "delay": needs discrete = true'):
        parse_config(text, "c.toml")
    assert parse_config(text.replace('design = "delay"', 'design = "state"', 1), "c.toml").lqr.design == "state"


def test_every_section_is_a_typed_attribute_of_the_config(cfg):
    import typing

    from lfjc.core.config import SECTIONS, Config
    props = {n for n in dir(Config) if isinstance(getattr(Config, n), property)}
    assert props == set(SECTIONS)
    for name, cls in SECTIONS.items():
        assert typing.get_type_hints(getattr(Config, name).fget)["return"] is cls, name
        assert isinstance(getattr(cfg, name), cls)
