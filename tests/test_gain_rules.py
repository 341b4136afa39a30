"""The config's rules for live gains, held twice and compared here: in Python
(``lfjc.core.config.gain_rules_problem``, what ``lfjc run --gains`` checks before it writes the
harness's flat file) and in C (``ctrl_gains_check`` in firmware_harness/src/controllers.c, from
the constants codegen emits into ``lfjc_<law>.h``; what ``lfjc_fw`` checks at the start and on
every SIGUSR1 reload, so a flat file written by hand is held to the same rules).

The property: for any gains file, the harness takes it exactly when Python does, and when both
refuse they name the same gain. Values are drawn at and just beside every bound."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lfjc.core.config import gain_rules, gain_rules_problem
from lfjc.derive import build_controller
from lfjc.hardware import harness

LAWS = ("lqr", "lqi", "gdi", "agdi")


@pytest.fixture(scope="module")
def checker(harness_build_dir):
    return harness_build_dir / "tests" / "gains_check"


def _flat(law, values) -> str:
    lines = ["lfjc_fw_gains 1", f"controller {law.name}", f"structure_sha256 {harness.structure_sha256(law.name)}"]
    return "\n".join(lines + [f"gain {n} {float(v)!r}" for n, v in zip(law.param_names, values)]) + "\n"


def _candidates(rules, i, default):
    """Values for gain i: the config's, each bound, the doubles beside it, far outside."""
    out = [default, -default, 0.0, 1e300, -1e300]
    if rules.bounded[i]:
        for b in (rules.lo[i], rules.hi[i]):
            out += [b, math.nextafter(b, -math.inf), math.nextafter(b, math.inf)]
    return out


def _gains(cfg, law):
    rules = gain_rules(cfg, law.param_names)
    default = [float(v) for v in law.p]

    @st.composite
    def draw(d):
        v = list(default)
        for i in d(st.lists(st.integers(0, law.n_p - 1), max_size=4)):
            v[i] = d(st.sampled_from(_candidates(rules, i, default[i])))
        for i, j in rules.squared_quarter:  # mostly consistent, sometimes not
            if d(st.booleans()):
                v[j] = v[i] * v[i] / 4
        return v
    return rules, draw()


@pytest.mark.parametrize("name", LAWS)
def test_the_harness_takes_a_gains_file_exactly_when_python_does(cfg, checker, tmp_path_factory, name):
    law = build_controller(name, cfg)
    rules, gains = _gains(cfg, law)
    d = tmp_path_factory.mktemp(f"rules_{name}")
    seen = {"taken": 0, "refused": 0}

    @settings(max_examples=120, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(gains)
    def check(values):
        f = d / "g.txt"
        f.write_text(_flat(law, values))
        c = subprocess.run([str(checker), name, str(f)], capture_output=True, text=True, timeout=30).stdout.strip()
        py = gain_rules_problem(rules, values)
        if py is None:
            assert c == "ok", (values, c)
            seen["taken"] += 1
        else:
            assert c != "ok", (values, py)
            assert c.split(": ")[2].split(" ")[0] == py.split(" ")[0], (c, py)  # the same gain
            seen["refused"] += 1
    check()
    assert seen["taken"] and (seen["refused"] or not any(rules.bounded)), seen


def test_each_kind_of_rule_is_held_by_the_harness(cfg, checker, tmp_path):
    """One file per rule of AGDI's: a bound (open and closed ends), the order
    C_hat0_o <= C_hat_max_o, c2 = c1^2/4; and the config's own gains are taken."""
    law = build_controller("agdi", cfg)
    names, p = law.param_names, [float(v) for v in law.p]

    def edited(**kw):
        v = list(p)
        for k, x in kw.items():
            v[names.index(k)] = x
        return v
    # needles in both spellings: C prints %.17g ("0", "1.0000000000000001e+300"), Python repr
    cases = {("ok",): p,
             ("c1 = 0", "outside (0", "100000"): edited(c1=0.0, c2=0.0),
             ("prefilter_position_factor = 5", "outside (0", ", 5"): edited(prefilter_position_factor=5.0),
             ("C_hat_max_o = 1", "e+300: outside (0", "1000"): edited(C_hat_max_o=1e300),
             ("C_hat0_o = 7", "must not exceed C_hat_max_o = 6"): edited(C_hat0_o=7.0, C_hat_max_o=6.0),
             ("c2 = 5", "must be c1^2/4"): edited(c2=5.0)}
    files = []
    for k, v in enumerate(cases.values()):
        files.append(tmp_path / f"g{k}.txt")
        files[-1].write_text(_flat(law, v))
    out = subprocess.run([str(checker), "agdi", *map(str, files)], capture_output=True, text=True,
                         timeout=30).stdout.splitlines()
    assert len(out) == len(cases)
    rules = gain_rules(cfg, names)
    for (needles, v), line in zip(cases.items(), out):
        problem = gain_rules_problem(rules, v)  # Python says the same
        if needles == ("ok",):
            assert line == "ok" and problem is None, (line, problem)
        else:
            assert all(n in line for n in needles) and all(n in problem for n in needles), (needles, line, problem)


def test_lfjc_run_fills_in_the_derived_gains_and_holds_a_given_one_to_the_rule(cfg, tmp_path):
    """``damping = "critical"``: a gains TOML with c1 alone gets c2 = c1^2/4 (as a config
    would), one with another c2 is refused in one line."""
    law = build_controller("gdi", cfg)
    s = harness.structure_sha256("gdi")
    g = tmp_path / "g.toml"
    g.write_text("c1 = 60.0\n")
    _, values = harness.gains_file_text(g, law, s, cfg)
    assert values["c1"] == 60.0 and values["c2"] == 900.0
    g.write_text("c1 = 60.0\nc2 = 901.0\n")
    with pytest.raises(ValueError, match=r"c2 = 901.0: must be c1\^2/4 = 900.0"):
        harness.gains_file_text(g, law, s, cfg)
    assert np.isclose(cfg.two_loop.c2, cfg.two_loop.c1 ** 2 / 4)
