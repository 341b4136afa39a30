"""Foreign logs through ``lfjc identify``: one excited run of the twin, written as the project's
own ``.mat`` and as the files other software writes (QUARC "To Host File" matrices in MATLAB v4
and v5, Simulink "Structure With Time", "Structure", "Array" and Scope data, a CSV of another
tool with its own column names and units), read with the ``--columns`` mappings of the README.

A rig log of QUARC or Simulink holds the encoder positions of both carts and the commanded
voltage, and no true state: mapped onto ``x_c, x_jc`` (the README's mappings) and without
measured positions, they are what identification fits (``lfjc.core.log_schema.
measured_positions``); mapped onto ``y_x_c, y_x_jc`` directly, the same. Every file here holds
the native log's measured positions, so each identifies what the native log identifies.
"""

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio

from lfjc.cli import main
from lfjc.core.config import load_config
from lfjc.derive.lqr import build_lqr
from lfjc.io.logs import load_log, log_metrics, write_result
from lfjc.sim.twin import TwinLoop
from lfjc.studies.identify import FIT_PARAMS, read_log

DURATION = 0.3   # s: 300 samples (identification needs 200); a fit of about a second
INTERVAL = 25    # samples per shooting interval: the shorter fit of this short log
# K_s and B_eqjc off the config's, and position noise: the fit is not the starting config's
# values (checked) nor, with the noise, exactly the truth, so agreeing to 1e-9 says that the same
# samples went in
TWIN = {"mismatch_K_s": 1.15, "mismatch_B_eqjc": 1.4, "noise_std": 5e-5, "noise_seed": 7}

QUARC = "r=data:2,x_c=data:3,x_jc=data:4,u=data:5"

# name -> (file, --columns or None, the position columns identification reads)
FORMATS = {
    "quarc_v5": ("quarc_v5.mat", QUARC, ("x_c", "x_jc")),
    "quarc_v4": ("quarc_v4.mat", QUARC, ("x_c", "x_jc")),
    "quarc_v5_measured_names": ("quarc_v5.mat", "r=data:2,y_x_c=data:3,y_x_jc=data:4,u=data:5",
                                ("y_x_c", "y_x_jc")),
    "simulink_structure_with_time": ("simout.mat", "r=simout:1,x_c=simout:2,x_jc=simout:3,u=simout:4",
                                     ("x_c", "x_jc")),
    "simulink_structure_with_time_labels": ("labelled.mat", None, ("x_c", "x_jc")),
    "simulink_structure": ("structure.mat", "t=tout,r=simout:1,x_c=simout:2,x_jc=simout:3,u=simout:4",
                           ("x_c", "x_jc")),
    "simulink_array": ("array.mat", "t=tout,x_c=yout:1,x_jc=yout:2,u=yout:3,r=yout:4", ("x_c", "x_jc")),
    "scope_structure_with_time": ("scope.mat", "r=ScopeData:1,x_c=ScopeData:2,x_jc=ScopeData:3,u=ScopeData:4",
                                  ("x_c", "x_jc")),
    "scope_array": ("scope_array.mat", "t=ScopeData1:1,r=ScopeData1:2,x_c=ScopeData1:3,x_jc=ScopeData1:4,"
                                       "u=ScopeData1:5", ("x_c", "x_jc")),
    "matlab_named_true": ("named.mat", None, ("x_c", "x_jc")),
    "csv_mm": ("other.csv", "t=time_s,u=volts,x_c=cart_mm*0.001,x_jc=joint_mm*0.001,r=ref_mm*0.001",
               ("x_c", "x_jc")),
}
SCALED = {"csv_mm"}   # positions written in mm and scaled back: within an ulp or two, not equal


