"""Run logs: ``lfjc analyze`` reproduces ``lfjc simulate``'s metrics; bad logs name the line."""

import json
import subprocess
import sys

import pytest

from lfjc.logs import LogError, log_metrics, read_log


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


def test_analyze_reproduces_simulate_metrics(square_log, tmp_path):
    out, sim = square_log
    png = tmp_path / "a.png"
    p = lfjc("analyze", str(out), "--json", "--plot", str(png))
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    for k in ("itae_xc", "itae_xjc", "peak_u", "rms_u", "overshoot_xc_pct", "settling_xjc_s"):
        assert m[k] == pytest.approx(sim[k], rel=1e-12), k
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
def test_malformed_log_names_the_line(tmp_path, body, needle):
    f = tmp_path / "bad.csv"
    f.write_text(body)
    with pytest.raises(LogError, match=needle):
        read_log(f)
    p = lfjc("analyze", str(f))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and needle in p.stderr, p.stderr
