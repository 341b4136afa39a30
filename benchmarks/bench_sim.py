"""Simulation-core benchmark: a 10 s closed-loop LQR run at 1 kHz with 4 RK4 substeps.

Times, in the same run, (1) the compiled CasADi loop of lfjc.sim.simulate, (2) the same loop on
CasADi's virtual machine, (3) a plain Python/numpy per-step RK4 loop, (4) scipy's solve_ivp
with the voltage held over each sample; prints medians and ratios. Compilation is timed
separately, into an empty cache.

    .venv/bin/python benchmarks/bench_sim.py [--repeat 20]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from timing import median_time  # benchmarks/timing.py

from lfjc.core.config import load_config
from lfjc.derive.lqr import build_lqr
from lfjc.model import linearize
from lfjc.signals.reference import reference_samples
from lfjc.sim.simulate import ClosedLoop
from lfjc.sim.sim_reference import simulate_state_feedback_numpy


def solve_ivp_loop(cfg, K, refs):
    A, B = linearize(cfg)
    b = B.ravel()
    lim = cfg.limits.voltage_limit
    T_s = cfg.sampling.T_s
    x = np.zeros(4)
    xs = np.empty((refs.shape[0], 4))
    for k, r in enumerate(refs):
        u = float(np.clip(-K @ (x - np.array([r[0], r[0], r[1], r[1]])), -lim, lim))
        xs[k] = x
        sol = solve_ivp(lambda t, xx: A @ xx + b * u, (0.0, T_s), x, method="RK45", rtol=1e-9, atol=1e-12)
        x = sol.y[:, -1]
    return xs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    cfg = load_config()
    law = build_lqr(cfg)
    duration = 10.0
    t = np.arange(int(duration / cfg.sampling.T_s)) * cfg.sampling.T_s
    refs = reference_samples("sine", t, cfg.reference.frequency, cfg.reference.amplitude)

    with tempfile.TemporaryDirectory() as tmp:
        os.environ["LFJC_CACHE_DIR"] = tmp
        t0 = time.perf_counter()
        loop = ClosedLoop(cfg, law, "ideal", backend="compiled")
        t_build = time.perf_counter() - t0
        t_compiled = median_time(lambda: loop.run_refs(refs), args.repeat)
        res = loop.run_refs(refs)
    vm = ClosedLoop(cfg, law, "ideal", backend="vm")
    t_vm = median_time(lambda: vm.run_refs(refs), max(3, args.repeat // 4))
    t_numpy = median_time(lambda: simulate_state_feedback_numpy(cfg, law.p, refs), 3)
    xs, _ = simulate_state_feedback_numpy(cfg, law.p, refs)
    t0 = time.perf_counter()
    xi = solve_ivp_loop(cfg, law.p, refs)
    t_ivp = time.perf_counter() - t0

    print(f"10 s closed loop, 1 kHz, {cfg.sampling.rk4_substeps} RK4 substeps, LQR, sine (median of runs)")
    print(f"  generate + compile (empty cache)  {t_build * 1e3:9.1f} ms   (once per controller structure)")
    print(f"  compiled CasADi loop (lfjc.sim.simulate)   {t_compiled * 1e3:9.2f} ms")
    print(f"  CasADi virtual machine            {t_vm * 1e3:9.2f} ms   ratio {t_vm / t_compiled:7.1f}x")
    print(f"  plain Python/numpy RK4 loop       {t_numpy * 1e3:9.1f} ms   ratio {t_numpy / t_compiled:7.1f}x")
    print(f"  scipy solve_ivp per sample        {t_ivp * 1e3:9.1f} ms   ratio {t_ivp / t_compiled:7.1f}x")
    print(f"  max |x - x_numpy| = {np.max(np.abs(res.x - xs)):.2e} m,  max |x - x_solve_ivp| = "
          f"{np.max(np.abs(res.x - xi)):.2e} m")
    goal = "met" if t_numpy / t_compiled >= 200 and t_compiled <= 0.010 else "NOT met"
    print(f"  goal (>= 200x the numpy loop, <= 10 ms): {goal}")


if __name__ == "__main__":
    main()
