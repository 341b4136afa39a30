"""Monte Carlo throughput: N sampled plants x LQR, GDI, AGDI, 10 s runs at 1 kHz on the twin.

    .venv/bin/python benchmarks/bench_montecarlo.py [--runs 1000] [--jobs 2] [--reference sine]
                                                    [--twin configs/twin_rig.toml] [--cold] [--smoke]

Prints the compile time (``--cold``: into an empty cache directory, as on a first run), the
simulation time of each controller's N runs, and the total. The goal is 1,000 runs
of 10 s in at most 60 s; the report says which count it measured. The machine is shared, so
the CPU time (all threads) is printed too: it does not grow with other processes' load.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--reference", default="sine", choices=("sine", "square"))
    ap.add_argument("--twin", help="[twin] overlay (default: the config's [twin], all off)")
    ap.add_argument("--cold", action="store_true", help="compile into an empty cache directory")
    from timing import smoke_mode  # benchmarks/timing.py
    smoke = smoke_mode()
    args = ap.parse_args(argv)
    if smoke:  # a few plants, one job: a crash shows, the figures mean nothing
        args.runs, args.jobs = 4, 1
    if args.cold:
        os.environ["LFJC_CACHE_DIR"] = tempfile.mkdtemp(prefix="lfjc-bench-mc-")

    from lfjc.core.config import load_config
    from lfjc.studies.montecarlo import run_montecarlo, summary_table
    from lfjc.sim.twin import apply_twin_overlay

    cfg = load_config()
    if args.twin:
        cfg = apply_twin_overlay(cfg, args.twin)
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_montecarlo(cfg, runs=args.runs, reference=args.reference, jobs=args.jobs, progress=False)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(summary_table(res))
    print(f"machine: {os.cpu_count()} cores, jobs = {args.jobs}, load average {os.getloadavg()[0]:.2f} at the end")
    print(f"compile (3 controllers{', cold cache' if args.cold else ', cache as found'}): {res.compile_time:.2f} s")
    for name, t in res.run_times.items():
        c = res.cpu_times[name]
        print(f"{name:<5} {args.runs} runs x {res.duration:g} s: {t:.2f} s wall ({args.runs / t:.0f} runs/s), "
              f"{c:.2f} s CPU ({c / args.runs * 1e3:.1f} ms per run)")
    sim = sum(res.run_times.values())
    print(f"simulation of {args.runs} plants x {len(res.run_times)} controllers: {sim:.2f} s; "
          f"total with compile and metrics: {total:.2f} s wall, {cpu:.2f} s CPU (all threads; "
          f"on an otherwise idle machine the wall time is about CPU / min(jobs, cores) = "
          f"{cpu / min(args.jobs, os.cpu_count() or 1):.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
