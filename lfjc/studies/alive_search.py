"""The search for shipped AGDI gains in which the adaptive term is alive (``lfjc search alive``):
log-uniform points of :data:`SEARCH_BOX` per adaptation law, each checked with the ablation
study's alive test, runs and margins (:mod:`lfjc.studies.ablation`; docs/claims.md)."""

from __future__ import annotations

import time

import numpy as np

from lfjc.studies.ablation import (AT_MAX_LIMIT, REJECTION_TOL, Runner, Variant, alive_test, risen_margins,
                                    run_metrics, scenario_files, worst_matched_ratio)

# --- search for shipped gains in which the adaptive term is alive -------------------------------

# Boxes of the search (log-uniform unless noted). Not searched: the two-loop gains c1..w, which
# hold the margins (docs/tuning.md section 8). The resting linear gain of the robust term
# (eta / epsilon, paper law; K_floor / epsilon, Plestan law) is sampled as a ratio "rest" to
# epsilon: in the rig loop with one sample of delay the modulus margin of the shipped two-loop
# gains (0.507) falls below 0.5 once the inner one passes about 2 1/s. Plestan law: the outer
# gain is held at its floor (band 100 m/s): with w > 0 the outer loop is a least-squares compromise
# between the joint-cart constraint and the cart row, S_o does not go to 0 along the sine, and
# an outer gain that grows while |S_o| > band sat at its bound 35-99 % of every run of a first
# search that adapted it (seed 2, before this box).
SEARCH_BOX = {
    "paper": {"epsilon_i": (0.01, 1.0), "rest_i": (0.1, 2.0), "k4": (1.0, 1e4), "epsilon_a_i": (1.0, 1e3),
              "k3": (1.2, 10.0), "C_hat_max_i": (10.0, 1e3),
              "epsilon_o": (0.005, 0.5), "rest_o": (0.01, 5.0), "k2": (1e-2, 1e4), "k1": (1.2, 10.0),
              "C_hat_max_o": (1.0, 1e3)},
    "plestan": {"epsilon_i": (0.01, 1.0), "rest_i": (0.1, 2.0), "plestan_rate_i": (10.0, 1e6),
                "plestan_band_i": (1e-3, 0.2), "max_over_eps_i": (20.0, 5000.0),
                "epsilon_o": (0.005, 0.5), "rest_o": (0.01, 5.0)},
}
SEARCH_QUICK = ("nominal", "cart_force_step", "voltage_offset_ramp")


def search_gains(law: str, u: dict) -> dict:
    """``[agdi]`` gains of a point ``u`` of :data:`SEARCH_BOX` ``[law]`` (the ratios resolved)."""
    g = {k: v for k, v in u.items() if not k.startswith(("rest_", "max_over_eps_"))}
    for side in ("o", "i"):
        rest = u[f"rest_{side}"] * u[f"epsilon_{side}"]
        if law == "paper":
            g[f"eta_{side}"] = rest
        elif f"max_over_eps_{side}" in u:
            g[f"plestan_floor_{side}"] = rest
            g[f"plestan_max_{side}"] = max(u[f"max_over_eps_{side}"] * u[f"epsilon_{side}"], 2 * rest)
        else:  # a fixed gain: |S| always inside the band (100 m/s), so K stays at its floor
            g.update({f"plestan_floor_{side}": rest, f"plestan_rate_{side}": 1.0,
                      f"plestan_max_{side}": 2 * rest, f"plestan_band_{side}": 100.0})
    if law == "paper":
        g.update(C_hat0_o=0.0, C_hat0_i=0.0, epsilon_a_o=1.0)
    return g


def _quick_point(runner, v, scen, g) -> dict:
    quick = {}
    for n in SEARCH_QUICK:
        r, lw = runner.run(v, scen[n], g)
        quick[n] = run_metrics(r, lw, v.cfg.replace("agdi", **g))
    a = alive_test(runner, v, v.cfg, g)
    a.pop("trace")
    return {"gains": g, "worst_ratio": worst_matched_ratio([m for n, m in quick.items() if n != "nominal"], quick["nominal"]), "alive": a,
            "completed": all(m["exit_reason"] == "completed" for m in quick.values()),
            "nominal": {k: quick["nominal"][k] for k in ("itae_xc", "itae_xjc")},
            "matched": {n: {k: quick[n][k] for k in ("itae_xc", "itae_xjc")} for n in SEARCH_QUICK[1:]}}


