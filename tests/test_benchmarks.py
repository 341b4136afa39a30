"""Every script in benchmarks/ runs: each in its smoke mode (``--smoke``: a few iterations,
small sizes; benchmarks/timing.py), two at a time, so that a script that crashes fails the
suite. Their figures are not checked here: the goals are ratios the scripts print against a
baseline measured in the same run (docs/performance.md)."""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
HELPERS = {"timing.py"}  # imported by the scripts, not one of them


def _scripts() -> list[str]:
    return sorted(p.name for p in BENCH.glob("*.py") if p.name not in HELPERS)


def test_every_script_is_smoke_tested():
    """A new script in benchmarks/ is run by the test below without being listed; it must
    take ``--smoke`` (benchmarks/timing.py: ``smoke_mode()``)."""
    scripts = _scripts()
    assert len(scripts) >= 9, scripts
    for name in scripts:
        assert "smoke_mode()" in (BENCH / name).read_text(), f"benchmarks/{name} has no smoke mode"


@pytest.mark.slow
def test_benchmark_scripts_run_in_smoke_mode(harness_build_dir, stm32_images):
    env = {**os.environ, "LFJC_BENCH_SMOKE": "1"}

    def run(name):
        extra = {"scenario_agreement.py": ["--build-dir", str(harness_build_dir)],
                 "host_kills.py": ["--build", str(stm32_images)]}.get(name, [])
        p = subprocess.run([sys.executable, str(BENCH / name), "--smoke", *extra], cwd=BENCH.parent, env=env,
                           capture_output=True, text=True, timeout=600)
        return name, p

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(run, _scripts()))
    failed = [f"benchmarks/{name} exited {p.returncode}:\n{p.stderr[-3000:]}" for name, p in results if p.returncode]
    assert not failed, "\n\n".join(failed)
    for name, p in results:
        assert p.stdout.strip(), f"benchmarks/{name} printed nothing"
