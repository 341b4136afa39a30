"""Helpers shared by the benchmark scripts (run as ``python benchmarks/<name>.py``).

Smoke mode: every script takes ``--smoke`` (or ``LFJC_BENCH_SMOKE=1`` in the environment) and
then runs each of its code paths with a few iterations and small sizes, so that a crash shows
in seconds (tests/test_benchmarks.py runs them all this way); its figures then mean nothing.
"""

from __future__ import annotations

import os
import statistics
import sys
import time


def smoke_mode() -> bool:
    """True when ``--smoke`` is on the command line (it is removed from ``sys.argv``, so the
    script's own argument parsing never sees it) or ``LFJC_BENCH_SMOKE=1`` is set."""
    found = "--smoke" in sys.argv[1:]
    if found:
        sys.argv[1:] = [a for a in sys.argv[1:] if a != "--smoke"]
    return found or os.environ.get("LFJC_BENCH_SMOKE") == "1"


def median_time(fn, repeat: int) -> float:
    """Median wall time of ``repeat`` calls of ``fn()``, in seconds."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)
