"""The stated procedure that produced the GDI/AGDI default gains (docs/protocol.md).

Held-out tuning scenarios (not the paper's 0.2 Hz / 20 mm evaluation scenario)::

    square and sine at (0.25 Hz, 15 mm) and (0.15 Hz, 25 mm), T = 10 s,
    both sensor paths ("ideal" and "rig") on the nominal plant, and the "ideal" path on a
    mismatched plant (K_s +20 %, B_eqjc x2, M_c -10 %; the weakly sourced values of
    plant-and-hardware.md) that the controllers' model does not know

Margin: a candidate whose time constants, all made 1.25x faster, give more than 1.5x the
LQR's ITAE in a nominal cell has every ratio multiplied by ``1 + excess``.

Objective: ``J = max(ratio) + 0.05 mean(log ratio)`` over the 24 cells (2 scenarios x
2 references x 2 carts x 3 plant/sensor cases) of ``ratio = ITAE_law / ITAE_LQR``, the LQR being
the Bryson-rule baseline of the config, untouched. Minimax because the target is "lowest in
every cell"; the small geometric-mean term breaks ties between candidates whose worst cell
is the same, so cells that the worst one does not limit still improve.

Stage 1 (GDI, the shared two-loop gains): seeded random search over the box
:data:`STAGE1_BOX`; the loops' characteristic polynomials are kept critically damped
(``c2 = c1^2/4``, ``c4 = c3^2/4``) and the outer loop at most half as fast as the inner one
(``c3 <= c1/2``): the cascade's time-scale separation, without which the outer loop is
unstable on a mismatched plant once ``w`` is small. Stage 2 (AGDI): the stage-1 two-loop gains fixed, seeded
random search over :data:`STAGE2_BOX` for the robust term and the adaptation, with the
"robust term off" point (``eta = 0``, ``C_hat = 0``, no adaptation, i.e. GDI) among the
candidates.

Run ``lfjc search agdi [--samples1 N] [--samples2 N]``; it prints the
winning gains as TOML lines and the objective values.
"""

from __future__ import annotations

import time

import numpy as np

from lfjc.core.config import TwoLoopGains, critically_damped
from lfjc.signals.reference import reference_samples

TUNING_SCENARIOS = ((0.25, 0.015), (0.15, 0.025))  # (Hz, m)
TUNING_DURATION = 10.0  # s
SENSORS = ("ideal", "rig")
# (case, sensor path, plant parameter factors)
CASES = (("nominal", "ideal", {}), ("nominal-rig", "rig", {}),
         ("mismatch", "ideal", {"K_s": 1.2, "B_eqjc": 2.0, "M_c": 0.9}))
# Margin: with every time constant 1.25x faster (scale_bandwidth) the candidate must stay
# within 1.5x the LQR on the nominal plant, or all its ratios are inflated by the excess, so
# that the search does not stop at the edge of a saturation limit cycle (without this, the
# optimum limit-cycled at 10 V once made 1.1x faster).
MARGIN_SCALE = 1.25
MARGIN_BOUND = 1.5
SEED = 20261213

# name: (low, high, "lin" | "log")
STAGE1_BOX = {
    "c1": (60.0, 250.0, "lin"),
    "c3_over_c1": (0.1, 0.5, "lin"),
    "w": (0.0, 3.0, "lin"),
    "prefilter_bandwidth": (30.0, 150.0, "lin"),
    "prefilter_voltage": (7.0, 14.0, "lin"),
    "prefilter_velocity": (0.3, 1.5, "lin"),
    "prefilter_acceleration": (8.0, 40.0, "lin"),
    "prefilter_jerk": (100.0, 10000.0, "log"),
    "prefilter_position_factor": (0.5, 3.0, "lin"),
    "nu0_inner": (1e-6, 1e-2, "log"),
    "null_gain_inner": (0.0, 5.0, "lin"),
}
STAGE2_BOX = {
    "epsilon_o": (1e-4, 1e-1, "log"),
    "epsilon_i": (1e-3, 1.0, "log"),
    "eta_o": (0.0, 30.0, "lin"),
    "eta_i": (0.0, 30.0, "lin"),
    "k1": (0.1, 10.0, "log"),
    "k2": (1e-2, 1e4, "log"),
    "k3": (0.1, 10.0, "log"),
    "k4": (1e-2, 1e4, "log"),
    "C_hat_max_o": (1.0, 1e4, "log"),
    "C_hat_max_i": (0.1, 1e3, "log"),
}


