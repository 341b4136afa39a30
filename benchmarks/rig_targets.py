"""The issue-12 targets of one config, from its margins and its twin runs.

    .venv/bin/python benchmarks/rig_targets.py CONFIG TWIN_DIR
    .venv/bin/python benchmarks/rig_targets.py --smoke    (default config, a 1 s twin-compare made here)

TWIN_DIR is the output of `lfjc twin-compare --config CONFIG --out TWIN_DIR` (its CSV logs and
twin_metrics.json). Prints, per controller: the margins of the rig loop with one sample of
delay (`lfjc margins --sensor rig --delay 1`) and the worst over the nominal and 8 plants of
the +-20 % box (lfjc.studies.tune.worst_margins, seed 0); the RMS voltage over the last 2 s of the twin's
sine run; the time the twin's square-wave command spends at the voltage limit later than
0.3 s after a step; the twin-to-ideal ITAE ratios. LQI, which `lfjc twin-compare` does not run
(its tables stand beside the paper's three controllers), is run here on the same twin
(configs/twin_rig.toml, the twin-compare default: pass TWIN_DIR made without --twin/--scenario).
"""
import csv
import json
import sys
from pathlib import Path

import numpy as np

from lfjc.core.config import load_config
from lfjc.studies.margins import analyze
from lfjc.studies.tune import plant_configs, worst_margins

from timing import smoke_mode  # benchmarks/timing.py

smoke = smoke_mode()
duration = 1.0 if smoke else None   # of the twin runs made here (LQI; all of them in smoke mode)
plants = 0 if smoke else 8
if smoke and len(sys.argv) < 3:
    import tempfile

    from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
    from lfjc.studies.twin_compare import run_twin_compare, write_twin_compare
    _cfg = load_config("configs/lfjc_default.toml")
    _tmp = tempfile.TemporaryDirectory(prefix="lfjc-rig-targets-")
    _twin = apply_twin_overlay(_cfg, default_twin_overlay())
    write_twin_compare(run_twin_compare(_twin, duration), _twin, Path(_tmp.name), fmt="svg")
    sys.argv[1:] = ["configs/lfjc_default.toml", _tmp.name]
cfg = load_config(sys.argv[1])
out = Path(sys.argv[2])
metrics = json.loads((out / "twin_metrics.json").read_text())["metrics"]
lim = cfg.limits.voltage_limit


def _lqi_runs():
    from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
    from lfjc.studies.twin_compare import run_twin_compare
    runs = run_twin_compare(apply_twin_overlay(cfg, default_twin_overlay()), duration, controllers=("lqi",))
    for (ctrl, ref), cell in runs.items():
        for kind in ("ideal", "twin"):
            metrics[f"{ctrl}/{ref}/{kind}"] = cell[kind][1]
    return {ref: runs[("lqi", ref)]["twin"][0] for ref in ("square", "sine")}


lqi_twin = _lqi_runs()


def log(ctrl, ref):
    if ctrl == "lqi":
        res = lqi_twin[ref]
        return {"t": res.t, "r": res.ref[:, 0], "u": res.u}
    with open(out / f"twin_{ctrl}_{ref}.csv") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("t", "r", "u")}


def fmt(v, spec=".3g"):
    return "n/a" if v is None else ("inf" if v == float("inf") else f"{v:{spec}}")


for ctrl in ("lqr", "gdi", "agdi", "lqi"):
    m = analyze(cfg, ctrl, "rig", 1, exact_delay=False)
    w = worst_margins(cfg, ctrl, plant_configs(cfg, plants, 0))
    s = log(ctrl, "sine")
    rms_last2 = float(np.sqrt(np.mean(s["u"][s["t"] >= s["t"][-1] - 2.0] ** 2)))
    q = log(ctrl, "square")
    steps = q["t"][1:][np.abs(np.diff(q["r"])) > 1e-9]
    at_lim = np.abs(q["u"]) >= lim * (1 - 1e-9)
    late = np.ones_like(at_lim)
    for ts in np.concatenate([[0.0], steps]):
        late &= ~((q["t"] >= ts) & (q["t"] < ts + 0.3))
    late_at_limit_s = float(np.sum(at_lim & late.astype(bool)) * cfg.sampling.T_s)
    ratios = {f"{sig} {ref}": metrics[f"{ctrl}/{ref}/twin"][f"itae_{sig}"] / metrics[f"{ctrl}/{ref}/ideal"][f"itae_{sig}"]
              for sig in ("xjc", "xc") for ref in ("square", "sine")}
    print(f"{ctrl}: nominal rig/delay 1: rho {m['spectral_radius']:.5f} DM {fmt(m['delay_margin_samples'])} "
          f"GM up {fmt(m['gain_margin_up_db'])} dB GM down {fmt(m['gain_margin_down_db'])} dB "
          f"MM {m['modulus_margin']:.3f}; worst of {plants + 1} plants: rho {w['spectral_radius']:.5f} "
          f"DM {fmt(w['delay_margin_samples'])} GM up {fmt(w['gain_margin_up_db'])} "
          f"GM down {fmt(w['gain_margin_down_db'])} MM {w['modulus_margin']:.3f} met {w['met']}")
    print(f"  twin: sine RMS u last 2 s {rms_last2:.3f} V; square: {late_at_limit_s:.3f} s at the limit "
          f"later than 0.3 s after a step ({len(steps)} steps); twin/ideal ITAE "
          + ", ".join(f"{k} {v:.2f}" for k, v in ratios.items()))
