"""``lfjc compare``: the files it writes, their keys, and its argument errors."""

import json
import subprocess
import sys

import pytest

from lfjc.cli import main
from lfjc.studies.compare import BANDWIDTH_SCALES, LQR_R_SCALES, run_compare

FIGURES = ("fig4_square.png", "fig5_sine.png", "fig6_voltage.png", "fig_tradeoff.png")


@pytest.fixture(scope="module")
def short_study(cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "nested" / "dir"
    res = run_compare(cfg, out, duration=3.0, sensor="ideal")
    return out, res


@pytest.mark.slow
def test_compare_writes_results_report_and_four_figures(short_study):
    out, _ = short_study
    for name in ("results.json", "report.md") + FIGURES:
        f = out / name
        assert f.is_file() and f.stat().st_size > 0, f"{name} missing or empty"
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{name} is not a PNG"
    assert not list(out.glob("*.tmp*")), "temporary files left behind"


@pytest.mark.slow
def test_results_json_has_the_documented_layout(short_study):
    out, res = short_study
    data = json.loads((out / "results.json").read_text())
    assert data == json.loads(json.dumps(res))
    for key in ("scenario", "units", "T", "sim", "tradeoff"):
        assert key in data, f"results.json lacks {key!r}"
    assert data["T"] == 3.0
    for sc in ("square", "sine"):
        for lab in ("LQR", "GDI", "AGDI"):
            cell = data["sim"][sc][lab]
            for k in ("itae_xc", "itae_xjc", "peak_u"):
                assert isinstance(cell[k], float) and cell[k] >= 0, f"sim.{sc}.{lab}.{k} = {cell.get(k)}"
        assert len(data["tradeoff"][sc]["LQR"]) == len(LQR_R_SCALES) >= 5
        for lab in ("GDI", "AGDI"):
            assert len(data["tradeoff"][sc][lab]) == len(BANDWIDTH_SCALES) >= 5
        for pts in data["tradeoff"][sc].values():
            assert all(len(p) == 3 and p[0] > 0 for p in pts), "tradeoff points are [rms_u, itae_xc, itae_xjc]"
    assert set(data["deviation_study"]) == {"linear", "quadratic"}


@pytest.mark.slow
def test_report_has_both_tables_with_paper_ratios(short_study):
    out, _ = short_study
    text = (out / "report.md").read_text()
    assert "Table 1" in text and "Table 2" in text
    assert "0.995" in text and "0.211" in text and "0.733" in text and "0.084" in text, \
        "paper's AGDI/LQR ratios missing from the report"
    assert "quadratic" in text and "linear" in text


def test_compare_rejects_bad_arguments_with_exit_2(tmp_path, capsys):
    assert main(["compare", "--out", str(tmp_path / "x"), "--duration", "-1"]) == 2
    assert main(["compare", "--out", str(tmp_path / "x"), "--sensor", "wrong"]) == 2
    assert main(["compare"]) == 2
    f = tmp_path / "file"
    f.write_text("")
    assert main(["compare", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and all(line.startswith("lfjc: error:") for line in err), err
    assert not (tmp_path / "x").exists(), "nothing may be written on bad arguments"


@pytest.mark.slow
def test_compare_cli_runs_end_to_end(tmp_path):
    out = tmp_path / "cmp"
    r = subprocess.run([sys.executable, "-m", "lfjc.cli", "compare", "--duration", "2", "--sensor", "rig",
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "results.json").read_text())
    assert data["scenario"]["sensor"] == "rig"