def _sample(box, rng):
    out = {}
    for n, (lo, hi, kind) in box.items():
        out[n] = float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) if kind == "log" \
            else float(rng.uniform(lo, hi))
    return out


def _refine(box, start, score, rng, iterations, log, tag):
    """(1+1) evolution strategy in the box's normalized coordinates (log where stated):
    Gaussian steps of 10 % of the box, halved after 20 failures in a row."""
    def to_u(g):
        return np.array([(np.log(g[n]) - np.log(lo)) / (np.log(hi) - np.log(lo)) if k == "log"
                         else (g[n] - lo) / (hi - lo) for n, (lo, hi, k) in box.items()])

    def from_u(u):
        u = np.clip(u, 0.0, 1.0)
        return {n: float(np.exp(np.log(lo) + ui * (np.log(hi) - np.log(lo)))) if k == "log"
                else float(lo + ui * (hi - lo)) for ui, (n, (lo, hi, k)) in zip(u, box.items())}

    u_best = np.clip(to_u(start), 0.0, 1.0)
    g_best = from_u(u_best)
    r_best = score(g_best)
    sigma, fails = 0.1, 0
    for i in range(iterations):
        u = u_best + sigma * rng.standard_normal(u_best.size)
        g = from_u(u)
        r = score(g)
        if objective(r) < objective(r_best):
            u_best, g_best, r_best, fails = np.clip(u, 0.0, 1.0), g, r, 0
            log(f"{tag} refine {i}: J {objective(r):.4f}, worst ratio {r.max():.3f}")
        else:
            fails += 1
            if fails >= 20:
                sigma, fails = sigma / 2, 0
    return g_best, r_best


def objective(r) -> float:
    """Scalar score of a vector of ITAE ratios (lower is better)."""
    return float(np.max(r) + 0.05 * np.mean(np.log(r)))


def _expand(g):
    """Critically damped loop polynomials from the sampled rate coefficients."""
    g = dict(g)
    g["c2"] = critically_damped(g["c1"])
    g["c3"] = g.pop("c3_over_c1") * g["c1"]
    g["c4"] = critically_damped(g["c3"])
    return g


class Evaluator:
    """ITAE ratios to the Bryson LQR over the tuning cells for one controller structure."""

    def __init__(self, cfg, name):
        from lfjc.derive import build_controller
        from lfjc.sim.simulate import ClosedLoop

        self.law = build_controller(name, cfg)
        n = int(round(TUNING_DURATION / cfg.sampling.T_s))
        self.t = np.arange(n) * cfg.sampling.T_s
        self.refs = {(kind, f, a): reference_samples(kind, self.t, f, a, cfg.reference.offset)
                     for f, a in TUNING_SCENARIOS for kind in ("square", "sine")}
        from lfjc.model import PARAM_NAMES, param_vector
        self.loops = {s: ClosedLoop(cfg, self.law, s) for s in SENSORS}
        self.theta = {}
        for case, _, factors in CASES:
            th = param_vector(cfg).copy()
            for n, f in factors.items():
                th[PARAM_NAMES.index(n)] *= f
            self.theta[case] = th
        lqr = build_controller("lqr", cfg)
        self.lqr = {}
        lqr_loops = {s: ClosedLoop(cfg, lqr, s) for s in SENSORS}
        for case, s, _ in CASES:
            for key, refs in self.refs.items():
                self.lqr[(case,) + key] = self._itae(lqr_loops[s].run_refs(refs, theta=self.theta[case]))

    def _itae(self, res):
        from lfjc.sim.metrics import itae
        r = res.ref[:, 0]
        return np.array([itae(res.t, res.x[:, 0] - r), itae(res.t, res.x[:, 1] - r)])

    def ratios(self, p):
        out = []
        for case, s, _ in CASES:
            for key, refs in self.refs.items():
                v = self._itae(self.loops[s].run_refs(refs, p=p, theta=self.theta[case]))
                out.append(v / self.lqr[(case,) + key])
        r = np.concatenate(out)
        r = np.where(np.isfinite(r), r, 1e6)
        return r * (1.0 + self.margin_excess(p))

    def margin_excess(self, p) -> float:
        """How far the 1.25x faster candidate exceeds 1.5x the LQR (0 if it does not)."""
        from lfjc.derive.agdi import TIME_SCALING
        fast = np.array(p, float)
        for i, n in enumerate(self.law.param_names):
            fast[i] *= MARGIN_SCALE ** TIME_SCALING.get(n, 0)
        worst = 0.0
        for key, refs in self.refs.items():
            v = self._itae(self.loops["ideal"].run_refs(refs, p=fast))
            r = v / self.lqr[("nominal",) + key]
            worst = max(worst, float(np.max(np.where(np.isfinite(r), r, 1e6))))
        return max(0.0, worst - MARGIN_BOUND)

    def p_with(self, base, gains):
        p = np.array(base, float)
        for n, v in gains.items():
            p[self.law.param_names.index(n)] = v
        return p


