"""``lfjc paper-conditions``: the ordering counted from the cells it reports, and the Pareto
bound is the spring deflection's ITAE (quick subset of the family)."""

from __future__ import annotations

import json

import pytest

from lfjc import cli
from lfjc.studies.compare import deflection_itae
from lfjc.studies.paper_conditions import CELLS


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("pc")
    assert cli.main(["paper-conditions", "--quick", "--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


@pytest.mark.slow
def test_counts_follow_from_the_cells(study):
    _, res = study
    rows = res["conditions"]
    assert {(r["prefilter"], r["deviation"]) for r in rows} >= {("governed", "linear"), ("none", "quadratic")}
    for r in rows:
        for sc, key in CELLS:
            vals = {lab: r["itae"][lab][sc][key] for lab in ("LQR", "GDI", "AGDI")}
            assert r["lowest"][f"{sc} {key}"] == min(vals, key=vals.get)
            assert r["agdi_ratio_to_lqr"][f"{sc} {key}"] == pytest.approx(vals["AGDI"] / vals["LQR"])
        assert r["agdi_wins"] == sum(v == "AGDI" for v in r["lowest"].values())
    # A weaker LQR (R x100) has a larger ITAE than Bryson's in every cell.
    by = {(r["prefilter"], r["deviation"], r["lqr_r_scale"]): r for r in rows}
    for (pre, dev, rs), r in by.items():
        if rs == 100.0:
            base = by[(pre, dev, 1.0)]
            assert all(r["itae"]["LQR"][sc][k] > base["itae"]["LQR"][sc][k] for sc, k in CELLS)


@pytest.mark.slow
def test_pareto_bound_and_points(study, cfg):
    out, res = study
    from lfjc.derive import build_controller
    from lfjc.sim.simulate import ClosedLoop
    base = ClosedLoop(cfg, build_controller("lqr", cfg), "ideal").run("sine", 10.0)
    assert res["pareto"]["sine"]["deflection_bound"] == pytest.approx(deflection_itae(cfg, base), rel=1e-12)
    for sc in ("square", "sine"):
        p = res["pareto"][sc]
        for lab in ("GDI", "AGDI"):
            for _, a, j in p["points"][lab]:
                assert a + j >= 0.95 * p["deflection_bound"] or sc == "square"
        assert (out / f"pareto_{sc}.png").stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "against this LQR" in report


def test_bad_output_path_is_one_line(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert cli.main(["paper-conditions", "--quick", "--out", str(tmp_path / "f")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
