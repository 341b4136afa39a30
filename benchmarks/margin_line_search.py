"""The margin line search of docs/tuning.md, section 8 (lfjc.studies.tune.margin_line_search), for every
controller, from a config whose bandwidths are the unscaled ones; prints the scale found, the
worst margins over the nominal and PLANTS sampled plants and the wall time of each search.

    .venv/bin/python benchmarks/margin_line_search.py [CONFIG] [PLANTS] [--smoke]

The default CONFIG is configs/tuning/defaults_2026-12-13.toml (the defaults the shipped ones
were found from); PLANTS defaults to 8. ``--smoke``: the nominal plant only (PLANTS 0), a
coarse search (rtol 0.1), static LQR and AGDI only, so that a crash shows quickly.
"""
import sys
import time

from lfjc.core.config import load_config
from lfjc.studies.tune import margin_line_search

from timing import smoke_mode  # benchmarks/timing.py

smoke = smoke_mode()

cfg = load_config(sys.argv[1] if len(sys.argv) > 1 else "configs/tuning/defaults_2026-12-13.toml")
plants = int(sys.argv[2]) if len(sys.argv) > 2 else (0 if smoke else 8)
t0 = time.perf_counter()
cases = (("lqr state", cfg.replace("lqr", design="state")), ("lqr delay", cfg.replace("lqr", design="delay")),
         ("gdi", cfg), ("agdi", cfg))
for ctrl, c in (cases[::3] if smoke else cases):
    r = margin_line_search(c, ctrl.split()[0], plants=plants, **({"rtol": 0.1} if smoke else {}))
    w = r["worst"]
    print(f"{ctrl}: s = {r['scale']:.4f}; worst of {plants + 1} plants: DM {w['delay_margin_samples']:.2f} samples, "
          f"GM up {w['gain_margin_up_db']:.2f} dB, GM down {w['gain_margin_down_db']:.1f} dB, MM {w['modulus_margin']:.4f}, "
          f"crossover <= {w['gain_crossover_hz']:.1f} Hz; {len(r['evaluations'])} evaluations, {r['wall_s']:.1f} s", flush=True)
print(f"total {time.perf_counter() - t0:.1f} s")
