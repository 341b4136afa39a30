"""[rig].io_mode = "board_clocked" through `lfjc run --daq quanser` against the harness built
over the HIL test double: the board's clock (a reader-writer task) paces the run, the
latency summary reaches the sidecar, a late reader trips the overrun policy at its count,
and the motor channel ends at 0 V (task stopped and deleted first) after a normal end, a
DAQ fault and SIGTERM."""

import json
import os
import signal
import threading
import time

import pytest

from lfjc import cli
from lfjc.hardware import harness
from lfjc.cli import main
from lfjc.core.config import parse_config

from test_rig import _calibration, _edit, double, needs_build  # noqa: F401 (double: fixture)

pytestmark = pytest.mark.usefixtures("rig_check_retried")  # tests/conftest.py

T_S = 0.001


@pytest.fixture
def board_clocked(tmp_path, default_text, double, monkeypatch):  # noqa: F811
    """A config with io_mode = board_clocked, and `lfjc run` pointed at the double. [rig] is
    not law data (it reaches the harness as a --rig profile), so generated_c/ stays valid for
    this config: the check of its sha256 is given this config's."""
    cfg_path = tmp_path / "clocked.toml"
    cfg_path.write_text(_edit(default_text, "io_mode", '"board_clocked"'))
    cfg = parse_config(cfg_path.read_text())
    assert cfg.rig.io_mode == "board_clocked"
    from lfjc.core.config import load_config
    sha = load_config(cfg_path).sha256
    monkeypatch.setattr(cli, "_generated_config_sha256", lambda: sha)
    monkeypatch.setattr(harness, "binary_path", lambda build_dir=None: double)

    def run(name, duration, *extra, env=None):
        log = tmp_path / f"{name}.csv"
        trace = tmp_path / f"{name}.trace"
        monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_TRACE", str(trace))
        for k in ("LFJC_HIL_TEST_DOUBLE_RIG", "LFJC_HIL_TEST_DOUBLE_FAIL"):
            monkeypatch.delenv(k, raising=False)
        for k, v in (env or {}).items():
            monkeypatch.setenv(k, v)
        rc = main(["run", "--daq", "quanser", "--controller", "lqr", "--reference", "square", "--duration",
                   str(duration), "--log", str(log), "--config", str(cfg_path), "--calibration",
                   str(_calibration(tmp_path)), *extra])
        side = json.loads(log.with_name(log.name + ".json").read_text())
        calls = [ln.split()[0] for ln in trace.read_text().splitlines() if not ln.startswith("#")]
        args = [float(ln.split()[1]) for ln in trace.read_text().splitlines() if not ln.startswith("#")]
        return rc, side, calls, args
    return run


def _ends_at_zero_after_the_task(calls, args):
    i = calls.index("hil_task_stop")
    return (calls[i:] == ["hil_task_stop", "hil_task_delete", "hil_write_analog", "hil_watchdog_stop", "hil_close"]
            and args[i + 2] == 0.0 and "hil_write_analog" not in calls[calls.index("hil_task_start"):i])


@needs_build
def test_the_board_clock_paces_the_run(board_clocked):
    rc, side, calls, args = board_clocked("normal", 0.5)
    assert rc == 0 and side["exit_reason"] == "completed" and side["io_mode"] == "board_clocked"
    start = calls.index("hil_task_start")
    assert calls.count("hil_task_start") == 1 and args[start] == pytest.approx(1 / T_S)
    # the output buffer primed with 0 V before the start: the first sample writes 0 V
    assert calls[start - 1] == "hil_task_write" and args[start - 1] == 0.0
    assert calls.count("hil_task_write") == 1
    # one task read per sample, no immediate reads, no host sleep to a deadline
    assert calls.count("hil_task_read_write") == side["steps"]
    assert not {"hil_read_encoder", "hil_read", "hil_read_write"} & set(calls)
    assert side["worst_latency_ns"] == 0
    assert 0.45 < side["wall_time_s"] < 0.75
    lat = side["io_latency_us"]
    assert lat["samples"] == side["steps"] and 0 < lat["p50"] <= lat["p99"] <= lat["max"]
    assert side["last_voltage"] == 0 and _ends_at_zero_after_the_task(calls, args)


