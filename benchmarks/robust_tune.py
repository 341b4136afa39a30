"""The robust tuner with the margins as constraints (lfjc.studies.robust_tune, docs/tuning.md section 9)
for LQR, GDI and AGDI, each from the shipped defaults, with the same samples, optimizer and
budget: the nominal plant and PLANTS plants of the +-20 % box (seed 0), running in turn the
scenarios configs/scenarios/nominal.toml and configs/tuning/robust_rig_scenario.toml; IPOPT
with at most 200 iterations and 110 s (the defaults of `lfjc tune --margin-constraints`).

    .venv/bin/python benchmarks/robust_tune.py [PLANTS] [PREFIX] [--smoke]

Prints per controller: wall time (set-up, compilation from the cache, IPOPT, final check),
IPOPT's iterations and status, the worst margins of the result over the samples
(lfjc.studies.tune.worst_margins: lfjc.studies.margins on each sample's rig loop with one sample of delay),
and the mean ITAE over the samples of the result against the start (the shipped defaults).
With PREFIX, writes each tuned config to PREFIX_<controller>.toml. ``--smoke``: LQR only, on the nominal
plant and one sample, 1 s runs, at most two IPOPT iterations, so that a crash shows quickly.
"""
import os
import sys
import time

from lfjc.core.atomic import write_text_atomic
from lfjc.core.config import load_config
from lfjc.studies.robust_tune import robust_tune
from lfjc.sim.scenario import load_scenario

from timing import smoke_mode  # benchmarks/timing.py

smoke = smoke_mode()

plants = int(sys.argv[1]) if len(sys.argv) > 1 else (1 if smoke else 8)
prefix = sys.argv[2] if len(sys.argv) > 2 else None
cfg = load_config("configs/lfjc_default.toml")
scenarios = [load_scenario(f) for f in ("configs/scenarios/nominal.toml", "configs/tuning/robust_rig_scenario.toml")]
print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {os.cpu_count()} cores", flush=True)


def fmt(v, spec=".3g"):
    return "n/a" if v is None else ("inf" if v == float("inf") else f"{v:{spec}}")


t_all = time.perf_counter()
for ctrl in ("lqr",) if smoke else ("lqr", "gdi", "agdi"):
    r = robust_tune(cfg, ctrl, n=plants, seed=0, scenarios=scenarios, max_iter=2 if smoke else 200, max_wall_s=110.0,
                    duration=1.0 if smoke else None)
    w, w0 = r.worst, r.worst0
    print(f"{ctrl}: {r.wall_s:.1f} s wall (IPOPT {r.settings['nlp_wall_s']:.1f} s), {r.iterations} iterations, "
          f"{r.status}; {r.n_samples} samples; cost J {r.cost0:.4f} -> {r.cost:.4f}; back-off {r.backoff:.3g}; "
          f"{r.rejected} trial points rejected (unstable)")
    print("  factors: " + ", ".join(f"{n} {v:.4g}" for n, v in zip(r.names, r.factors))
          + "; " + ", ".join(f"{k} {a:.5g} -> {b:.5g}" for k, a, b in zip(r.keys, r.values0, r.values)))
    for tag, ww in (("start", w0), ("tuned", w)):
        print(f"  worst of {r.n_samples}, {tag}: rho {ww['spectral_radius']:.5f}, DM {fmt(ww['delay_margin_samples'])} samples, "
              f"GM up {fmt(ww['gain_margin_up_db'])} dB, GM down {fmt(ww['gain_margin_down_db'])} dB, "
              f"MM {ww['modulus_margin']:.4f}, crossover <= {fmt(ww['gain_crossover_hz'])} Hz; met {ww['met']}")
    for ref in ("square", "sine"):
        a, b = r.metrics0[ref], r.metrics[ref]
        print(f"  {ref:<6} mean over samples, T = {r.settings['duration_s']:g} s: ITAE x_c {a['itae_xc']:.4g} -> "
              f"{b['itae_xc']:.4g} ({b['itae_xc'] / a['itae_xc']:.2f}x), ITAE x_jc {a['itae_xjc']:.4g} -> "
              f"{b['itae_xjc']:.4g} ({b['itae_xjc'] / a['itae_xjc']:.2f}x), RMS u {a['rms_u']:.3g} -> {b['rms_u']:.3g} V",
              flush=True)
    if prefix:
        write_text_atomic(f"{prefix}_{ctrl}.toml", r.config_text)
print(f"total {time.perf_counter() - t_all:.1f} s; load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
