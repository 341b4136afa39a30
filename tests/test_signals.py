"""Safe stop from every entry point: SIGINT, SIGTERM and SIGHUP sent to ``lfjc run`` (the
console script, not only the harness) or to its whole process group end the run at 0 V
with the log and the sidecar written and no temporary file left; ``lfjc`` returns the
harness's exit code. A long run keeps every row logged before the signal. ``lfjc pil``
stops QEMU and writes nothing. ``harness.run`` waits for a slow clean stop (no SIGKILL
after 0.25 s) and kills only a harness that hangs, cleaning up after it."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from lfjc.hardware import harness
from lfjc.io.logs import read_log

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                reason="firmware tests need cmake and gcc: apt-get install cmake gcc")

LFJC = Path(sys.executable).with_name("lfjc")  # the console script of this environment
HEADER_BYTES = 200   # more than the header line alone: at least one row is on disk
ROW_BYTES = 700      # at most, a row of agdi: 27 numbers of up to 24 characters in %.17g, commas
POLL_S = 30.0        # the longest wait for a condition polled below


@pytest.fixture(scope="module")
def built(built_project):
    """``lfjc run`` runs build/fw/lfjc_fw of the project it is run in: the session's project,
    built once by ``lfjc build`` (conftest.py); every ``lfjc`` here runs there."""
    return built_project


def _poll(cond, what, proc=None, timeout=POLL_S):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"exited with {proc.returncode} while waiting for {what}: {proc.stderr.read()}")
        time.sleep(0.01)
    pytest.fail(f"timed out after {timeout:g} s waiting for {what}")


def _temporaries(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if ".tmp" in p.name)


def _streamed_bytes(log: Path) -> int:
    """Size of the harness's temporary log ``<log>.tmp.<pid>`` while it runs, else 0."""
    for p in log.parent.glob(log.name + ".tmp.*"):
        try:
            return p.stat().st_size
        except FileNotFoundError:
            pass
    return 0


def _start_run(project: Path, log: Path, duration: str, fast: bool = False) -> subprocess.Popen:
    cmd = [str(LFJC), "run", "--daq", "sim", "--controller", "agdi", "--reference", "square",
           "--duration", duration, "--log", str(log)] + (["--fast"] if fast else [])
    # A session of its own: its process group is lfjc and the harness, not pytest.
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, cwd=project)


def _check_clean_stop(proc, log: Path, sig: signal.Signals, min_rows: int):
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, (proc.returncode, err)
    side = json.loads((log.parent / (log.name + ".json")).read_text())
    assert side["exit_reason"] == sig.name.lower(), side
    assert side["exit_code"] == 128 + sig
    assert side["last_voltage"] == 0.0, side
    cols = read_log(log)  # the strict reader: a complete CSV, every row whole
    n = cols["t"].size
    assert n == side["steps"] >= min_rows, (n, side["steps"], min_rows)
    # a paced period missed by an overrun is skipped, and the next row's late column counts it
    assert cols["t"][-1] == pytest.approx((n - 1 + cols["late"].sum()) * side["T_s"], rel=1e-12)
    assert _temporaries(log.parent) == []
    assert sorted(p.name for p in log.parent.iterdir()) == [log.name, log.name + ".json"]
    assert sig.name in err and "after" in err, err
    return cols, side


@pytest.mark.parametrize("sig,target", [
    (signal.SIGTERM, "lfjc"),
    (signal.SIGINT, "lfjc"),
    (signal.SIGHUP, "lfjc"),
    (signal.SIGINT, "group"),    # a Ctrl-C in a terminal: lfjc and the harness both get it
    (signal.SIGTERM, "group"),
], ids=lambda v: v.name if isinstance(v, signal.Signals) else v)
@pytest.mark.slow
def test_signal_to_lfjc_run_stops_the_harness_cleanly(built, tmp_path, sig, target):
    log = tmp_path / "run.csv"
    proc = _start_run(built, log, "30")
    # Ready when rows reach the disk: the harness is in its loop, its handlers installed.
    _poll(lambda: _streamed_bytes(log) > HEADER_BYTES, "the first logged rows", proc)
    if target == "group":
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    _, side = _check_clean_stop(proc, log, sig, min_rows=1)
    assert side["steps"] < 30000  # stopped early, not run to the end


