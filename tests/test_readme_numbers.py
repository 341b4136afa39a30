"""The headline numbers in README.md are what the code produces now: a change of gains or of
the law that moves them fails here until the README is updated."""

import re

import pytest

from lfjc.studies.compare import run_compare
from lfjc.core.config import PROJECT_ROOT

pytestmark = pytest.mark.docs


def _readme_row(label):
    text = (PROJECT_ROOT / "README.md").read_text()
    m = re.search(rf"^\| {re.escape(label)} \|(.+)\|$", text, re.M)
    assert m, f"README.md has no table row '| {label} | ...'"
    return [float(c) for c in m.group(1).split("|")]


def test_readme_agdi_to_lqr_ratios_match_lfjc_compare(cfg, tmp_path):
    res = run_compare(cfg, tmp_path, sensor="ideal", sweep=False, figures=False)
    sim = res["sim"]
    got = [sim["square"]["AGDI"]["itae_xc"] / sim["square"]["LQR"]["itae_xc"],
           sim["square"]["AGDI"]["itae_xjc"] / sim["square"]["LQR"]["itae_xjc"],
           sim["sine"]["AGDI"]["itae_xc"] / sim["sine"]["LQR"]["itae_xc"],
           sim["sine"]["AGDI"]["itae_xjc"] / sim["sine"]["LQR"]["itae_xjc"]]
    quoted = _readme_row("this project")
    for name, g, q in zip(("x_c square", "x_jc square", "x_c sine", "x_jc sine"), got, quoted):
        assert g == pytest.approx(q, abs=6e-4), f"README quotes AGDI/LQR {name} = {q}, lfjc compare gives {g:.4f}"
    paper = _readme_row("paper (Tables 1-2)")
    assert paper == [0.733, 0.995, 0.084, 0.211]