@needs_build
def test_a_late_reader_stops_at_the_configured_count(board_clocked):
    late = {"LFJC_HIL_TEST_DOUBLE_RIG": "latency_us=3000,late_from=100"}
    rc, side, calls, args = board_clocked("late", 2.0, "--max-consecutive-overruns", "4", "--max-overruns", "0",
                                          env=late)
    assert side["exit_reason"] == "overrun" and rc == 25
    # 4 in a row from sample 100 (a host late by itself before that adds to the total only)
    assert 4 <= side["overruns"] < 8 and side["skipped_periods"] >= side["overruns"]
    assert 100 < side["stop_step"] < 130
    assert side["last_voltage"] == 0 and _ends_at_zero_after_the_task(calls, args)


@needs_build
def test_a_daq_fault_ends_at_zero(board_clocked):
    rc, side, calls, args = board_clocked("fault", 1.0, env={"LFJC_HIL_TEST_DOUBLE_FAIL": "hil_task_read_write@50"})
    # The 50th read fails: sample 50, plus the periods a busy machine made the loop skip
    # before it (the board-clocked task counts them as lost samples, loop.c).
    assert side["exit_reason"] == "daq_read_error" and side["stop_step"] == 50 + side["skipped_periods"], side
    assert side["last_voltage"] == 0 and _ends_at_zero_after_the_task(calls, args)


@needs_build
def test_sigterm_ends_at_zero(board_clocked, tmp_path):
    """SIGTERM to lfjc once the harness runs (its log's temporary file exists): lfjc forwards it."""
    done = threading.Event()

    def term_when_running():
        deadline = time.monotonic() + 30
        while not done.is_set() and time.monotonic() < deadline:
            if list(tmp_path.glob("sigterm.csv.tmp.*")):
                time.sleep(0.3)
                os.kill(os.getpid(), signal.SIGTERM)
                return
            time.sleep(0.01)
    killer = threading.Thread(target=term_when_running)
    killer.start()
    try:
        rc, side, calls, args = board_clocked("sigterm", 10.0)
    finally:
        done.set()
        killer.join()
    assert rc == 143 and side["exit_reason"] == "sigterm" and 100 < side["steps"] < 9000
    assert side["last_voltage"] == 0 and _ends_at_zero_after_the_task(calls, args)


def test_io_mode_is_checked(default_text):
    from lfjc.core.config import ConfigError
    with pytest.raises(ConfigError, match=r"\[rig\].io_mode"):
        parse_config(_edit(default_text, "io_mode", '"clocked"'))


@needs_build
@pytest.mark.parametrize("wiring, failed", [("", None), ("motor_sign=-1", ["motor_sign"]),
                                            ("scale=0.25", ["cart_scale", "amplifier_gain"])])
@pytest.mark.slow
def test_rig_check_on_the_board_clock(double, tmp_path, default_text, capsys, monkeypatch, wiring, failed):  # noqa: F811
    """The bring-up check runs in board_clocked mode too (its host pacing locks to the
    board's samples) and still names a misconfiguration."""
    cfg_path = tmp_path / "clocked.toml"
    cfg_path.write_text(_edit(default_text, "io_mode", '"board_clocked"'))
    trace = tmp_path / "check.trace"
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_TRACE", str(trace))
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", wiring)
    rc = main(["rig", "check", "--config", str(cfg_path), "--out", str(tmp_path), "--harness", str(double)])
    report = json.loads((tmp_path / "rig_check.json").read_text())
    assert report["io_mode"] == "board_clocked" and report["last_voltage"] == 0
    assert [c["name"] for c in report["checks"] if not c["ok"]] == (failed or [])
    assert rc == (0 if failed is None else 30)
    calls = [ln.split()[0] for ln in trace.read_text().splitlines() if not ln.startswith("#")]
    assert "hil_task_read_write" in calls and "hil_read_encoder" not in calls
    assert calls[-5:] == ["hil_task_stop", "hil_task_delete", "hil_write_analog", "hil_watchdog_stop", "hil_close"]
