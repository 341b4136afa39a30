"""The ``lfjc`` command line: outputs, JSON keys, and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest


def lfjc(*args):
    return subprocess.run([sys.executable, "-m", "lfjc.cli", *args], capture_output=True, text=True)


def test_simulate_writes_csv_and_prints_json_metrics(tmp_path):
    out = tmp_path / "run.csv"
    plot = tmp_path / "run.png"
    p = lfjc("simulate", "--controller", "lqr", "--reference", "sine", "--duration", "2", "--out", str(out),
             "--plot", str(plot), "--json")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    for key in ("itae_xc", "itae_xjc", "peak_u", "rms_u", "T", "units"):
        assert key in m, key
    assert m["T"] == pytest.approx(1.999)
    header = out.read_text().splitlines()[0]
    assert header.startswith("t,r,x_c,x_jc,v_c,v_jc,u"), header
    assert len(out.read_text().splitlines()) == 2001
    assert plot.stat().st_size > 10_000
    assert not list(tmp_path.glob("*.tmp*"))


def test_simulate_rig_sensor_square_reports_step_figures(tmp_path):
    p = lfjc("simulate", "--controller", "lqr", "--reference", "square", "--sensor", "rig", "--duration", "3",
             "--out", str(tmp_path / "r.csv"), "--json")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)
    assert m["sensor"] == "rig" and "overshoot_xc_pct" in m and "settling_xjc_s" in m


BAD_ARGS = [
    (["simulate", "--controller", "pid", "--reference", "sine", "--out", "X"], "--controller"),
    (["simulate", "--controller", "lqr", "--reference", "triangle", "--out", "X"], "--reference"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--duration", "-1", "--out", "X"], "--duration"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--duration", "nan", "--out", "X"], "--duration"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--frequency", "abc", "--out", "X"], "--frequency"),
    (["simulate", "--controller", "lqr", "--reference", "sine"], "--out"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--config", "/nonexistent.toml", "--out", "X"],
     "no such file"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--out", "/nonexistent-dir/run.csv"],
     "does not exist"),
]


@pytest.mark.parametrize("args,needle", BAD_ARGS, ids=[n for _, n in BAD_ARGS])
def test_bad_arguments_give_one_line_and_exit_2(tmp_path, args, needle):
    args = [str(tmp_path / "X") if a == "X" else a for a in args]
    p = lfjc(*args)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("lfjc: error:") and needle in lines[0], lines[0]
    assert not (tmp_path / "X").exists()