def tune(cfg, samples1=600, samples2=300, refine1=400, refine2=200, log=print):
    """Run both stages; returns ``(gdi_gains, agdi_gains, summary)``."""
    rng = np.random.default_rng(SEED)
    t0 = time.perf_counter()
    ev = Evaluator(cfg, "gdi")
    base = ev.law.p
    default = {n: float(base[ev.law.param_names.index(n)]) for n in STAGE1_BOX if n != "c3_over_c1"}
    default["c3_over_c1"] = min(0.5, float(base[ev.law.param_names.index("c3")]) / default["c1"])
    best_g, best_r = default, ev.ratios(ev.p_with(base, _expand(default)))
    for i in range(samples1):
        g = _sample(STAGE1_BOX, rng)
        r = ev.ratios(ev.p_with(base, _expand(g)))
        if objective(r) < objective(best_r):
            best_g, best_r = g, r
            log(f"stage 1 sample {i}: J {objective(r):.4f}, worst ratio {r.max():.3f}")
    best_g, best_r = _refine(STAGE1_BOX, best_g, lambda g: ev.ratios(ev.p_with(base, _expand(g))),
                             rng, refine1, log, "stage 1")
    gdi = _expand(best_g)
    log(f"stage 1 done in {time.perf_counter() - t0:.0f} s: worst ratio {best_r.max():.3f}")

    ev2 = Evaluator(cfg, "agdi")
    base2 = ev2.p_with(ev2.law.p, gdi)
    off = {n: (0.0 if n in ("eta_o", "eta_i", "k2", "k4")
               else float(base2[ev2.law.param_names.index(n)])) for n in STAGE2_BOX}
    off_p = ev2.p_with(base2, off)
    off_p[ev2.law.param_names.index("C_hat0_o")] = 0.0
    off_p[ev2.law.param_names.index("C_hat0_i")] = 0.0
    best_a, best_r2 = off, ev2.ratios(off_p)
    for i in range(samples2):
        g = _sample(STAGE2_BOX, rng)
        r = ev2.ratios(ev2.p_with(off_p, g))
        if objective(r) < objective(best_r2):
            best_a, best_r2 = g, r
            log(f"stage 2 sample {i}: J {objective(r):.4f}, worst ratio {r.max():.3f}")
    # refined from the best point so far (the refinement cannot return "off" itself, whose
    # zeros lie outside the log box, so it is kept when nothing beats it)
    cand, cand_r = _refine(STAGE2_BOX, best_a, lambda g: ev2.ratios(ev2.p_with(off_p, g)),
                           rng, refine2, log, "stage 2")
    if objective(cand_r) < objective(best_r2):
        best_a, best_r2 = cand, cand_r
    log(f"stage 2 done in {time.perf_counter() - t0:.0f} s: worst ratio {best_r2.max():.3f}")
    summary = {"gdi_objective": objective(best_r), "agdi_objective": objective(best_r2),
               "gdi_worst_ratio": float(best_r.max()), "gdi_ratios": best_r.tolist(),
               "agdi_worst_ratio": float(best_r2.max()), "agdi_ratios": best_r2.tolist(),
               "seed": SEED, "samples": [samples1, samples2], "refine": [refine1, refine2]}
    return gdi, best_a, summary


def gains_toml(gdi: dict, agdi: dict) -> str:
    """The [two_loop] and [agdi] sections of the gains :func:`tune` returns (c2, c4 left to the
    config: critical damping)."""
    lines = ["[two_loop]", 'damping = "critical"']
    lines += [f"{n} = {v:.6g}" for n, v in gdi.items() if n not in TwoLoopGains.DERIVED["critical"]]
    lines += ["[agdi]", *(f"{n} = {v:.6g}" for n, v in agdi.items())]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # the older spelling of `lfjc search agdi`: the command line parses the arguments
    import os
    import sys
    os.execv(sys.executable, [sys.executable, "-m", "lfjc.cli", "search", "agdi", *sys.argv[1:]])
