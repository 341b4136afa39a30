"""Run logs: ``lfjc analyze`` reproduces ``lfjc simulate``'s metrics; bad logs name the line."""

import json
import subprocess
import sys

import numpy as np
import pytest

from lfjc.io.logs import LogError, log_metrics, read_log


def lfjc(*args):
    return subprocess.run([sys.executable, "-m", "lfjc.cli", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def square_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("log")
    out = d / "sq.csv"
    p = lfjc("simulate", "--controller", "lqr", "--reference", "square", "--duration", "3", "--out", str(out),
             "--json")
    assert p.returncode == 0, p.stderr
    return out, json.loads(p.stdout)


@pytest.mark.slow
def test_analyze_reproduces_simulate_metrics(square_log, tmp_path):
    out, sim = square_log
    png = tmp_path / "a.png"
    p = lfjc("analyze", str(out), "--json", "--plot", str(png))
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    for k in ("itae_xc", "itae_xjc", "peak_u", "rms_u", "overshoot_xc_pct", "settling_xjc_s"):
        # the log holds 9 significant digits (lfjc.core.log_schema): each value within 5e-9, and
        # the overshoot, a difference of positions, within about 1e-8
        assert m[k] == pytest.approx(sim[k], rel=1e-7), k
    assert png.exists()


def test_square_reference_is_detected(square_log):
    cols = read_log(square_log[0])
    assert "overshoot_xc_pct" in log_metrics(cols)


@pytest.mark.parametrize("body,needle", [
    ("", "line 1: empty file"),
    ("t,r,x,y\n0,0,0,0\n", "line 1: header must start"),
    ("t,r,x_c,x_jc,v_c,v_jc,u\n0,0,0,0,0,0,0\n0.001,0,0,0,0\n", "line 3: expected 7 fields"),
    ("t,r,x_c,x_jc,v_c,v_jc,u\n0,0,0,0,0,0,0\n0.001,0,abc,0,0,0,0\n", "line 3: not a number"),
    ("t,r,x_c,x_jc,v_c,v_jc,u\n0,0,0,0,0,0,0\n0.001,0,nan,0,0,0,0\n", "line 3: non-finite value in column x_c"),
    ("t,r,x_c,x_jc,v_c,v_jc,u\n0,0,0,0,0,0,0\n0,0,0,0,0,0,0\n", "line 3: time does not increase"),
    ("t,r,x_c,x_jc,v_c,v_jc,u\n0,0,0,0,0,0,0\n", "fewer than two samples"),
])
@pytest.mark.slow
def test_malformed_log_names_the_line(tmp_path, body, needle):
    f = tmp_path / "bad.csv"
    f.write_text(body)
    with pytest.raises(LogError, match=needle):
        read_log(f)
    p = lfjc("analyze", str(f))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr, p.stderr


def _log(tmp_path, rows, header="t,r,x_c,x_jc,v_c,v_jc,u"):
    f = tmp_path / "l.csv"
    f.write_text(header + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return f


@pytest.mark.parametrize("header,cell,needle", [
    ("t,r,x_c,x_jc,v_c,v_jc,u,u", "0", "column name 'u' appears twice"),
    ("t,r,x_c,x_jc,v_c,v_jc,u,a b", "0", "not a plain name"),
    ("t,r,x_c,x_jc,v_c,v_jc,u,k", "1_000", "line 3: not a number in column k"),
    ("t,r,x_c,x_jc,v_c,v_jc,u,k", "\u0661", "line 3: not ASCII"),
    ("t,r,x_c,x_jc,v_c,v_jc,u,k", " 1", "line 3: not a number in column k"),
])
def test_header_and_numbers_are_strict(tmp_path, header, cell, needle):
    f = tmp_path / "l.csv"
    f.write_text(f"{header}\n0,0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0,{cell}\n", encoding="utf-8")
    with pytest.raises(LogError, match=needle):
        read_log(f)


def test_diagnostic_columns_may_hold_nan_text_required_ones_may_not(tmp_path):
    f = tmp_path / "l.csv"
    f.write_text("t,r,x_c,x_jc,v_c,v_jc,u,k\n0,0,0,0,0,0,0,nan\n0.001,0,0,0,0,0,0,-nan\n0.002,0,0,0,0,0,0,inf\n")
    assert np.isnan(read_log(f)["k"][0]) and np.isinf(read_log(f)["k"][2])
    f.write_text("t,r,x_c,x_jc,v_c,v_jc,u\n0,0,0,0,0,0,0\n0.001,0,1e999,0,0,0,0\n")
    with pytest.raises(LogError, match="line 3: non-finite value in column x_c"):
        read_log(f)


def test_itae_is_taken_from_the_first_sample(tmp_path):
    rows = [(k * 1e-3, 0.0, 0.001, 0.0, 0, 0, 0) for k in range(1001)]
    m0 = log_metrics(read_log(_log(tmp_path, rows)))
    shifted = [(1e6 + r[0],) + r[1:] for r in rows]
    m1 = log_metrics(read_log(_log(tmp_path, shifted)))
    assert m0["itae_xc"] == pytest.approx(0.001 * 0.5, rel=1e-9)  # integral_0^1 t * 1 mm dt
    assert m1["itae_xc"] == pytest.approx(m0["itae_xc"], rel=1e-6)


@pytest.mark.slow
def test_metrics_that_overflow_are_an_error_and_json_has_no_nan(tmp_path):
    f = _log(tmp_path, [(0, 0, 0, 0, 0, 0, 1e200), (0.001, 0, 0, 0, 0, 0, 1e200)])
    p = lfjc("analyze", str(f), "--json")
    assert p.returncode == 2 and "rms_u is not finite" in p.stderr and p.stdout == "", p.stderr
    # a square wave whose last step never settles: settling time is null, not NaN
    rows = [(k * 1e-3, 0.0 if k < 500 else 0.01, 0.0, 0.0, 0, 0, 0) for k in range(1000)]
    p = lfjc("analyze", str(_log(tmp_path, rows)), "--json")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout, parse_constant=lambda c: pytest.fail(f"{c} in JSON output"))
    assert m["settling_xc_s"] is None and m["overshoot_xc_pct"] == 0.0


def test_special_files_are_refused_without_blocking(tmp_path):
    import os
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    for path, needle in ((fifo, "not a regular file"), ("/dev/zero", "not a regular file"),
                         (tmp_path, "is a directory")):
        with pytest.raises(LogError, match=needle):
            read_log(path)


@pytest.mark.slow
def test_reading_streams_in_bounded_memory(tmp_path):
    """Memory while reading is the columns (8 bytes a value), not the text: the peak resident
    size grows by less than 60 % of the file's size (reading the whole text first, as before,
    needed 4.6x the size: 930 MB for a 200 MB log)."""
    n, ncol = 150_000, 12
    f = tmp_path / "big.csv"
    row = ",".join(["0.12345678901234567"] * (ncol - 1))
    with open(f, "w") as fh:
        fh.write("t,r,x_c,x_jc,v_c,v_jc,u," + ",".join(f"d{k}" for k in range(ncol - 7)) + "\n")
        for k in range(n):
            fh.write(f"{k * 1e-3!r},{row}\n")
    size = f.stat().st_size
    code = ("import resource, sys\n"
            "from lfjc.io.logs import read_log\n"
            "r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "cols = read_log(sys.argv[1])\n"
            "r1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "print(cols['t'].size, (r1 - r0) * 1024)\n")
    p = subprocess.run([sys.executable, "-c", code, str(f)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rows, grown = map(int, p.stdout.split())
    assert rows == n
    assert grown < 0.6 * size, (grown, size)