def _full_point(runner, v, scen, cfg, law, p) -> dict:
    """Every scenario of the suite (share at the upper bound) and the margins, at rest and risen."""
    c = v.cfg.replace("agdi", **p["gains"])
    worst, where, p["at_max"] = 0.0, None, {}
    for n, sc in scen.items():
        r, lw = runner.run(v, sc, p["gains"])
        m = run_metrics(r, lw, c)
        p["at_max"][n] = {"o": m["C_hat_o"]["at_max"], "i": m["C_hat_i"]["at_max"],
                          "completed": m["exit_reason"] == "completed"}
        share = max(m["C_hat_o"]["at_max"], m["C_hat_i"]["at_max"])
        if share >= worst:
            worst, where = share, n
    p["completed_suite"] = all(d["completed"] for d in p["at_max"].values())
    p["worst_at_max"], p["worst_at_max_scenario"] = worst, where
    p["margins"] = risen_margins(cfg, law, p["gains"], p["alive"])
    p["targets"] = {"alive_inner": p["alive"]["i"]["alive"], "alive_outer": p["alive"]["o"]["alive"],
                    "rejection": bool(p["worst_ratio"] <= 1 + REJECTION_TOL),
                    "bounded": bool(worst < AT_MAX_LIMIT),
                    "margins_at_rest": p["margins"]["rest"]["targets_met"]}
    p["feasible"] = bool(p["completed"] and all(v_ for k, v_ in p["targets"].items() if k != "alive_outer"))
    p["compromise"] = compromise(p)
    return p


# The compromise when no point is feasible: every target but the rejection met (inner gain
# alive, bounded, rig-loop margins at rest), and with the adaptive gain at its risen value the
# rig loop still stable with at least this many further samples of delay margin; among those,
# the lowest worst matched ratio.
RISEN_MIN_DELAY_MARGIN = 1.0


def compromise(p) -> bool:
    t, risen = p["targets"], p["margins"]["risen"]
    return bool(p["completed"] and p["completed_suite"] and t["alive_inner"] and t["bounded"]
                and t["margins_at_rest"] and risen["stable"]
                and (risen["delay_margin_samples"] or 0.0) >= RISEN_MIN_DELAY_MARGIN)


def alive_search(cfg, samples: int = 60, seed: int = 0, keep: int = 4, refine: int = 0,
                 progress=None, box_overrides=None) -> dict:
    """Seeded random search over :data:`SEARCH_BOX` for each adaptation law. Each point: ITAE
    on the nominal and the two matched-disturbance scenarios and the 1 N cart pulse
    (:func:`alive_test`); the ``keep`` best per law (alive inner gain first, then the worst
    matched ratio) are run on every scenario of the suite (share of time at the upper bound)
    and their margins computed in the rig loop with one sample of delay, at rest and risen.
    A point is ``feasible`` when it meets every target of the brief: inner C_hat alive, worst
    matched ratio <= 1.1, at the upper bound < 5 % in every scenario, rig-loop margins at rest.
    ``refine``: that many log-normal steps (sigma 0.3 on every searched quantity, kept in the
    box) from the best feasible point, else the best :func:`compromise`, kept when better."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    runner = Runner()
    scen = {s.name: s for s in scenario_files()}
    boxes = {law: dict(b) for law, b in SEARCH_BOX.items()}
    for law, b in boxes.items():
        for k, lim in (box_overrides or {}).items():
            if k in b:
                b[k] = lim
    out = {"samples": samples, "seed": seed, "keep": keep, "refine": refine, "box": boxes,
           "risen_min_delay_margin": RISEN_MIN_DELAY_MARGIN, "laws": {}, "best": {}}
    for law in ("paper", "plestan"):
        v = Variant(f"search_{law}", "agdi", cfg.replace("agdi", adaptation=law))
        box = boxes[law]
        pts = []
        for _ in range(samples):
            u = {k: float(np.exp(rng.uniform(np.log(a), np.log(b)))) for k, (a, b) in box.items()}
            pts.append(_quick_point(runner, v, scen, search_gains(law, u)))
            pts[-1]["u"] = u
            if progress:
                progress(law, len(pts), pts[-1])
        pts.sort(key=lambda p: (not (p["alive"]["i"]["alive"] and p["completed"]), p["worst_ratio"]))
        for p in pts[:keep]:
            _full_point(runner, v, scen, cfg, law, p)

        def best_of(ps):
            done = [p for p in ps if "targets" in p]
            for key in ("feasible", "compromise"):
                c = [p for p in done if p[key]]
                if c:
                    return min(c, key=lambda p: p["worst_ratio"]), key
            return None, None
        best, kind = best_of(pts)
        steps = []
        for _ in range(refine if best is not None else 0):
            u = {k: float(np.clip(best["u"][k] * np.exp(0.3 * rng.standard_normal()), *box[k])) for k in box}
            p = _quick_point(runner, v, scen, search_gains(law, u))
            p["u"] = u
            if p["worst_ratio"] < best["worst_ratio"] and p["completed"] and p["alive"]["i"]["alive"]:
                _full_point(runner, v, scen, cfg, law, p)
                if p[kind] or p["feasible"]:
                    best, kind = (p, "feasible") if p["feasible"] else (p, kind)
            steps.append(p)
            if progress:
                progress(law + " refine", len(steps), p)
        out["laws"][law] = pts + steps
        out["best"][law] = {"kind": kind, "point": best}
    out["runtime_s"] = time.perf_counter() - t0
    return out


if __name__ == "__main__":  # as `lfjc search alive`: the command line parses the arguments
    import os
    import sys
    os.execv(sys.executable, [sys.executable, "-m", "lfjc.cli", "search", "alive", *sys.argv[1:]])
