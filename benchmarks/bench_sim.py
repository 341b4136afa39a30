"""Simulation-core benchmark: a 10 s closed loop at 1 kHz with 4 RK4 substeps.

Times, in the same run, (1) the compiled CasADi loop of lfjc.sim.simulate with the static
state-feedback LQR (design "state", the law the numpy loop implements), (2) the same loop on
CasADi's virtual machine, (3) a plain Python/numpy per-step RK4 loop, (4) scipy's solve_ivp
with the voltage held over each sample; prints medians and ratios. Compilation is timed
separately, into an empty cache. Then the AGDI run end to end as a user calls it,
``ClosedLoop(cfg, agdi, "ideal").run("sine", 10.0)`` (reference samples included), against
the numpy loop of the same run, with its two parts: the reference samples
(lfjc.signals.reference.reference_samples, beside the reference Function evaluated on
CasADi's virtual machine) and the compiled loop.

    .venv/bin/python benchmarks/bench_sim.py [--repeat 20] [--smoke]

The goals are ratios against the numpy loop timed in the same run, so that they hold on a
slower or busier machine too: the compiled LQR loop >= 200x faster than it, and the LQR run
end to end (``loop.run``, reference samples included) >= END_TO_END_GOAL x faster (about 2 ms
where the numpy loop takes about 0.5 s). The AGDI run is reported with its parts, no goal:
its own step (about 130 ns of C, benchmarks/bench_codegen.py) is most of a sample.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from timing import median_time, smoke_mode  # benchmarks/timing.py

from lfjc.core.config import load_config
from lfjc.derive import build_controller
from lfjc.derive.lqr import build_lqr
from lfjc.model import linearize
from lfjc.signals.reference import NREF, reference_function, reference_samples
from lfjc.sim.simulate import ClosedLoop
from lfjc.sim.sim_reference import simulate_state_feedback_numpy

COMPILED_GOAL = 200.0     # numpy loop / compiled LQR loop
END_TO_END_GOAL = 250.0   # numpy loop / LQR run end to end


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


def reference_on_vm(kind, t, frequency, amplitude, offset=0.0):
    """The reference Function mapped over a row of times on CasADi's virtual machine (what
    reference_samples did before it evaluated the Function's instructions with numpy)."""
    fn = reference_function(kind)
    return np.asarray(fn(t.reshape(1, -1), frequency, amplitude, offset)).reshape(NREF, -1).T


def main():
    smoke = smoke_mode()
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    repeat = 2 if smoke else args.repeat
    cfg = load_config()
    law = build_lqr(cfg.replace("lqr", design="state"))  # u = -K (x - x_ref): the numpy loop's law
    duration = 10.0
    rc = cfg.reference
    t = np.arange(int(round(duration / cfg.sampling.T_s))) * cfg.sampling.T_s
    refs = reference_samples("sine", t, rc.frequency, rc.amplitude, rc.offset)
    n_ivp = 200 if smoke else refs.shape[0]

    with tempfile.TemporaryDirectory() as tmp:
        os.environ["LFJC_CACHE_DIR"] = tmp
        t0 = time.perf_counter()
        loop = ClosedLoop(cfg, law, "ideal", backend="compiled")
        t_build = time.perf_counter() - t0
        t_compiled = median_time(lambda: loop.run_refs(refs), repeat)
        t_lqr_e2e = median_time(lambda: loop.run("sine", duration), repeat)
        res = loop.run_refs(refs)
        os.environ.pop("LFJC_CACHE_DIR")
    vm = ClosedLoop(cfg, law, "ideal", backend="vm")
    t_vm = median_time(lambda: vm.run_refs(refs), max(1 if smoke else 3, repeat // 4))
    t_numpy = median_time(lambda: simulate_state_feedback_numpy(cfg, law.p, refs), 1 if smoke else 3)
    xs, _ = simulate_state_feedback_numpy(cfg, law.p, refs)
    t0 = time.perf_counter()
    xi = solve_ivp_loop(cfg, law.p, refs[:n_ivp])
    t_ivp = (time.perf_counter() - t0) * refs.shape[0] / n_ivp

    agdi = ClosedLoop(cfg, build_controller("agdi", cfg), "ideal")
    agdi.run("sine", duration)  # warm
    t_e2e = median_time(lambda: agdi.run("sine", duration), repeat * 2)
    t_ref = median_time(lambda: reference_samples("sine", t, rc.frequency, rc.amplitude, rc.offset), repeat * 2)
    t_ref_vm = median_time(lambda: reference_on_vm("sine", t, rc.frequency, rc.amplitude, rc.offset), repeat)
    t_agdi_loop = median_time(lambda: agdi.run_refs(refs), repeat * 2)
    same = np.array_equal(reference_on_vm("sine", t, rc.frequency, rc.amplitude, rc.offset), refs)

    print(f"10 s closed loop, 1 kHz, {cfg.sampling.rk4_substeps} RK4 substeps, static LQR, sine (median of runs)"
          + ("  [smoke: few runs, figures not meaningful]" if smoke else ""))
    print(f"  generate + compile (empty cache)  {t_build * 1e3:9.1f} ms   (once per controller structure)")
    print(f"  compiled CasADi loop (lfjc.sim.simulate)   {t_compiled * 1e3:9.2f} ms")
    print(f"  CasADi virtual machine            {t_vm * 1e3:9.2f} ms   ratio {t_vm / t_compiled:7.1f}x")
    print(f"  plain Python/numpy RK4 loop       {t_numpy * 1e3:9.1f} ms   ratio {t_numpy / t_compiled:7.1f}x")
    print(f"  scipy solve_ivp per sample        {t_ivp * 1e3:9.1f} ms   ratio {t_ivp / t_compiled:7.1f}x"
          + (f"   (from {n_ivp} samples)" if n_ivp < refs.shape[0] else ""))
    print(f"  max |x - x_numpy| = {np.max(np.abs(res.x - xs)):.2e} m,  max |x - x_solve_ivp| = "
          f"{np.max(np.abs(res.x[:n_ivp] - xi)):.2e} m")
    goal = "met" if t_numpy / t_compiled >= COMPILED_GOAL else "NOT met"
    print(f"  goal (compiled loop >= {COMPILED_GOAL:.0f}x faster than the numpy loop): {goal}")
    print(f"  end to end, loop.run('sine', 10.0)  {t_lqr_e2e * 1e3:7.2f} ms   numpy loop / this "
          f"{t_numpy / t_lqr_e2e:7.1f}x (reference samples included)")
    goal = "met" if t_numpy / t_lqr_e2e >= END_TO_END_GOAL else "NOT met"
    print(f"  goal (end to end >= {END_TO_END_GOAL:.0f}x faster than the numpy loop, about 2 ms): {goal}")
    print("AGDI, ClosedLoop(cfg, agdi, 'ideal').run('sine', 10.0), end to end (median of runs; no goal)")
    print(f"  end to end                        {t_e2e * 1e3:9.2f} ms   numpy loop / this {t_numpy / t_e2e:7.1f}x")
    print(f"    reference samples (numpy over the Function's instructions) {t_ref * 1e3:6.2f} ms;"
          f" on CasADi's VM {t_ref_vm * 1e3:6.2f} ms (ratio {t_ref_vm / t_ref:5.1f}x, identical: {same})")
    print(f"    compiled loop (run_refs)        {t_agdi_loop * 1e3:9.2f} ms")


if __name__ == "__main__":
    main()
