"""docs/python-api.md: every ```python block runs, in order, in one namespace, and prints what
the ```text block right after it shows (numbers to the last digit the page prints)."""

import os
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.docs

DOC = Path(__file__).resolve().parents[1] / "docs" / "python-api.md"


def blocks():
    return [code for code, _ in blocks_and_output()]


def blocks_and_output():
    """``[(python code, the text block right after it or None)]``."""
    found = re.findall(r"^```python\n(.*?)^```\n(?:\n?```text\n(.*?)^```\n)?", DOC.read_text(encoding="utf-8"),
                       flags=re.S | re.M)
    return [(code, out if out else None) for code, out in found]


NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _same_output(shown: str, printed: str) -> bool:
    """The same text, numbers equal to within one unit of the last digit ``shown`` prints
    (the page rounds what a run prints on one machine; another CPU may round the last digit
    the other way)."""
    a, b = NUMBER.split(shown), NUMBER.split(printed)
    na, nb = NUMBER.findall(shown), NUMBER.findall(printed)
    if a != b or len(na) != len(nb):
        return False
    for x, y in zip(na, nb):
        mant = x.lower().split("e")[0]
        exp = int(x.lower().split("e")[1]) if "e" in x.lower() else 0
        decimals = len(mant.split(".")[1]) if "." in mant else 0
        if abs(float(x) - float(y)) > 10.0 ** (exp - decimals) * (1 + 1e-9):
            return False
    return True


def test_the_page_has_examples_of_each_part():
    text = "\n".join(blocks())
    for needle in ("load_config", "build_controller", "ClosedLoop", "plant_statespace", "generate(",
                   "export_tree", "load_log", "write_result", "plot_run", "identify(", "replay("):
        assert needle in text, needle


def test_every_python_block_runs(tmp_path, monkeypatch):
    import matplotlib
    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    import contextlib
    import io

    ns = {"__name__": "python_api_doc"}
    for k, (code, shown) in enumerate(blocks_and_output()):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(code, f"{DOC.name} block {k + 1}", "exec"), ns)
        printed = buf.getvalue()
        if printed:
            assert shown is not None, f"block {k + 1} prints, and the page shows no ```text block:\n{printed}"
            assert _same_output(shown, printed), f"block {k + 1}: the page shows\n{shown}\nit prints\n{printed}"
        else:
            assert shown is None, f"block {k + 1} prints nothing, the page shows\n{shown}"
    for f in ("run.csv", "run.mat", "quarc.mat", "agdi_square.pdf", "disturbed.png", "fit.png",
              "casadi_functions/index.json"):
        assert (tmp_path / f).is_file(), f
    assert os.path.getsize(tmp_path / "disturbed.png") > 10_000
