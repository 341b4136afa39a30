"""Differentiable-simulation benchmark: gradient of a 10 s closed-loop ITAE, and tuning runs.

For each controller (1 kHz, 4 RK4 substeps, ideal sensor, square wave, T = 10 s) times
(1) building the symbolic performance Function, (2) generating and compiling it with its
reverse-mode derivative into an empty cache, (3) one evaluation of the metrics, (4) the
gradient of ITAE_xjc + ITAE_xc with respect to the gains and the 13 plant parameters,
compiled and on CasADi's virtual machine (medians). With ``--tune`` it also runs
``lfjc.studies.tune.tune`` with the default settings (``--scenario both``, optional ``--robust N``)
and reports wall time, IPOPT status and iterations.

    .venv/bin/python benchmarks/bench_diffsim.py [--repeat 5] [--path ideal|twin] [--tune] [--robust N] [--smoke]

``--smoke``: LQR only (unless ``--controllers`` is given), one evaluation each of a 0.5 s loop
(and, with ``--tune``, a tuning run of at most two iterations), so that a crash shows quickly;
the figures then mean nothing.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import casadi as ca
import numpy as np

from timing import median_time, smoke_mode  # benchmarks/timing.py

from lfjc.core.config import load_config
from lfjc.derive import CONTROLLERS, build_controller


def gradient_function(ds):
    n_p = ds.law.n_p
    X = ca.MX.sym("x", n_p + 13)
    R = ca.MX.sym("ref", 5, ds.n)
    out = ds.perf(X[:n_p], X[n_p:], R)
    J = out[0] + out[1]
    return ca.Function("bench_grad", [X, R], [J, ca.gradient(J, X)])


def main():
    smoke = smoke_mode()
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--tune", action="store_true", help="also time a tuning run per controller")
    ap.add_argument("--robust", type=int, default=0, help="plants for the tuning runs (default 0)")
    ap.add_argument("--controllers", default=None, help=f"default {','.join(CONTROLLERS)} (smoke: lqr)")
    ap.add_argument("--path", choices=("ideal", "twin"), default="ideal",
                    help="differentiable loop (twin: configs/twin_rig.toml, quantization as noise)")
    args = ap.parse_args()
    duration = 0.5 if smoke else 10.0
    if smoke:
        args.repeat = 1
    if args.controllers is None:
        args.controllers = "lqr" if smoke else ",".join(CONTROLLERS)
    cfg = load_config()
    if args.path == "twin":
        from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
        cfg = apply_twin_overlay(cfg, default_twin_overlay())
    os.environ["LFJC_CACHE_DIR"] = tempfile.mkdtemp(prefix="lfjc-bench-diffsim-")
    from lfjc.sim.diffsim import DiffSim, performance_function  # after the cache dir is set

    print(f"{duration:g} s closed loop, 1 kHz, 4 RK4 substeps, {args.path} path, square wave; "
          "gradient of ITAE_xjc + ITAE_xc w.r.t. gains and 13 plant parameters")
    for name in args.controllers.split(","):
        law = build_controller(name, cfg)
        t0 = time.perf_counter()
        performance_function(cfg, law, int(round(duration / cfg.sampling.T_s)), args.path)
        t_build = time.perf_counter() - t0
        t0 = time.perf_counter()
        ds = DiffSim(cfg, law, duration, backend="compiled", path=args.path)
        t_compile = time.perf_counter() - t0 - t_build
        vm = DiffSim(cfg, law, duration, backend="vm", path=args.path)
        refs = ds.refs("square")
        x = np.concatenate([law.p, ds.theta])
        g_c, g_vm = gradient_function(ds), gradient_function(vm)
        t_eval = median_time(lambda: ds.evaluate("square"), args.repeat)
        t_grad = median_time(lambda: g_c(x, refs), args.repeat)
        t_grad_vm = median_time(lambda: g_vm(x, refs), max(1, args.repeat // 2))
        a, b = (np.array(g(x, refs)[1]).ravel() for g in (g_c, g_vm))
        diff = np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))
        print(f"  {name:<4} np = {law.n_p:>2}: build {t_build:6.2f} s, generate + compile {t_compile:6.2f} s"
              f" (once); metrics {t_eval * 1e3:7.2f} ms; gradient compiled {t_grad * 1e3:7.2f} ms,"
              f" VM {t_grad_vm * 1e3:7.1f} ms (ratio {t_grad_vm / t_grad:4.1f}x, max rel diff {diff:.1e})")
        goal = "met" if t_grad <= 1.0 else "MISSED"
        print(f"        goal: gradient of a 10 s ITAE <= 1 s: {goal} ({t_grad:.3f} s compiled, "
              f"{t_grad_vm:.3f} s VM)")
    if args.tune:
        from lfjc.studies.tune import tune
        print(f"tuning runs: scenario both, robust {args.robust}, defaults (bound factor 10, max 200 "
              "iterations, L-BFGS); wall time includes building and compiling")
        for name in args.controllers.split(","):
            r = tune(cfg, name, "both", robust=args.robust, **({"max_iter": 2, "duration": duration} if smoke else {}))
            goal = "met" if r.wall_s <= 120 and r.success else ("MISSED (time)" if r.wall_s > 120
                                                               else "MISSED (not converged)")
            print(f"  {name:<4} {r.wall_s:6.1f} s, IPOPT {r.status}, {r.iterations} iterations, "
                  f"cost {r.cost0:.5f} -> {r.cost:.5f}; goal (converged in <= 2 min): {goal}")


if __name__ == "__main__":
    main()
