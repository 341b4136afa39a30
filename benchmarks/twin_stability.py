"""Spectral radius of the linearized twin loop (the start check of `lfjc tune --path twin`) for
GDI and AGDI with their loop bandwidths scaled by each factor given.

    .venv/bin/python benchmarks/twin_stability.py CONFIG FACTOR [FACTOR ...]
    .venv/bin/python benchmarks/twin_stability.py --smoke    (the default config, factor 1)
"""
import sys
from lfjc.core.config import load_config
from lfjc.derive import build_controller
from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
from lfjc.sim.diffsim import spectral_radius

from timing import smoke_mode  # benchmarks/timing.py

if smoke_mode() and len(sys.argv) < 3:
    sys.argv[1:] = ["configs/lfjc_default.toml", "1.0"]
cfg = load_config(sys.argv[1])
for ctrl in ("gdi", "agdi"):
    for s in [float(a) for a in sys.argv[2:]]:
        t = cfg.two_loop
        c = cfg.replace("two_loop", c1=t.c1 * s, c2=t.c2 * s * s, c3=t.c3 * s, c4=t.c4 * s * s)
        sim = apply_twin_overlay(c, default_twin_overlay())
        law = build_controller(ctrl, c)
        try:
            r = spectral_radius(sim, law, path="twin")
        except Exception as e:
            r = repr(e)
        print(ctrl, s, r, flush=True)
