"""The harness's overrun policy and its read-compute-write latency (issue 15.2-15.3):
missed periods are skipped, late samples flagged in the log, the run stops at 0 V after the
configured number of overruns, and the latency distribution is in the sidecar."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from lfjc.hardware import harness
from lfjc.io.logs import read_log

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                reason="firmware tests need cmake and gcc")

OVERRUN_EXIT = 25


@pytest.fixture(scope="module")
def fw(harness_binary):
    """The session's harness (conftest.py)."""
    return harness_binary


def _run(fw, tmp_path, duration, *extra, name="run.csv"):
    log = tmp_path / name
    p = subprocess.run([str(fw), "--daq", "sim", "--controller", "lqr", "--reference", "square",
                        "--duration", str(duration), "--log", str(log), *extra],
                       capture_output=True, text=True, timeout=120)
    side = json.loads((tmp_path / f"{name}.json").read_text()) if (tmp_path / f"{name}.json").exists() else None
    return p, log, side


def test_consecutive_overruns_stop_the_run_at_0V(fw, tmp_path):
    step, us = 50, 3000  # 3 ms in a 1 ms period: each such sample overruns
    p, log, side = _run(fw, tmp_path, 2, "--fault", f"latency@{step}:{us}", "--max-consecutive-overruns", "3",
                        "--max-overruns", "0")
    assert p.returncode == OVERRUN_EXIT, p.stderr
    assert side["exit_reason"] == "overrun" and side["last_voltage"] == 0.0 and "0 V written" in p.stderr
    cols = read_log(log)
    lat = cols["latency_us"]
    slow = np.flatnonzero(lat >= us)
    assert slow.size == 3 and slow[0] == step and np.array_equal(slow, step + np.arange(3)), slow
    assert cols["t"].size == step + 3 and side["stop_step"] is not None
    late = cols["late"]
    # 3 ms of work ends 2 ms after the next deadline: the next three boundaries are skipped
    assert np.all(late[step + 1:] >= 3) and np.all(late[1:step] <= 1)
    dt = np.diff(cols["t"])
    np.testing.assert_allclose(dt, (1 + late[1:]) * side["T_s"], rtol=1e-9)
    # the periods the stopping overrun skipped have no next row to flag them
    assert side["skipped_periods"] - int(late.sum()) >= 3 and side["overruns"] >= 3


def test_total_overruns_stop_the_run_and_an_on_time_sample_resets_the_count(fw, tmp_path):
    # every other sample is slow: never two overruns in a row, so only the total limit stops it
    p, log, side = _run(fw, tmp_path, 2, "--fault", "latency@20:2500:2", "--max-consecutive-overruns", "2",
                        "--max-overruns", "5")
    assert p.returncode == OVERRUN_EXIT, p.stderr
    assert side["overruns"] == 5 and side["last_voltage"] == 0.0
    assert side["max_overruns"] == 5 and side["max_consecutive_overruns"] == 2
    cols = read_log(log)
    slow = np.flatnonzero(cols["latency_us"] >= 2500)
    assert set(slow) <= set(range(20, cols["t"].size, 2)), slow  # only the injected samples are slow
    if slow.size < 5:
        # on a busy machine a sample can overrun by itself and count towards the limit: its
        # skipped period shows as a late flag on a row that does not follow a slow sample
        late_rows = np.flatnonzero(cols["late"] > 0)
        natural = [r for r in late_rows if r - 1 not in set(slow)]
        assert slow.size + len(natural) >= 5, (slow, late_rows)


def test_without_limits_a_slow_run_completes_with_its_late_samples_flagged(fw, tmp_path):
    p, log, side = _run(fw, tmp_path, 0.5, "--fault", "latency@100:1500:10", "--max-consecutive-overruns", "0",
                        "--max-overruns", "0")
    assert p.returncode == 0, p.stderr
    cols = read_log(log)
    n_periods = round(0.5 / side["T_s"])
    assert cols["t"].size + side["skipped_periods"] == n_periods
    n_slow = int(np.count_nonzero(cols["latency_us"] >= 1500))
    assert n_slow >= 30 and side["steps"] == cols["t"].size and side["overruns"] >= n_slow
    # the sample after each slow one is flagged late (the last slow one may end the run)
    slow = np.flatnonzero(cols["latency_us"] >= 1500)
    after = slow[slow + 1 < cols["t"].size] + 1
    assert np.all(cols["late"][after] >= 1) and side["skipped_periods"] >= n_slow


def test_unpaced_runs_have_no_late_samples_and_log_the_latency(fw, tmp_path):
    p, log, side = _run(fw, tmp_path, 1, "--fast")
    assert p.returncode == 0, p.stderr
    cols = read_log(log)
    assert not np.any(cols["late"]) and cols["t"].size == 1000
    assert np.all(cols["latency_us"] > 0) and side["io_latency_us"]["samples"] == 1000
    assert side["io_mode"] is None  # the virtual cart has no board and no I/O mode


@pytest.mark.slow
def test_paced_10s_run_reports_its_latency_distribution(fw, tmp_path):
    p, log, side = _run(fw, tmp_path, 10, "--max-consecutive-overruns", "0", "--max-overruns", "0")
    assert p.returncode == 0, p.stderr
    lat = side["io_latency_us"]
    cols = read_log(log)
    assert lat["samples"] == side["steps"] == cols["t"].size >= 9000
    assert 0 < lat["p50"] <= lat["p99"] <= lat["max"]
    assert lat["max"] < 1e6  # very loose: a sample of a virtual cart takes microseconds
    assert lat["max"] == pytest.approx(cols["latency_us"].max(), rel=1e-8)
    assert abs(lat["p50"] - np.median(cols["latency_us"])) <= lat["resolution"] + 1e-9
    names = [c["name"] for c in side["columns"]]
    assert names[:9] == ["t", "r", "y_x_c", "y_x_jc", "y_v_c", "y_v_jc", "u", "late", "latency_us"]
    print(f"paced 10 s at 1 kHz: read-compute-write p50 {lat['p50']} us, p99 {lat['p99']} us, "
          f"max {lat['max']:.1f} us; overruns {side['overruns']}")


@pytest.mark.parametrize("args,needle", [
    (["--max-overruns", "-1"], "--max-overruns"),
    (["--max-consecutive-overruns", "x"], "--max-consecutive-overruns"),
    (["--fault", "latency@5"], "latency@STEP:US"),
    (["--fault", "latency@5:0"], "latency@STEP:US"),
    (["--fault", "latency@999999:10"], "past the last sample"),
])
def test_bad_timing_options_are_usage_errors(fw, tmp_path, args, needle):
    p, log, side = _run(fw, tmp_path, 1, "--fast", *args)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert not log.exists() and side is None
