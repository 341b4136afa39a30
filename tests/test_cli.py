"""The ``lfjc`` command line: outputs, JSON keys, and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest


def lfjc(*args):
    return subprocess.run([sys.executable, "-m", "lfjc.cli", *args], capture_output=True, text=True)


@pytest.mark.slow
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


@pytest.mark.slow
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
    (["simulate", "--controller", "lqr", "--reference", "sine"], "--log"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--config", "/nonexistent.toml", "--out", "X"],
     "no such file"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--out", "/nonexistent-dir/run.csv"],
     "does not exist"),
]


@pytest.mark.parametrize("args,needle", BAD_ARGS, ids=[n for _, n in BAD_ARGS])
@pytest.mark.slow
def test_bad_arguments_give_one_line_and_exit_2(tmp_path, args, needle):
    args = [str(tmp_path / "X") if a == "X" else a for a in args]
    p = lfjc(*args)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("lfjc: error:") and needle in lines[0], lines[0]
    assert not (tmp_path / "X").exists()


def test_json_output_is_valid_json_without_nan(tmp_path):
    # amplitude 0: a square wave with no jump has no step figures: null, not NaN
    p = lfjc("simulate", "--controller", "lqr", "--reference", "square", "--amplitude", "0", "--duration", "0.5",
             "--out", str(tmp_path / "o.csv"), "--json")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout, parse_constant=lambda c: pytest.fail(f"{c} in JSON output"))
    assert m["overshoot_xc_pct"] is None and m["settling_xjc_s"] is None and m["itae_xc"] == 0.0


@pytest.mark.parametrize("argv,module,func", [
    (["compare", "--out", "/proc/nope"], "lfjc.studies.compare", "run_compare"),
    (["analyze", "LOG", "--plot", "OUT/x.xyz"], "lfjc.io.logs", "read_log"),
    (["montecarlo", "--out", "OUT/file", "--runs", "2"], "lfjc.studies.montecarlo", "run_montecarlo"),
    (["simulate", "--controller", "lqr", "--reference", "sine", "--out", "OUT/o.csv", "--plot", "OUT"],
     "lfjc.sim.simulate", "ClosedLoop"),
])
def test_output_paths_are_checked_before_any_work(tmp_path, capsys, monkeypatch, argv, module, func):
    import importlib

    from lfjc.cli import main
    monkeypatch.setattr(importlib.import_module(module), func, lambda *a, **k: pytest.fail("work started"))
    (tmp_path / "file").write_text("x")
    (tmp_path / "LOG").write_text("t,r,x_c,x_jc,v_c,v_jc,u\n0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n")
    argv = [a.replace("OUT", str(tmp_path)).replace("LOG", str(tmp_path / "LOG")) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("lfjc: error: "), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["LOG", "file"]


@pytest.mark.parametrize("value", ["1_0", "\u0661", " 2", "0x1"])
@pytest.mark.slow
def test_numbers_on_the_command_line_are_plain_decimals(tmp_path, value):
    p = lfjc("simulate", "--controller", "lqr", "--reference", "sine", "--duration", value,
             "--out", str(tmp_path / "o.csv"))
    assert p.returncode == 2 and "--duration must be a number" in p.stderr, p.stderr
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.slow
def test_old_spellings_work_with_one_deprecation_line(tmp_path):
    """simulate --out (now --log): same log, one stderr line naming the new spelling."""
    new, old = tmp_path / "new.csv", tmp_path / "old.csv"
    p_new = lfjc("simulate", "--controller", "lqr", "--reference", "sine", "--duration", "0.5", "--log", str(new))
    p_old = lfjc("simulate", "--controller", "lqr", "--reference", "sine", "--duration", "0.5", "--out", str(old))
    assert p_new.returncode == p_old.returncode == 0, (p_new.stderr, p_old.stderr)
    assert p_new.stderr == ""
    assert p_old.stderr.splitlines() == ["lfjc: --out is deprecated, use --log (the old spelling is removed in "
                                         "the next release)"]
    assert new.read_bytes() == old.read_bytes()


def test_an_error_with_an_old_spelling_stays_one_line(tmp_path):
    p = lfjc("simulate", "--controller", "lqr", "--reference", "sine", "--duration", "0.5",
             "--out", str(tmp_path / "x.txt"))
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and ".csv or .mat" in p.stderr, p.stderr


@pytest.mark.parametrize("cmd", ["simulate", "analyze", "identify", "compare", "twin-compare", "montecarlo",
                                 "margins", "paper-conditions"])
@pytest.mark.slow
def test_every_drawing_command_takes_dpi(cmd):
    p = lfjc(cmd, "--help")
    assert p.returncode == 0 and "--dpi" in p.stdout, cmd
    if cmd in ("compare", "twin-compare", "montecarlo", "paper-conditions"):
        assert "--format" in p.stdout, cmd


@pytest.mark.parametrize("value", ["0", "49", "1201", "1e3", "abc"])
@pytest.mark.slow
def test_bad_dpi_is_one_line(value):
    p = lfjc("analyze", "x.csv", "--dpi", value)
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and "--dpi" in p.stderr, p.stderr


@pytest.mark.slow
def test_search_agdi_prints_the_sections_and_the_older_spelling_runs_the_same_command():
    args = ["--samples1", "2", "--samples2", "2", "--refine1", "0", "--refine2", "0"]
    new = lfjc("search", "agdi", *args)
    assert new.returncode == 0, new.stderr
    assert '\n[two_loop]\ndamping = "critical"\n' in new.stdout and "\n[agdi]\n" in new.stdout
    old = subprocess.run([sys.executable, "-m", "lfjc.studies.agdi_tuning", *args], capture_output=True, text=True)
    sections = lambda out: out[out.index("[two_loop]"):]   # noqa: E731  (the lines before it time the stages)
    assert old.returncode == 0 and sections(old.stdout) == sections(new.stdout)
    bad = lfjc("search", "agdi", "--samples1", "0")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--samples1" in bad.stderr