@pytest.mark.slow
def test_long_paced_run_interrupted_keeps_its_rows(built, tmp_path):
    """A paced run of 10 minutes, stopped once 1,000 rows (about 1 s) have reached the disk:
    every one of them is in the final log."""
    log = tmp_path / "long.csv"
    proc = _start_run(built, log, "600")
    _poll(lambda: _streamed_bytes(log) > HEADER_BYTES + 1000 * ROW_BYTES, "1,000 rows on disk", proc)
    os.kill(proc.pid, signal.SIGTERM)
    _check_clean_stop(proc, log, signal.SIGTERM, min_rows=1000)


@pytest.mark.slow
def test_long_unpaced_run_interrupted_keeps_its_rows(built, tmp_path):
    """An unpaced run of an hour (3.6e6 samples, a log of ~2 GB), stopped after more rows
    than the harness's ring holds."""
    log = tmp_path / "fast.csv"
    proc = _start_run(built, log, "3600", fast=True)
    _poll(lambda: _streamed_bytes(log) > 20000 * ROW_BYTES, "20,000 rows on disk", proc)
    os.killpg(proc.pid, signal.SIGINT)
    cols, _ = _check_clean_stop(proc, log, signal.SIGINT, min_rows=20000)
    assert cols["t"].size > 16384  # the ring wrapped


# --- harness.run with stand-in harnesses: the wait for a slow stop, the kill of a hung one ---

FAKE = """\
#!{python}
import os, signal, sys, time
if "--help" in sys.argv:
    print("usage: ... [--stop-with-parent PID]")  # the options lfjc requires (harness.REQUIRED_OPTIONS)
    sys.exit(0)
log = sys.argv[sys.argv.index("--log") + 1]
tmp = f"{{log}}.tmp.{{os.getpid()}}.Ab12Cd"  # the name runlog.c gives it (mkstemp)
def stop(signum, frame):
    if {hang}:
        return                      # a harness that never finishes its stop
    time.sleep({slow})              # a slow disk: finishing the log takes a while
    os.replace(tmp, log)
    sys.exit(128 + signum)
for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
    signal.signal(s, stop)
with open(tmp, "w") as f:
    f.write("t\\n")
while True:
    time.sleep(0.01)
"""


def _fake_harness(d: Path, slow: float, hang: bool) -> Path:
    fw = d / "fw"
    fw.mkdir()
    b = fw / harness.BINARY
    b.write_text(FAKE.format(python=sys.executable, slow=slow, hang=hang))
    b.chmod(0o755)
    return fw


def _run_in_child(fw: Path, log: Path, grace: float | None) -> subprocess.Popen:
    kw = "" if grace is None else f", grace_s={grace}"
    code = textwrap.dedent(f"""
        import sys
        from pathlib import Path
        from lfjc.hardware import harness
        sys.exit(harness.run(["--log", {str(log)!r}], build_dir=Path({str(fw)!r}){kw}))
    """)
    return subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


@pytest.mark.slow
def test_slow_clean_stop_is_waited_for_not_killed(tmp_path):
    """Python's subprocess.run kills its child 0.25 s after a Ctrl-C; a harness that needs
    1.5 s to finish its log after the signal must still finish it."""
    fw = _fake_harness(tmp_path, slow=1.5, hang=False)
    log = tmp_path / "out" / "x.csv"
    log.parent.mkdir()
    proc = _run_in_child(fw, log, grace=None)
    _poll(lambda: _streamed_bytes(log), "the stand-in harness to start", proc)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert time.monotonic() - t0 >= 1.4
    assert log.read_text() == "t\n" and _temporaries(log.parent) == []


