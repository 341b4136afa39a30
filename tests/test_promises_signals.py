"""Every way ``lfjc`` can end leaves the harness stopped at 0 V first.

The promise, stated once (:func:`_ended_at_zero_volts`): when ``lfjc run`` has ended, no
harness of it is running, and the run's sidecar says the harness stopped with 0 V written.
It is tried for every catchable signal that ends a process by default (to ``lfjc`` and to its
whole process group), for a failure inside ``lfjc`` itself, and for gains reloads that fail
in every way the corpus found (a FIFO, ``/dev/zero``, a 400-digit integer, nesting 3000 deep).
A finished run is never lost to a signal during its ``.mat`` conversion.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.system

LFJC = Path(sys.executable).with_name("lfjc")
RUN = ["run", "--daq", "sim", "--controller", "lqr", "--reference", "sine", "--duration", "30"]


def _harness_pids(log: Path) -> list[int]:
    """Running ``lfjc_fw`` processes whose command line names ``log`` (its temporary name too)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z" and cmd and cmd[0].endswith(b"lfjc_fw") and any(str(log).encode() in a for a in cmd):
            pids.append(int(d.name))
    return pids


def _wait_running(log: Path, proc, timeout=60.0) -> None:
    """Until the harness has written rows (its temporary log exists and grows)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"lfjc ended early ({proc.returncode}): {proc.stderr.read()}")
        tmp = [p for p in log.parent.iterdir() if p.name.startswith(log.name + ".tmp.") or
               (p.is_dir() and p.name.startswith(f".{log.name}."))]
        if tmp and _harness_pids(log.parent):
            time.sleep(0.3)
            return
        time.sleep(0.05)
    pytest.fail("the harness did not start")


def _ended_at_zero_volts(log: Path, sidecar: Path | None = None) -> dict:
    assert _harness_pids(log.parent) == [], "a harness is still running after lfjc ended"
    side = json.loads((sidecar or Path(f"{log}.json")).read_text())
    assert side["last_voltage"] == 0.0, side
    return side


def _start(project, argv, new_session=False, env=None):
    return subprocess.Popen([str(LFJC), *argv], cwd=project, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=new_session, env=env)


@pytest.mark.parametrize("sig", (signal.SIGQUIT, signal.SIGUSR2, signal.SIGTERM, signal.SIGHUP, signal.SIGINT,
                                 signal.SIGUSR1, signal.SIGALRM))
@pytest.mark.parametrize("to_group", (False, True))
@pytest.mark.slow
def test_a_stop_signal_ends_the_run_at_0_V(built_project, tmp_path, sig, to_group):
    log = tmp_path / "run.csv"
    proc = _start(built_project, [*RUN, "--log", str(log)], new_session=True)
    _wait_running(log, proc)
    (os.killpg if to_group else os.kill)(proc.pid, sig)
    out, err = proc.communicate(timeout=60)
    side = _ended_at_zero_volts(log)
    assert proc.returncode == 128 + sig, err
    assert side["exit_reason"] == signal.Signals(sig).name.lower(), side
    assert [p.name for p in tmp_path.iterdir() if ".tmp" in p.name] == []


@pytest.mark.slow
@pytest.mark.parametrize("sig", (signal.SIGKILL, signal.SIGSEGV))
def test_lfjc_killed_in_a_way_it_cannot_handle_still_stops_the_harness(built_project, tmp_path, sig):
    """lfjc killed (SIGKILL) or crashed (SIGSEGV, no handler): the harness, handed to another
    parent, stops by itself at 0 V with a complete log (``--stop-with-parent``)."""
    log = tmp_path / "run.csv"
    proc = _start(built_project, [*RUN, "--log", str(log)], new_session=True)
    _wait_running(log, proc)
    os.kill(proc.pid, sig)
    proc.communicate(timeout=60)
    deadline = time.monotonic() + 30
    while _harness_pids(log.parent) and time.monotonic() < deadline:
        time.sleep(0.05)
    side = _ended_at_zero_volts(log)
    assert side["exit_reason"] == "parent_ended", side
    assert [p.name for p in tmp_path.iterdir() if ".tmp" in p.name] == []


@pytest.mark.slow
def test_a_failure_inside_lfjc_stops_the_harness_first(built_project, tmp_path):
    """An exception in ``lfjc`` while the harness runs (here: raised from its wait loop)."""
    log = tmp_path / "run.csv"
    script = textwrap.dedent(f"""
        import subprocess, sys, time
        from lfjc import cli
        real_wait = subprocess.Popen.wait
        t0, raised = time.monotonic(), []
        def wait(self, timeout=None):  # raises once, two seconds into the run
            if not raised and time.monotonic() - t0 > 2.0 and "lfjc_fw" in str(self.args[0]):
                raised.append(1)
                raise RuntimeError("a bug in lfjc")
            return real_wait(self, timeout)
        subprocess.Popen.wait = wait
        sys.exit(cli.main({[*RUN, "--log", str(log)]!r}))
    """)
    p = subprocess.run([sys.executable, "-c", script], cwd=built_project, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode != 0 and "a bug in lfjc" in p.stderr
    side = _ended_at_zero_volts(log)
    assert side["exit_reason"] == "sigterm"


@pytest.mark.parametrize("bad", ("fifo", "dev_zero", "digits", "nested", "bounds"))
@pytest.mark.slow
def test_a_failed_reload_is_a_note_and_the_run_goes_on(built_project, tmp_path, bad):
    gains = tmp_path / "g.toml"
    gains.write_text("\n")  # every gain as the config gives it
    log = tmp_path / "run.csv"
    proc = _start(built_project, [*RUN, "--gains", str(gains), "--log", str(log)], new_session=True)
    _wait_running(log, proc)
    gains.unlink()
    if bad == "fifo":
        os.mkfifo(gains)
    elif bad == "dev_zero":
        os.symlink("/dev/zero", gains)
    elif bad == "digits":
        gains.write_text("K_xc = " + "9" * 400 + "\n")
    elif bad == "nested":
        gains.write_text("K_xc = " + "[" * 3000 + "]" * 3000 + "\n")
    else:
        gains.write_text("K_xc = -1e6\n")
    os.kill(proc.pid, signal.SIGUSR1)
    time.sleep(1.5)
    assert proc.poll() is None, proc.stderr.read()  # still running, reload refused
    os.kill(proc.pid, signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "lfjc: note: --gains" in err and "Traceback" not in err, err
    side = _ended_at_zero_volts(log)
    assert side["exit_reason"] == "sigterm"


def test_a_signal_during_the_mat_conversion_keeps_the_finished_run(built_project, tmp_path):
    """The harness has finished; a SIGTERM comes while the CSV is turned into the .mat."""
    log = tmp_path / "run.mat"
    script = textwrap.dedent(f"""
        import os, signal, sys, time
        from lfjc import cli
        import lfjc.io.logs as logs
        def slow(*a, **k):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        logs.write_mat = slow
        sys.exit(cli.main(["run", "--daq", "sim", "--controller", "lqr", "--reference", "sine",
                           "--duration", "1", "--fast", "--log", {str(log)!r}]))
    """)
    p = subprocess.run([sys.executable, "-c", script], cwd=built_project, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 143, p.stderr
    kept = Path(f"{log}.csv")
    assert "kept as" in p.stderr and kept.is_file() and Path(f"{kept}.json").is_file(), p.stderr
    from lfjc.io.logs import read_log
    assert read_log(kept)["t"].size == 1000
    assert not log.exists() and sorted(q.name for q in tmp_path.iterdir()) == ["run.mat.csv", "run.mat.csv.json"]


def test_a_harness_log_name_planted_as_a_symlink_is_not_followed(built_project, tmp_path):
    """In a shared directory, links at the harness's old temporary names point at a victim."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    log = tmp_path / "run.csv"
    proc = _start(built_project, ["run", "--daq", "sim", "--controller", "lqr", "--reference", "sine",
                                  "--duration", "0.5", "--fast", "--log", str(log)])
    # The old names were <log>.tmp.<pid>; plant them for the next few pids as well.
    for pid in range(proc.pid, proc.pid + 50):
        for name in (f"{log}.tmp.{pid}", f"{log}.json.tmp.{pid}"):
            if not os.path.lexists(name):
                os.symlink(victim, name)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert victim.read_text() == "keep\n" and not log.is_symlink() and log.stat().st_size > 1000
