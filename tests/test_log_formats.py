"""Logs in other layouts: .mat written and read back, QUARC and Simulink layouts, --columns."""

import json
import subprocess
import sys

import numpy as np

from lfjc.core.log_schema import HARNESS_TIMING
import pytest
import scipy.io as sio

from lfjc.cli import main
from lfjc.io.logs import LogError, load_log, parse_columns, read_log


def lfjc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "lfjc.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmt")
    out = {}
    for suffix in ("csv", "mat"):
        p = lfjc("simulate", "--controller", "gdi", "--reference", "square", "--duration", "3",
                 "--log", str(d / f"sq.{suffix}"), "--json")
        assert p.returncode == 0 and p.stderr == "", p.stderr
        out[suffix] = (d / f"sq.{suffix}", json.loads(p.stdout))
    return out


def _analyze(*args):
    p = lfjc("analyze", *args, "--json")
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


KEYS = ("itae_xc", "itae_xjc", "iae_xc", "peak_u", "rms_u", "overshoot_xc_pct", "settling_xc_s")


@pytest.mark.slow
def test_mat_round_trip_equals_the_csv_path(runs):
    (csv, sim_csv), (mat, sim_mat) = runs["csv"], runs["mat"]
    a_csv, a_mat = _analyze(str(csv)), _analyze(str(mat))
    for k in KEYS:  # the CSV holds 9 significant digits (lfjc.core.log_schema), the .mat full doubles
        assert (a_mat[k] is None) == (a_csv[k] is None), k
        if sim_csv[k] is None:  # a step figure that did not settle within the run: null in JSON
            assert a_csv[k] is None, k
        else:
            assert a_mat[k] == pytest.approx(sim_csv[k], rel=1e-12), k
            assert a_csv[k] == pytest.approx(sim_csv[k], rel=1e-7), k
    c, m = read_log(csv), load_log(mat)
    for k in c:  # every column, diagnostics included, to the 9 digits of the CSV
        np.testing.assert_allclose(m[k], c[k], rtol=1e-8, atol=0)  # %.9g in the CSV
    meta = json.loads(str(sio.loadmat(mat)["lfjc_meta"][0]))
    assert meta["controller"] == "gdi" and meta["reference"] == "square"
    assert json.loads((mat.parent / "sq.mat.json").read_text())["steps"] == c["t"].size


@pytest.mark.slow
def test_quarc_matrix_layout_with_units(runs, tmp_path):
    """A QUARC "To Host File" matrix: row 1 time, then signals, here in mm and shuffled."""
    c = read_log(runs["csv"][0])
    data = np.vstack([c["t"], c["u"], c["x_jc"] * 1e3, c["r"], c["x_c"] * 1e3])
    f = tmp_path / "quarc.mat"
    sio.savemat(f, {"lfjc_data": data})
    cols = "r=lfjc_data:4,x_c=lfjc_data:5*0.001,x_jc=lfjc_data:3*0.001,u=lfjc_data:2"
    a = _analyze(str(f), "--columns", cols)
    ref = _analyze(str(runs["csv"][0]))
    for k in KEYS:
        assert a[k] == pytest.approx(ref[k], rel=1e-9), k
    # without a mapping the matrix has no names: one line, exit 2
    p = lfjc("analyze", str(f))
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and "--columns" in p.stderr


@pytest.mark.slow
def test_simulink_structure_with_time(runs, tmp_path):
    c = read_log(runs["csv"][0])
    vals = np.column_stack([c["r"], c["x_c"], c["x_jc"], c["u"]])
    sig = {"values": vals, "label": "r,x_c,x_jc,u", "dimensions": 4}
    f = tmp_path / "simout.mat"
    sio.savemat(f, {"simout": {"time": c["t"].reshape(-1, 1), "signals": sig, "blockName": "m/To Workspace"}})
    by_label = _analyze(str(f))
    by_index = _analyze(str(f), "--columns", "r=simout:1,x_c=simout:2,x_jc=simout:3,u=simout:4")
    ref = _analyze(str(runs["csv"][0]))
    for k in KEYS:
        assert by_label[k] == by_index[k] == pytest.approx(ref[k], rel=1e-12), k


@pytest.mark.slow
def test_csv_with_columns_mapping_and_scaling(runs, tmp_path):
    c = read_log(runs["csv"][0])
    f = tmp_path / "other.csv"
    lines = ["time_s,volts,cart_mm,joint_mm,ref_mm,note"]
    for k in range(c["t"].size):
        lines.append(f"{c['t'][k]:.17g},{c['u'][k]:.17g},{c['x_c'][k] * 1e3:.17g},{c['x_jc'][k] * 1e3:.17g},"
                     f"{c['r'][k] * 1e3:.17g},nan")
    f.write_text("\n".join(lines) + "\n")
    cols = "t=time_s,u=volts,x_c=cart_mm*1e-3,x_jc=joint_mm*1e-3,r=ref_mm*0.001"
    a = _analyze(str(f), "--columns", cols)
    ref = _analyze(str(runs["csv"][0]))
    for k in KEYS:
        assert a[k] == pytest.approx(ref[k], rel=1e-9), k
    # a mapped column that is not finite is refused, naming the line
    bad = tmp_path / "bad.csv"
    rows = lines[:5] + ["0.01,nan,0,0,0,0"]
    bad.write_text("\n".join(rows) + "\n")
    p = lfjc("analyze", str(bad), "--columns", cols)
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1, p.stderr
    assert "line 6" in p.stderr and "volts" in p.stderr, p.stderr