def test_hung_harness_is_killed_after_the_grace_time_and_cleaned_up(tmp_path):
    fw = _fake_harness(tmp_path, slow=0, hang=True)
    log = tmp_path / "out" / "x.csv"
    log.parent.mkdir()
    proc = _run_in_child(fw, log, grace=0.5)
    _poll(lambda: _streamed_bytes(log), "the stand-in harness to start", proc)
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lfjc: error: the harness did not stop within 0.5 s of SIGTERM")
    assert list(log.parent.iterdir()) == []  # its temporary log removed, nothing else written


def test_harness_killed_from_outside_is_reported_and_cleaned_up(tmp_path):
    fw = _fake_harness(tmp_path, slow=0, hang=True)
    log = tmp_path / "out" / "x.csv"
    log.parent.mkdir()
    proc = _run_in_child(fw, log, grace=None)
    _poll(lambda: _streamed_bytes(log), "the stand-in harness to start", proc)
    pid = int(next(log.parent.glob("x.csv.tmp.*")).name.split(".")[3])
    os.kill(pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGKILL
    assert err.strip() == "lfjc: error: the harness was killed by SIGKILL; no log or sidecar written"
    assert list(log.parent.iterdir()) == []


# --- lfjc pil ---------------------------------------------------------------------------------

def _qemu_with_cwd_under(d: Path) -> list[int]:
    pids = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if str(Path(os.readlink(p / "cwd"))).startswith(str(d)) and \
                        b"qemu" in (p / "cmdline").read_bytes():
                    pids.append(int(p.name))
            except OSError:
                pass
    return pids


@pytest.mark.parametrize("sig,target", [(signal.SIGTERM, "lfjc"), (signal.SIGINT, "group"),
                                        (signal.SIGHUP, "lfjc")],
                         ids=lambda v: v.name if isinstance(v, signal.Signals) else v)
@pytest.mark.slow
def test_signal_to_lfjc_pil_stops_qemu_and_writes_nothing(project_root, pil_images, tmp_path, sig, target):
    """In the session's project, whose PIL images are built (conftest.py): ``lfjc pil`` finds
    them up to date and the run starts at once."""
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    log = out / "pil.csv"
    proc = subprocess.Popen([str(LFJC), "pil", "--controller", "lqr", "--reference", "square", "--duration",
                             "600", "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, env={**os.environ, "TMPDIR": str(tmpdir)},
                            cwd=project_root)
    qemu = _poll(lambda: _qemu_with_cwd_under(tmpdir), "QEMU to start", proc)
    # Running when QEMU has used some CPU time (it has said hello and serves samples).
    _poll(lambda: sum(int(v) for v in Path(f"/proc/{qemu[0]}/stat").read_text().rsplit(")", 1)[1].split()[11:13])
          > 20, "QEMU to run", proc)
    if target == "group":
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert err.strip().splitlines() == [f"lfjc: stopped by {sig.name}; nothing written"], err
    assert list(out.iterdir()) == []
    assert list(tmpdir.iterdir()) == []  # the link and QEMU's folder removed
    assert _qemu_with_cwd_under(tmpdir) == []


def test_a_signal_ignored_by_the_caller_stays_ignored(built, tmp_path):
    """Under nohup SIGHUP is ignored (as here): neither lfjc nor the harness may turn it back on.
    The run goes on through a SIGHUP to the whole group and stops on SIGTERM."""
    log = tmp_path / "nohup.csv"
    cmd = [str(LFJC), "run", "--daq", "sim", "--controller", "agdi", "--reference", "square", "--duration",
           "30", "--log", str(log)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, cwd=built,
                            preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    _poll(lambda: _streamed_bytes(log) > HEADER_BYTES, "the first logged rows", proc)
    os.killpg(proc.pid, signal.SIGHUP)
    size = _streamed_bytes(log)
    _poll(lambda: _streamed_bytes(log) > size + 100 * ROW_BYTES, "100 more rows after the SIGHUP", proc)
    os.kill(proc.pid, signal.SIGTERM)
    _check_clean_stop(proc, log, signal.SIGTERM, min_rows=100)
