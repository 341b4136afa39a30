"""docs/python-api.md: every ```python block runs, in order, in one namespace."""

import os
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.docs

DOC = Path(__file__).resolve().parents[1] / "docs" / "python-api.md"


def blocks():
    return re.findall(r"^```python\n(.*?)^```", DOC.read_text(encoding="utf-8"), flags=re.S | re.M)


def test_the_page_has_examples_of_each_part():
    text = "\n".join(blocks())
    for needle in ("load_config", "build_controller", "ClosedLoop", "plant_statespace", "generate(",
                   "export_tree", "load_log", "write_result", "plot_run", "identify(", "replay("):
        assert needle in text, needle


def test_every_python_block_runs(tmp_path, monkeypatch):
    import matplotlib
    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    ns = {"__name__": "python_api_doc"}
    for k, code in enumerate(blocks()):
        exec(compile(code, f"{DOC.name} block {k + 1}", "exec"), ns)
    for f in ("run.csv", "run.mat", "quarc.mat", "agdi_square.pdf", "disturbed.png", "fit.png",
              "casadi_functions/index.json"):
        assert (tmp_path / f).is_file(), f
    assert os.path.getsize(tmp_path / "disturbed.png") > 10_000