@pytest.fixture(scope="module")
def logs(cfg, tmp_path_factory):
    """The native log (``native.mat``, what ``lfjc simulate --log X.mat`` writes) and every
    foreign file of :data:`FORMATS`, holding its t, r, measured positions and u."""
    d = tmp_path_factory.mktemp("foreign")
    res = TwinLoop(cfg.replace("twin", **TWIN), build_lqr(cfg)).run("chirp", DURATION)
    write_result(res, d / "native.mat")
    c = load_log(d / "native.mat")
    t, r, xc, xjc, u = c["t"], c["r"], c["y_x_c"], c["y_x_jc"], c["u"]
    col = lambda a: a.reshape(-1, 1)  # noqa: E731
    quarc = np.vstack([t, r, xc, xjc, u])       # QUARC "To Host File": row 1 time, a row per signal
    sio.savemat(d / "quarc_v5.mat", {"data": quarc})
    sio.savemat(d / "quarc_v4.mat", {"data": quarc}, format="4")
    values = np.column_stack([r, xc, xjc, u])
    sio.savemat(d / "simout.mat", {"simout": {"time": col(t), "blockName": "rig/To Workspace",
                                              "signals": {"values": values, "dimensions": 4, "label": ""}}})
    sio.savemat(d / "labelled.mat", {"simout": {"time": col(t), "signals": {
        "values": values, "dimensions": 4, "label": "r,x_c,x_jc,u"}}})
    sio.savemat(d / "structure.mat", {"tout": col(t), "simout": {"time": np.zeros((0, 0)), "signals": {
        "values": values, "dimensions": 4, "label": ""}}})
    sio.savemat(d / "array.mat", {"tout": col(t), "yout": np.column_stack([xc, xjc, u, r])})
    # a Scope's "Structure With Time": one element of signals per axes (port)
    ports = np.empty((1, 2), dtype=[("values", object), ("dimensions", object), ("label", object),
                                    ("title", object), ("plotStyle", object)])
    ports[0, 0] = (np.column_stack([r, xc, xjc]), 3, "", "positions", np.zeros((1, 3)))
    ports[0, 1] = (col(u), 1, "", "voltage", np.zeros((1, 1)))
    sio.savemat(d / "scope.mat", {"ScopeData": {"time": col(t), "signals": ports, "blockName": "rig/Scope"}})
    sio.savemat(d / "scope_array.mat", {"ScopeData1": np.column_stack([t, r, xc, xjc, u])})  # [t, y...]
    sio.savemat(d / "named.mat", {"t": col(t), "r": col(r), "x_c": col(xc), "x_jc": col(xjc), "u": col(u)})
    lines = ["time_s,volts,cart_mm,joint_mm,ref_mm,note"]
    lines += [f"{t[k]:.17g},{u[k]:.17g},{xc[k] * 1e3:.17g},{xjc[k] * 1e3:.17g},{r[k] * 1e3:.17g},nan"
              for k in range(t.size)]
    (d / "other.csv").write_text("\n".join(lines) + "\n")
    return d


@pytest.mark.parametrize("name", sorted(FORMATS))
def test_every_layout_reads_the_native_samples_for_identification(logs, name):
    f, columns, position_columns = FORMATS[name]
    native, log = read_log(logs / "native.mat"), read_log(logs / f, columns)
    assert native.position_columns == ("y_x_c", "y_x_jc")
    assert log.position_columns == position_columns
    assert log.T_s == native.T_s
    np.testing.assert_array_equal(log.t, native.t)
    np.testing.assert_array_equal(log.u, native.u)
    if name in SCALED:   # x 1e3, printed with 17 digits, x 0.001: two roundings
        np.testing.assert_allclose(log.pos, native.pos, rtol=4 * np.finfo(float).eps, atol=0)
    else:
        np.testing.assert_array_equal(log.pos, native.pos)


def test_the_readme_gives_these_mappings():
    """Each ``lfjc identify FILE --columns MAP`` of the README's "Command-line conventions" is
    one of the mappings tested here."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    given = re.findall(r"^lfjc identify \S+ +--columns (\S+) ", text, re.M)
    assert len(given) >= 6, given
    tested = {columns for _, columns, _ in FORMATS.values()}
    assert [m for m in given if m not in tested] == []


def test_analyze_reads_a_mapping_onto_the_measured_names(logs):
    by_true = log_metrics(load_log(logs / "quarc_v5.mat", QUARC))
    by_measured = log_metrics(load_log(logs / "quarc_v5.mat", FORMATS["quarc_v5_measured_names"][1]))
    assert by_true == by_measured


def _identify(path, *args):
    """``lfjc identify`` in this process: the identified values (from the saved config, full
    precision) and their 1-sigma (from its header) by parameter, and what it printed."""
    out = path.parent / f"{path.stem}.identified.toml"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["identify", str(path), "--save-config", str(out), "--interval", str(INTERVAL), *args])
    assert rc == 0, buf.getvalue()
    text = out.read_text()
    plant = load_config(out).plant
    out.unlink()
    sigma = {n: float(re.search(rf"^# {n} = \S+ \+/- (\S+) ", text, re.M)[1]) for n in FIT_PARAMS}
    return {n: getattr(plant, n) for n in FIT_PARAMS}, sigma, buf.getvalue()


@pytest.fixture(scope="module")
def native(logs, cfg):
    """The native log's identification, as ``lfjc identify`` runs it."""
    values, sigma, printed = _identify(logs / "native.mat")
    assert "positions from y_x_c,y_x_jc\n" in printed, printed
    # off the starting config by many sigmas: an agreement below is not that of the start
    assert all(abs(values[n] - getattr(cfg.plant, n)) > 3 * sigma[n] for n in ("K_s", "B_eqjc")), values
    return values, sigma


