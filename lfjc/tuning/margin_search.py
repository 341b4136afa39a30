"""The margin line search: the most aggressive bandwidth scale that meets the margin targets
(docs/tuning.md, section 8)."""

from __future__ import annotations

import math
import time

from lfjc.derive import build_controller
from lfjc.model import PARAM_NAMES
from lfjc.tuning.parameterization import TuneError, UNCERTAIN_PARAMS, sample_plants

# --- margin line search: the most aggressive setting that meets the margin targets ---------
#
# The same procedure for every controller (docs/tuning.md, section 8): one scale s of the
# controller's bandwidth, applied to the shipped config's values,
#
#   LQR, LQI   position_budget, velocity_budget (and LQI's integral_budget) divided by s:
#              Q scaled by s^2 against R, so s < 1 lowers the loop bandwidth
#   GDI, AGDI  c1, c3 multiplied by s and c2, c4 by s^2 (the error dynamics' bandwidth scaled
#              by s, their damping kept)
#
# and the largest s in [s_min, s_max] at which the loop as it runs on the rig (encoder
# positions, velocity filter, hold, `delay` samples of computation delay) meets every margin
# target of lfjc.analysis.margins (delay margin >= 1 further sample, gain margin >= 6 dB up and down,
# modulus margin >= 0.5) on the nominal plant and on every one of `plants` plants drawn from
# the +-20 % box (sample_plants; the controller is the one built on the nominal config).
# Search: s_max, s_max q, s_max q^2, ... until a feasible s, then bisection between it and the
# last infeasible one to a relative width `rtol`.

def bandwidth_scaled(cfg, controller: str, s: float):
    """``cfg`` with the controller's bandwidth scaled by ``s`` (see above; the law's card,
    :attr:`lfjc.derive.cards.LawCard.bandwidth`, lists the keys and their powers of s)."""
    from lfjc.derive.cards import card
    if not (s > 0 and math.isfinite(s)):
        raise TuneError(f"bandwidth scale must be a finite number > 0, got {s!r}")
    try:
        c = card(controller)
    except ValueError:
        raise TuneError(f"{controller}: no bandwidth scale") from None
    return c.bandwidth_scaled(cfg, s)


def plant_configs(cfg, n: int, seed: int = 0) -> list:
    """The nominal config and ``n`` configs whose plant is drawn from the +-20 % box."""
    th = sample_plants(cfg, n, seed)
    out = [cfg]
    for i in range(n):
        out.append(cfg.replace("plant", **{k: float(th[PARAM_NAMES.index(k), i]) for k in UNCERTAIN_PARAMS}))
    return out


def plant_margins(cfg, controller: str, plants: list, sensor: str = "rig", delay: float = 1.0) -> list:
    """:func:`lfjc.analysis.margins.margins` of the loop of the controller built on ``cfg``
    around each plant config of ``plants`` (``sensor`` path, ``delay`` samples), in order."""
    from lfjc.analysis.loop import build_loop
    from lfjc.analysis.margins import margins
    law = build_controller(controller, cfg)
    return [margins(build_loop(pc, law, sensor, delay)) for pc in plants]


def worst_of(per_plant: list) -> dict:
    """The worst value of each margin over ``per_plant`` (dicts of
    :func:`lfjc.analysis.margins.margins`) and whether every target holds on every plant."""
    from lfjc.analysis.margins import TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN
    worst = {"stable": True, "spectral_radius": 0.0, "delay_margin_samples": math.inf,
             "gain_margin_up_db": math.inf, "gain_margin_down_db": math.inf, "modulus_margin": math.inf,
             "gain_crossover_hz": 0.0}
    for m in per_plant:
        worst["spectral_radius"] = max(worst["spectral_radius"], m["spectral_radius"])
        worst["modulus_margin"] = min(worst["modulus_margin"], m["modulus_margin"])
        if not m["stable"]:
            worst["stable"] = False
            continue
        for k in ("delay_margin_samples", "gain_margin_up_db", "gain_margin_down_db"):
            if m[k] is not None:
                worst[k] = min(worst[k], m[k])
        worst["gain_crossover_hz"] = max(worst["gain_crossover_hz"], m["gain_crossover_hz"] or 0.0)
    if not worst["stable"]:  # margins of an unstable loop are not defined (lfjc.analysis.margins)
        for k in ("delay_margin_samples", "gain_margin_up_db", "gain_margin_down_db"):
            worst[k] = None
    worst["met"] = bool(worst["stable"] and worst["delay_margin_samples"] >= TARGET_DELAY_MARGIN
                        and worst["gain_margin_up_db"] >= TARGET_GAIN_MARGIN_DB
                        and worst["gain_margin_down_db"] >= TARGET_GAIN_MARGIN_DB
                        and worst["modulus_margin"] >= TARGET_MODULUS_MARGIN)
    return worst


def worst_margins(cfg, controller: str, plants: list, sensor: str = "rig", delay: float = 1.0) -> dict:
    """Margins of the loop of the controller built on ``cfg`` around each plant config of
    ``plants``: the worst value of each margin and whether every target holds on every plant."""
    return worst_of(plant_margins(cfg, controller, plants, sensor, delay))


def margin_line_search(cfg, controller: str, plants: int = 8, seed: int = 0, delay: float = 1.0,
                       s_max: float = 1.0, s_min: float = 0.02, q: float = 0.8, rtol: float = 1e-3) -> dict:
    """The largest bandwidth scale ``s`` meeting the margin targets on the nominal and
    ``plants`` sampled plants (see the comment above); returns ``s``, the scaled config, its
    worst margins and the evaluations made. :class:`TuneError` when no ``s >= s_min`` works."""
    t0 = time.perf_counter()
    pcs = plant_configs(cfg, plants, seed)
    trace = []

    def check(s):
        w = worst_margins(bandwidth_scaled(cfg, controller, s), controller,
                          [bandwidth_scaled(pc, controller, s) for pc in pcs], delay=delay)
        trace.append((s, w["met"], w["modulus_margin"]))
        return w

    s, bad = s_max, None
    w = check(s)
    while not w["met"]:
        bad, s = s, s * q
        if s < s_min:
            raise TuneError(f"{controller}: no bandwidth scale >= {s_min:g} meets the margin targets")
        w = check(s)
    good = s
    if bad is not None:
        while bad - good > rtol * good:
            mid = 0.5 * (good + bad)
            wm = check(mid)
            if wm["met"]:
                good, w = mid, wm
            else:
                bad = mid
    return {"controller": controller, "scale": good, "config": bandwidth_scaled(cfg, controller, good),
            "worst": w, "plants": plants, "seed": seed, "delay": delay, "evaluations": trace,
            "wall_s": time.perf_counter() - t0}