@pytest.mark.parametrize("text,needle", [
    ("", "empty mapping"),
    ("x_c", "is not NAME=SOURCE"),
    ("speed=a", "unknown name"),
    ("x_c=a,x_c=b", "given twice"),
    ("x_c=a*1_000", "plain decimal"),
    ("x_c=a*0", "nonzero"),
    ("x_c=M:0", "counts from 1"),
])
def test_bad_columns_mapping(text, needle):
    with pytest.raises(LogError, match=needle):
        parse_columns(text)


def test_mat_refusals(tmp_path, capsys):
    v73 = tmp_path / "v73.mat"
    v73.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 "
                    b"schema 1.00 .".ljust(128, b" ") + b"\x89HDF\r\n\x1a\n" + bytes(400))
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"not a mat file at all" * 10)
    short = tmp_path / "short.mat"
    sio.savemat(short, {"t": np.array([0.0, 0.001, 0.001]), "r": np.zeros(3), "x_c": np.zeros(3),
                        "x_jc": np.zeros(3), "u": np.zeros(3)})
    for f, needle in ((v73, "v7.3 (HDF5)"), (junk, "not a readable MATLAB"), (short, "time does not increase")):
        assert main(["analyze", str(f)]) == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and err.startswith("lfjc: error:") and needle in err, err


def test_mat_size_cap(tmp_path, monkeypatch, capsys):
    import lfjc.io.logs
    f = tmp_path / "big.mat"
    sio.savemat(f, {"t": np.arange(1000) * 1e-3})
    monkeypatch.setattr(lfjc.io.logs, "MAX_MAT_BYTES", 100)
    assert main(["analyze", str(f)]) == 2
    assert "MiB read for a .mat log" in capsys.readouterr().err


@pytest.mark.slow
def test_identify_reads_mat_and_validates_with_a_figure(tmp_path):
    p = lfjc("simulate", "--controller", "lqr", "--reference", "chirp", "--duration", "2",
             "--log", str(tmp_path / "chirp.mat"))
    assert p.returncode == 0, p.stderr
    p = lfjc("simulate", "--controller", "agdi", "--reference", "sine", "--duration", "2",
             "--log", str(tmp_path / "val.csv"))
    assert p.returncode == 0, p.stderr
    png = tmp_path / "fit.png"
    p = lfjc("identify", str(tmp_path / "chirp.mat"), "--save-config", str(tmp_path / "id.toml"),
             "--validate", str(tmp_path / "val.csv"), "--plot", str(png), "--dpi", "80")
    assert p.returncode == 0, p.stderr
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("validation on"))
    fit_xc = float(line.split("fit x_c = ")[1].split(" %")[0])
    assert fit_xc > 99.0, line   # the simulated plant is the config's: the identified one predicts it
    from PIL import Image
    assert Image.open(png).info.get("dpi", (80, 80))[0] == pytest.approx(80, abs=1)


@pytest.mark.slow
def test_lfjc_run_writes_mat_equal_to_its_csv(built_project, tmp_path):
    """In the session's project, its harness built (conftest.py)."""
    run = ["run", "--daq", "sim", "--controller", "gdi", "--reference", "square", "--duration", "1", "--fast"]
    for name in ("r.csv", "r.mat"):
        p = lfjc(*run, "--log", str(tmp_path / name), cwd=built_project)
        assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in tmp_path.iterdir()) == ["r.csv", "r.csv.json", "r.mat", "r.mat.json"]
    c, m = read_log(tmp_path / "r.csv"), load_log(tmp_path / "r.mat")
    assert list(c) == [k for k in m if k in c] and len(c) > 7
    for k in c:
        if k in HARNESS_TIMING:  # per-sample timing of two separate runs
            continue
        np.testing.assert_array_equal(m[k], c[k])
    side = json.loads((tmp_path / "r.mat.json").read_text())
    assert side["steps"] == c["t"].size and side["controller"] == "gdi"


@pytest.mark.slow
def test_lfjc_pil_writes_mat_equal_to_its_csv(project_root, pil_images, tmp_path):
    """In the session's project, its PIL images built (conftest.py)."""
    run = ["pil", "--controller", "lqr", "--reference", "square", "--duration", "0.3"]
    for name in ("p.csv", "p.mat"):
        p = lfjc(*run, "--log", str(tmp_path / name), cwd=project_root)
        assert p.returncode == 0, p.stderr
    c, m = read_log(tmp_path / "p.csv"), load_log(tmp_path / "p.mat")
    assert "mcu_step_instructions" in m
    for k in c:
        np.testing.assert_allclose(m[k], c[k], rtol=1e-8, atol=0)  # %.9g in the CSV


@pytest.mark.slow
def test_simulink_array_format_with_tout(runs, tmp_path):
    c = read_log(runs["csv"][0])
    f = tmp_path / "array.mat"
    sio.savemat(f, {"tout": c["t"].reshape(-1, 1), "yout": np.column_stack([c["x_c"], c["x_jc"], c["u"], c["r"]])})
    a = _analyze(str(f), "--columns", "t=tout,x_c=yout:1,x_jc=yout:2,u=yout:3,r=yout:4")
    ref = _analyze(str(runs["csv"][0]))
    for k in KEYS:
        assert a[k] == pytest.approx(ref[k], rel=1e-12), k
    p = lfjc("analyze", str(f), "--columns", "x_c=yout:1,x_jc=yout:2,u=yout:3,r=yout:4")
    assert p.returncode == 2 and "must map t" in p.stderr, p.stderr
