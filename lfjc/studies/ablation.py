"""Ablation of the AGDI law: what each of its parts adds, on every plant scenario.

``lfjc ablation --out DIR`` runs these variants on the sine reference of the config over
every scenario of ``configs/scenarios/`` (the one closed-loop sample, :class:`lfjc.sim.twin.TwinLoop`
with the scenario, as ``lfjc simulate --scenario`` runs it):

``lqr``, ``lqi``, ``gdi``
    the shipped laws with the config's gains.
``gdi_int``
    GDI with integral action: the AGDI law with the adaptation off (``k2 = k4 = 0``,
    ``C_hat0 = C_hat_max = 0``, so ``C = eta``) and boundary layers so wide
    (``epsilon = EPS_LINEAR``) that ``sat(S / epsilon) = S / epsilon`` throughout (checked per
    run: ``max |S| / epsilon`` is reported): the robust term is then the linear feedback
    ``-lambda N* S`` of the integral sliding surface ``S = phi' + c_a phi + c_b int(phi) dt``,
    i.e. an integral of the joint cart's error in the outer loop and of the cart's error in the
    inner one, with ``lambda = eta / epsilon = c_a / 2`` per loop (``S' = -lambda S`` adds a
    pole at ``-lambda`` to the loop's double pole at ``-c_a / 2``). With ``C = 0`` the AGDI
    law *is* GDI: the integral sits inside ``S``, and ``S`` acts only through ``C``.
``smc_fixed``
    fixed-gain sliding mode: the AGDI law with the adaptation off and the shipped boundary
    layers; ``eta_o = eta_i = eta`` from :data:`ETA_GRID`, the smallest for which the worst
    matched-disturbance ITAE (both carts) is within 10 % of its own disturbance-free ITAE
    (:func:`tune_fixed_eta`; if none is, the grid's best, and the report says so).
``agdi_paper``, ``agdi_plestan``
    AGDI with the config's gains and each adaptation law (``[agdi] adaptation``).
``agdi_active_paper``, ``agdi_active_plestan``
    the same with the ``[agdi]`` overlay ``configs/agdi_active.toml`` (a proposal, not the
    shipped defaults).

Metrics per run: ITAE of ``x_c`` and ``x_jc`` against the raw reference (m s^2), peak and RMS
voltage, the chattering index (:func:`chattering`: total variation of ``u`` per second, and
the mean-square power of ``u`` above 50 Hz), the range of each adaptive gain and the share of
samples at each bound (:func:`bound_share`). Results go to ``results.json`` and ``report.md``
with figures, written atomically. The report also gives each AGDI variant's margins in the rig
loop with one sample of delay at rest and with its adaptive gain risen (:func:`risen_margins`).

``lfjc search alive --out FILE [...]`` (:mod:`lfjc.studies.alive_search`)
runs :func:`alive_search`, the bounded search for ``[agdi]`` gains with an alive adaptive term
(docs/claims.md, "Shipped defaults with a live adaptive term").
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from lfjc.core.config import ConfigError, read_toml
from lfjc.derive import LABELS
from lfjc.sim.metrics import ITAE_UNITS, itae
from lfjc.sim.scenario import SCENARIO_DIR, Disturbance, Scenario, load_scenario

HF_CUTOFF = 50.0          # Hz: the chattering index's power band starts here
EPS_LINEAR = 1.0e3        # m/s: boundary layer of gdi_int (|S| stays far below it)
ETA_GRID = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)   # m/s^2, fixed-gain sliding mode
MATCHED = ("cart_force", "voltage")    # disturbance kinds on the motor's channel
REJECTION_TOL = 0.10      # target: disturbed ITAE within 10 % of disturbance-free
EQUAL_TOL = 0.05          # "equal disturbance rejection": worst matched ITAE within 5 %
CHATTER_RATIO = 0.7       # target: AGDI's chattering at most 0.7x the fixed-gain sliding mode's
AT_MAX_LIMIT = 0.05       # target: C_hat at C_hat_max less than 5 % of the time
PULSE = Disturbance("cart_force", "pulse", 1.0, 3.0, 3.0)   # 1 N on the cart over 3-6 s
RETURN_WINDOW = 2.0       # s: C_hat must be back within this after the pulse ends
ALIVE_RISE = 10.0         # C_hat must rise at least this factor under the pulse
ACTIVE_OVERLAY = "agdi_active.toml"
VARIANT_LABELS = {
    "lqr": LABELS["lqr"], "lqi": LABELS["lqi"], "gdi": LABELS["gdi"], "gdi_int": f"{LABELS['gdi']} + integral",
    "smc_fixed": "fixed-gain SM", "agdi_paper": "AGDI (paper law)", "agdi_plestan": "AGDI (Plestan law)",
    "agdi_active_paper": "AGDI active (paper law)", "agdi_active_plestan": "AGDI active (Plestan law)",
}
ADAPTIVE = ("agdi_paper", "agdi_plestan", "agdi_active_paper", "agdi_active_plestan")


# --- metrics ---------------------------------------------------------------------------------

def chattering(u, T_s: float, cutoff: float = HF_CUTOFF) -> dict:
    """Chattering index of a voltage sequence sampled at ``T_s``.

    ``tv_per_s``: total variation ``sum |u_{k+1} - u_k|`` divided by the duration
    ``(N - 1) T_s`` (V/s). ``hf_power``: the mean-square of ``u`` carried by the frequencies
    above ``cutoff`` (V^2), by Parseval over the one-sided FFT of the whole record
    (``mean(u^2) = sum_k P_k``; a sine of amplitude A above the cutoff gives A^2 / 2).
    """
    u = np.asarray(u, float)
    n = u.size
    if n < 2:
        return {"tv_per_s": 0.0, "hf_power": 0.0}
    tv = float(np.sum(np.abs(np.diff(u))) / ((n - 1) * T_s))
    X = np.fft.rfft(u)
    f = np.fft.rfftfreq(n, T_s)
    P = np.abs(X) ** 2 / n**2
    P[1:] *= 2.0
    if n % 2 == 0:
        P[-1] /= 2.0          # the Nyquist bin has no mirror
    return {"tv_per_s": tv, "hf_power": float(P[f > cutoff].sum())}


def bound_share(c, lo: float, hi: float, rtol: float = 1e-9) -> dict:
    """Range of an adaptive gain and the share of samples at each of its bounds ``[lo, hi]``
    (within ``rtol`` of the bound's magnitude, at least 1e-12)."""
    c = np.asarray(c, float)
    tol_hi = max(abs(hi) * rtol, 1e-12)
    tol_lo = max(abs(lo) * rtol, 1e-12)
    return {"min": float(c.min()), "max": float(c.max()), "lo": float(lo), "hi": float(hi),
            "at_max": float(np.mean(c >= hi - tol_hi)), "at_min": float(np.mean(c <= lo + tol_lo))}


def _ratio(a, b):
    return float(a / b) if b > 0 else float("inf")


# --- variants --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Variant:
    key: str
    controller: str            # lqr, lqi, gdi, agdi
    cfg: object                # config the law is built from
    gains: tuple = ()          # (name, value) overrides of the law's p
    note: str = ""


def load_overlay(cfg, path):
    """``cfg`` with ``[agdi]`` replaced from a TOML file holding only an ``[agdi]`` table
    (keys left out keep ``cfg``'s values; validated like the config)."""
    p = Path(path)
    data = read_toml(p)
    extra = [k for k in data if k != "agdi"]
    if extra or "agdi" not in data or not isinstance(data["agdi"], dict):
        raise ConfigError(f"{p}: an [agdi] overlay holds only an [agdi] table")
    return cfg.replace("agdi", **data["agdi"])


def default_overlay_path():
    from lfjc.core import project
    return project.project_or_packaged("configs") / ACTIVE_OVERLAY


def adaptation_off(cfg) -> dict:
    """Gains of the AGDI law (paper adaptation) with the adaptive gains held at 0: C = eta."""
    return {"k2": 0.0, "k4": 0.0, "C_hat0_o": 0.0, "C_hat0_i": 0.0, "C_hat_max_o": 0.0, "C_hat_max_i": 0.0}


def gdi_int_gains(cfg) -> dict:
    tl = cfg.two_loop
    g = adaptation_off(cfg)
    g.update(epsilon_o=EPS_LINEAR, epsilon_i=EPS_LINEAR, eta_o=tl.c3 / 2 * EPS_LINEAR, eta_i=tl.c1 / 2 * EPS_LINEAR)
    return g


def smc_gains(cfg, eta: float) -> dict:
    g = adaptation_off(cfg)
    g.update(eta_o=eta, eta_i=eta)
    return g


def base_variants(cfg, active_cfg=None) -> list:
    plain = cfg.replace("agdi", adaptation="paper")
    out = [Variant("lqr", "lqr", cfg), Variant("lqi", "lqi", cfg), Variant("gdi", "gdi", cfg),
           Variant("gdi_int", "agdi", plain, tuple(gdi_int_gains(cfg).items()),
                   "AGDI law, adaptation off, linear robust term lambda = c_a/2"),
           Variant("agdi_paper", "agdi", plain), Variant("agdi_plestan", "agdi", cfg.replace("agdi", adaptation="plestan"))]
    if active_cfg is not None:
        out += [Variant("agdi_active_paper", "agdi", active_cfg.replace("agdi", adaptation="paper")),
                Variant("agdi_active_plestan", "agdi", active_cfg.replace("agdi", adaptation="plestan"))]
    return out


# --- running ---------------------------------------------------------------------------------

class Runner:
    """Compiled loops cached per (controller, config, scenario); gains are inputs of the loop."""

    def __init__(self, duration: float | None = None):
        self._loops = {}
        self._laws = {}
        self.duration = duration

    def law(self, v: Variant):
        from lfjc.derive import build_controller
        key = (v.controller, v.cfg.sha256)
        if key not in self._laws:
            self._laws[key] = build_controller(v.controller, v.cfg)
        return self._laws[key]

    def run(self, v: Variant, sc: Scenario, gains=None):
        from lfjc.derive.agdi import with_gains
        from lfjc.sim.twin import TwinLoop
        law = self.law(v)
        key = (v.controller, v.cfg.sha256, sc.name, sc.sha256)
        loop = self._loops.get(key)
        if loop is None:
            loop = self._loops[key] = TwinLoop(v.cfg, law, scenario=sc)
        g = dict(v.gains)
        g.update(gains or {})
        p = with_gains(law, **g) if g else None
        res = loop.run("sine", self.duration, p=p)
        return res.stopped_at_limit(v.cfg.limits.position_limit), law


def run_metrics(res, law, cfg) -> dict:
    e_c = res.ref[:, 0] - res.x[:, 0]
    e_jc = res.ref[:, 0] - res.x[:, 1]
    m = {"itae_xc": itae(res.t, e_c), "itae_xjc": itae(res.t, e_jc),
         "peak_u": float(np.max(np.abs(res.u))), "rms_u": float(np.sqrt(np.mean(res.u**2))),
         "exit_reason": res.exit_reason}
    m.update(chattering(res.u, res.T_s))
    names = list(res.diag_names)
    if law.name == "agdi":
        ag = cfg.agdi
        plestan = ag.adaptation == "plestan"
        for side in ("o", "i"):
            c = res.diag[:, names.index(f"C_hat_{side}")]
            if plestan:
                lo, hi = getattr(ag, f"plestan_floor_{side}"), getattr(ag, f"plestan_max_{side}")
            else:
                lo, hi = 0.0, getattr(ag, f"C_hat_max_{side}")
            m[f"C_hat_{side}"] = bound_share(c, lo, hi)
            S = res.diag[:, names.index(f"S_{side}")]
            m[f"max_abs_S_{side}"] = float(np.max(np.abs(S)))
    return m


def _active_eps(res, law, gains):
    """``max |S| / epsilon`` per loop of a run with these gains (1 or more: not linear)."""
    names = list(res.diag_names)
    p = dict(zip(law.param_names, law.p))
    p.update(gains)
    return {s: float(np.max(np.abs(res.diag[:, names.index(f"S_{s}")])) / p[f"epsilon_{s}"]) for s in ("o", "i")}


def scenario_files(quick: bool = False) -> list:
    files = sorted(SCENARIO_DIR.glob("*.toml"))
    if quick:
        keep = ("nominal", "cart_force_step", "joint_force_step")
        files = [f for f in files if f.stem in keep]
    return [load_scenario(f) for f in files]


def matched(sc: Scenario) -> bool:
    return sc.has_disturbance and all(d.kind in MATCHED for d in sc.disturbances) and sc.sensor == "ideal" \
        and not sc.friction and sc.delay == 0 and not sc.mismatch


def worst_matched_ratio(rows_by_sc, nominal):
    """Worst matched-disturbance ITAE ratio (both carts) to the disturbance-free ITAE."""
    worst = 0.0
    for m in rows_by_sc:
        worst = max(worst, m["itae_xc"] / nominal["itae_xc"], m["itae_xjc"] / nominal["itae_xjc"])
    return worst


def tune_fixed_eta(runner, cfg, scenarios, grid=ETA_GRID) -> dict:
    """The fixed-gain sliding mode's eta: the smallest on ``grid`` whose worst matched-
    disturbance ITAE ratio (to its own disturbance-free ITAE, both carts) is <= 1.10."""
    base = Variant("smc_fixed", "agdi", cfg.replace("agdi", adaptation="paper"))
    nominal = next(s for s in scenarios if s.name == "nominal")
    dist = [s for s in scenarios if matched(s)]
    table = []
    for eta in grid:
        g = smc_gains(cfg, eta)
        res, law = runner.run(base, nominal, g)
        nom = run_metrics(res, law, base.cfg)
        ms = []
        for s in dist:
            r, _ = runner.run(base, s, g)
            ms.append(run_metrics(r, law, base.cfg))
        worst = worst_matched_ratio(ms, nom)
        table.append({"eta": eta, "worst_ratio": worst, "nominal": nom,
                      "matched": {s.name: m for s, m in zip(dist, ms)},
                      "ok": bool(worst <= 1 + REJECTION_TOL and all(m["exit_reason"] == "completed" for m in ms))})
    ok = [r for r in table if r["ok"]]
    chosen = ok[0] if ok else min(table, key=lambda r: r["worst_ratio"])
    return {"grid": table, "eta": chosen["eta"], "met": bool(ok),
            "rule": f"smallest eta_o = eta_i on {list(grid)} with worst matched-disturbance ITAE "
                    f"<= {1 + REJECTION_TOL:g} x disturbance-free (both carts)"}


def alive_test(runner, v: Variant, cfg, gains=None) -> dict:
    """C_hat under a 1 N cart-force pulse (3-6 s, nominal plant): the rise factor of the peak
    over the value just before the pulse (mean over 2-3 s, at least 1e-12), and the time after
    the pulse ends at which C_hat is back below ``pre + 0.1 (peak - pre)``."""
    sc = Scenario(name="cart_force_pulse", description="1 N on the cart over 3-6 s",
                  disturbances=(PULSE,))
    res, law = runner.run(v, sc, gains)
    names = list(res.diag_names)
    t = res.t
    out = {}
    t_end = PULSE.time + PULSE.duration
    for side in ("o", "i"):
        c = res.diag[:, names.index(f"C_hat_{side}")]
        pre = float(max(np.mean(c[(t >= PULSE.time - 1) & (t < PULSE.time)]), 1e-12))
        during = (t >= PULSE.time) & (t < t_end)
        peak = float(c[during].max())
        thresh = pre + 0.1 * (peak - pre)
        after = np.flatnonzero((t >= t_end) & (c <= thresh))
        # back = from then on it stays below the threshold until the end of the run
        back = None
        above = np.flatnonzero((t >= t_end) & (c > thresh))
        if after.size:
            last_above = above[-1] if above.size else -1
            if last_above < t.size - 1:
                back = float(t[last_above + 1] - t_end) if last_above >= 0 else 0.0
        rise = peak / pre
        C = res.diag[:, names.index(f"C_{side}")]
        C_pre = float(np.mean(C[(t >= PULSE.time - 1) & (t < PULSE.time)]))
        C_peak = float(C[during].max())
        out[side] = {"pre": pre, "peak": peak, "rise": rise, "return_s": back,
                     "C_pre": C_pre, "C_peak": C_peak, "C_rise": _ratio(C_peak, C_pre),
                     "alive": bool(rise >= ALIVE_RISE and back is not None and back <= RETURN_WINDOW)}
    out["exit_reason"] = res.exit_reason
    out["trace"] = {"t": t[::10].tolist(), "C_hat_o": res.diag[::10, names.index("C_hat_o")].tolist(),
                    "C_hat_i": res.diag[::10, names.index("C_hat_i")].tolist()}
    return out


# --- the study -------------------------------------------------------------------------------

def fmt(x) -> str:
    """How every number of the report is written (the test reads them back)."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"


def equal_rejection(runner, cfg_layers, target: dict, scenarios, grid, refine: int = 12) -> dict:
    """A fixed-gain sliding mode (adaptation off, boundary layers of ``cfg_layers``) at the
    disturbance rejection of ``target`` (``{scenario: metrics}`` of the matched scenarios): the
    eta of ``grid`` whose matched ITAEs (both carts) are closest to the target's in the worst
    relative difference, refined by ``refine`` log-spaced points between that point's grid
    neighbours; ``within`` says whether the difference is <= 5 %."""
    v = Variant("smc_equal", "agdi", cfg_layers.replace("agdi", adaptation="paper"))
    nominal = next(s for s in scenarios if s.name == "nominal")
    dist = [s for s in scenarios if s.name in target]
    best = None
    table = []

    def trial(eta):
        nonlocal best
        g = smc_gains(cfg_layers, eta)
        ms = {}
        for s in dist:
            r, law = runner.run(v, s, g)
            ms[s.name] = run_metrics(r, law, v.cfg)
        diff = max(abs(ms[n][k] / target[n][k] - 1) for n in ms for k in ("itae_xc", "itae_xjc"))
        table.append({"eta": float(eta), "worst_rel_diff": diff})
        if best is None or diff < best["worst_rel_diff"]:
            best = {"eta": float(eta), "worst_rel_diff": diff, "matched": ms}

    grid = list(grid)
    for eta in grid:
        trial(eta)
    # refine between the best point's neighbours on the grid (same log spacing / refine)
    j = grid.index(best["eta"])
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
    for eta in np.geomspace(lo, hi, refine + 2)[1:-1]:
        trial(float(eta))
    r, law = runner.run(v, nominal, smc_gains(cfg_layers, best["eta"]))
    best["nominal"] = run_metrics(r, law, v.cfg)
    best["within"] = bool(best["worst_rel_diff"] <= EQUAL_TOL)
    best["grid"] = table
    return best


def run_study(cfg, quick: bool = False, overlay=None, progress=None) -> tuple[dict, dict]:
    """All variants on all scenarios. Returns ``(results, traces)``; ``traces[(variant,
    scenario)]`` holds the runs the figures need."""
    t0 = time.perf_counter()
    overlay = default_overlay_path() if overlay is None else Path(overlay)
    active_cfg = load_overlay(cfg, overlay)
    runner = Runner(duration=4.0 if quick else None)
    scenarios = scenario_files(quick)
    if not any(s.name == "nominal" for s in scenarios):
        raise ConfigError(f"{SCENARIO_DIR}: no nominal.toml scenario (the disturbance-free reference)")
    tuning = tune_fixed_eta(runner, cfg, scenarios, ETA_GRID[2:5] if quick else ETA_GRID)
    variants = base_variants(cfg, active_cfg)
    variants.insert(4, Variant("smc_fixed", "agdi", cfg.replace("agdi", adaptation="paper"),
                               tuple(smc_gains(cfg, tuning["eta"]).items()),
                               f"adaptation off, eta_o = eta_i = {tuning['eta']:g}, shipped boundary layers"))
    rows = []
    traces = {}
    keep = {"nominal", "cart_force_step", "voltage_offset_ramp", "joint_force_step"}
    for v in variants:
        for s in scenarios:
            res, law = runner.run(v, s)
            m = run_metrics(res, law, v.cfg)
            if v.key == "gdi_int":
                m["max_S_over_eps"] = _active_eps(res, law, dict(v.gains))
            rows.append({"variant": v.key, "scenario": s.name, **m})
            if s.name in keep:
                traces[(v.key, s.name)] = res
        if progress:
            progress(v.key)
    by = {(r["variant"], r["scenario"]): r for r in rows}
    matched_names = [s.name for s in scenarios if matched(s)]
    alive = {v.key: alive_test(runner, v, v.cfg) for v in variants if v.key in ADAPTIVE}
    grid = np.geomspace(0.005, 20.0, 7 if quick else 25)
    equal = {}
    for key in ("agdi_paper", "agdi_active_paper", "agdi_active_plestan"):
        v = next(x for x in variants if x.key == key)
        target = {n: by[(key, n)] for n in matched_names}
        if target:
            eq = equal_rejection(runner, v.cfg, target, scenarios, grid, 3 if quick else 12)
            eq["ratio_tv"] = _ratio(by[(key, "nominal")]["tv_per_s"], eq["nominal"]["tv_per_s"])
            eq["ratio_hf"] = _ratio(by[(key, "nominal")]["hf_power"], eq["nominal"]["hf_power"])
            equal[key] = eq
    results = {"config": str(cfg.path), "config_sha256": cfg.sha256, "overlay": str(overlay),
               "overlay_agdi": dataclasses.asdict(active_cfg.agdi), "units": {"itae": ITAE_UNITS, "tv_per_s": "V/s",
                                                                               "hf_power": "V^2", "voltage": "V"},
               "reference": "sine", "duration_s": runner.duration or cfg.reference.duration, "quick": quick,
               "scenarios": [{"name": s.name, "summary": s.summary(), "matched": matched(s)} for s in scenarios],
               "variants": [{"key": v.key, "label": VARIANT_LABELS[v.key], "controller": v.controller,
                             "adaptation": v.cfg.agdi.adaptation if v.controller == "agdi" else None,
                             "gains": dict(v.gains), "note": v.note} for v in variants],
               "rows": rows, "smc_tuning": tuning, "alive": alive, "equal_rejection": equal}
    results["margins"] = variant_margins(variants)
    results["margins_rig_delay1"] = {v.key: risen_margins(v.cfg, v.cfg.agdi.adaptation, {}, alive[v.key])
                                     for v in variants if v.key in alive}
    results["targets"] = targets(results)
    results["runtime_s"] = time.perf_counter() - t0
    return results, traces


def variant_margins(variants) -> dict:
    """:func:`lfjc.studies.margins.analyze` of each AGDI variant's loop (linearized at rest, the
    adaptive gains at their initial values) on the ideal and the rig sensor path, no delay."""
    from lfjc.analysis.margins import analyze
    out = {}
    for v in variants:
        if v.key not in ADAPTIVE:
            continue
        out[v.key] = {}
        for sensor in ("ideal", "rig"):
            out[v.key][sensor] = margin_summary(analyze(v.cfg, "agdi", sensor, 0.0))
    return out


def margin_summary(m: dict) -> dict:
    """What the report keeps of :func:`lfjc.studies.margins.analyze`."""
    return {"stable": bool(m["stable"]), "delay_margin_samples": m["delay_margin_samples"],
            "gain_margin_up_db": m["gain_margin_up_db"], "gain_margin_down_db": m["gain_margin_down_db"],
            "modulus_margin": m["modulus_margin"], "targets_met": bool(all(m["targets"].values()))}


def risen_margins(cfg, law: str, gains: dict, alive: dict, sensor: str = "rig", delay: float = 1.0) -> dict:
    """Margins of the loop with the adaptive gains at rest and at their risen value. The
    linearization at rest sees the robust term's linear gain C / epsilon with C at rest (paper
    law: C = |u_eq| C_hat + eta with u_eq = 0 at rest, i.e. eta; Plestan law: K = K_floor); "risen"
    puts C at its peak under the 1 N cart pulse (``alive[side]["C_peak"]``): eta = C_peak (paper;
    C_hat then does not enter), K_floor = C_peak (Plestan)."""
    from lfjc.analysis.margins import analyze

    def one(c):
        return margin_summary(analyze(c, "agdi", sensor, delay, exact_delay=False))
    rest = cfg.replace("agdi", adaptation=law, **gains)
    key = "eta" if law == "paper" else "plestan_floor"
    up = {}
    for side in ("o", "i"):
        up[f"{key}_{side}"] = float(alive[side]["C_peak"])
        if law == "plestan":
            up[f"plestan_max_{side}"] = max(getattr(rest.agdi, f"plestan_max_{side}"), up[f"{key}_{side}"])
    return {"rest": one(rest), "risen": one(rest.replace("agdi", **up)), "risen_gains": up}


def targets(res: dict) -> dict:
    """The issue's targets, evaluated on the results."""
    by = {(r["variant"], r["scenario"]): r for r in res["rows"]}
    matched_names = [s["name"] for s in res["scenarios"] if s["matched"]]
    out = {}
    rej = {}
    for key in ("gdi", "gdi_int", "smc_fixed") + ADAPTIVE:
        if (key, "nominal") not in by:
            continue
        nom = by[(key, "nominal")]
        cells = {n: {"xc": by[(key, n)]["itae_xc"] / nom["itae_xc"], "xjc": by[(key, n)]["itae_xjc"] / nom["itae_xjc"]}
                 for n in matched_names}
        rej[key] = {"ratios": cells, "met": bool(all(max(c.values()) <= 1 + REJECTION_TOL for c in cells.values()))}
    out["rejection"] = rej
    out["chattering"] = {k: {"eta": e["eta"], "equal": e["within"], "worst_rel_diff": e["worst_rel_diff"],
                             "ratio_tv": e["ratio_tv"], "ratio_hf": e["ratio_hf"],
                             "met": bool(e["within"] and e["ratio_tv"] <= CHATTER_RATIO and e["ratio_hf"] <= CHATTER_RATIO)}
                         for k, e in res["equal_rejection"].items()}
    bnd = {}
    for key in ADAPTIVE:
        cells = [r for r in res["rows"] if r["variant"] == key]
        if not cells:
            continue
        worst = max(max(r["C_hat_o"]["at_max"], r["C_hat_i"]["at_max"]) for r in cells)
        finite = all(math.isfinite(r["C_hat_o"]["max"]) and math.isfinite(r["C_hat_i"]["max"]) for r in cells)
        bnd[key] = {"worst_at_max": worst, "worst_scenario": max(
            cells, key=lambda r: max(r["C_hat_o"]["at_max"], r["C_hat_i"]["at_max"]))["scenario"],
            "met": bool(finite and worst < AT_MAX_LIMIT)}
    out["bounded"] = bnd
    out["alive"] = {k: {"rise_i": a["i"]["rise"], "return_i_s": a["i"]["return_s"], "rise_o": a["o"]["rise"],
                        "return_o_s": a["o"]["return_s"], "met_i": a["i"]["alive"], "met_o": a["o"]["alive"],
                        "C_rise_o": a["o"]["C_rise"], "C_rise_i": a["i"]["C_rise"]}
                    for k, a in res["alive"].items()}
    return out


if __name__ == "__main__":  # the older spelling of `lfjc search alive`: the command line parses the arguments
    import os
    import sys
    os.execv(sys.executable, [sys.executable, "-m", "lfjc.cli", "search", "alive", *sys.argv[1:]])


__all__ = ["chattering", "bound_share", "run_study", "targets",
           "tune_fixed_eta", "alive_test", "load_overlay", "fmt", "VARIANT_LABELS"]