# Same samples, same fit: the fit is a deterministic function of the samples (the same IPOPT
# iterations), so the values agree to rounding (bit for bit where the samples are; 1e-15 after
# the two roundings of the mm-scaled CSV, which the fast test above bounds to 4 ulp). 1e-9
# relative leaves room for that and is below a millionth of each 1-sigma (checked): any
# difference in the data the fit can see at all is far beyond it.
REL = 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FORMATS))
def test_lfjc_identify_on_each_foreign_layout_gives_the_native_result(logs, native, name):
    f, columns, position_columns = FORMATS[name]
    values0, sigma0 = native
    args = ["--columns", columns] if columns else []
    if name == "csv_mm":  # the second log of --validate is read with the same mapping
        args += ["--validate", str(logs / f)]
    values, sigma, printed = _identify(logs / f, *args)
    for n in FIT_PARAMS:
        assert REL * abs(values0[n]) < 1e-6 * sigma0[n], n
        assert values[n] == pytest.approx(values0[n], rel=REL, abs=0), n
        assert sigma[n] == sigma0[n], n    # the header's 3 digits
    head = next(ln for ln in printed.splitlines() if ln.startswith("log "))
    assert f"positions from {','.join(position_columns)}" in head, head
    assert ("rig log" in head) == (position_columns == ("x_c", "x_jc")), head
    if name == "csv_mm":
        assert any(ln.startswith(f"validation on {logs / f}: fit x_c = ") for ln in printed.splitlines()), printed


# A log without both carts' positions: one line naming what is missing, exit 2, nothing written.
REFUSED = [
    ("quarc_v5.mat", "r=data:2,u=data:5", "no positions: neither x_c,x_jc (true, or a rig log's encoder "
                                          "positions) nor y_x_c,y_x_jc (measured)"),
    ("other.csv", "t=time_s,u=volts,r=ref_mm*0.001", "no positions: neither x_c,x_jc"),
    ("array.mat", "t=tout,u=yout:3,r=yout:4", "no positions: neither x_c,x_jc"),
    ("quarc_v5.mat", "r=data:2,x_c=data:3,u=data:5", "positions x_c only: both carts' positions are needed"),
    ("quarc_v5.mat", "r=data:2,x_c=data:3,y_x_jc=data:4,u=data:5", "positions x_c,y_x_jc only"),
    ("quarc_v5.mat", "r=data:2,x_c=data:3,x_jc=data:4,y_x_c=data:3,u=data:5",
     "no measured positions to identify from: y_x_c,y_x_jc, or x_c,x_jc in a log without measured ones "
     "(the log has y_x_c,x_c,x_jc)"),
    ("quarc_v5.mat", "r=data:2,speed=data:3", "unknown name 'speed', expected one of t,r,x_c,x_jc,v_c,v_jc,u,"
                                              "y_x_c,y_x_jc,y_v_c,y_v_jc"),
]


@pytest.mark.parametrize("f,columns,needle", REFUSED, ids=[
    "quarc_neither", "csv_neither", "array_neither", "one_cart", "mixed_kinds", "measured_pair_incomplete",
    "unknown_name"])
def test_a_log_without_positions_to_fit_is_one_line_naming_what_is_missing(logs, tmp_path, capsys, f, columns,
                                                                           needle):
    out = tmp_path / "id.toml"
    assert main(["identify", str(logs / f), "--columns", columns, "--save-config", str(out)]) == 2
    cap = capsys.readouterr()
    lines = cap.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("lfjc: error: ") and needle in lines[0], cap.err
    assert cap.out == "" and list(tmp_path.iterdir()) == []
