"""Robust tuning with the margins of the loop as it runs as constraints (docs/tuning.md, section 9).

The problem, the same for every controller (IPOPT, the same iteration and wall-time budget)::

    minimize   J(y) = sum_{references r} log( mean_{samples i} [ ITAE_xjc(r, i) + w_xc ITAE_xc(r, i) ] )
    subject to |1 + L_i(e^{j w_k T_s})|   >= m       every sample i, every grid frequency w_k
               |2 + L_i(e^{j w_k T_s})|   >= m       (the loop at half gain: |1 + L/2| >= m / 2)
               y in a box around the start            the tuned parameters, in log scale

``L_i`` is the loop broken at the plant input exactly as :func:`lfjc.studies.margins.build_loop`
builds it with the rig sensor path and one sample of computation delay, around sample
``i``'s plant, with the controller built on the nominal config and linearized from the
CasADi Jacobians of its step Function *as expressions of the tuned gains*. The plant, hold,
delay and velocity filter do not depend on the gains, so their frequency responses
``P_i(w_k)`` (4 x 1, v -> measured y) are numbers computed once; the controller's response
``K(w_k) = C_k (z I - A_k)^-1 B_k + D_k`` is written in the real 2n-block form of the complex
resolvent, and ``L_i = -K P_i``.

Why these two constraints: ``|1 + L| >= 0.5`` is the modulus margin target, and it implies a
gain margin up of at least 6.02 dB (a negative-real crossing of ``L`` lies outside
``[-1.5, -0.5]``). It only gives 3.5 dB down; the second disk, ``|L + 2| >= 0.5``, removes
``[-2.5, -1.5]`` as well, so no negative-real crossing lies in ``[-2, -0.5]``: the loop gain
can be halved or doubled without a crossing of -1, i.e. 6 dB up and down (on the grid). The
delay margin (at least one further sample) is not a grid constraint: with the modulus margin
of 0.5 the phase margin is at least 29 degrees, a delay margin of at least one sample for
every crossover below 80 Hz, which the velocity filter keeps the loop far from. It is checked
afterwards, with everything else.

The final check and the back-off: a grid constraint is not a proof (between grid points,
and a constraint on |1 + L| does not count encirclements). Every trial point whose loop is
unstable in the rig loop of some sample (closed-loop eigenvalues) or in the simulated loop
(``lfjc.sim.diffsim`` stability estimate) gets the cost NaN, so IPOPT's line search backs off
from it; the start must be stable. The result is then checked with
:func:`lfjc.studies.tune.worst_margins` (``lfjc.studies.margins.margins`` on the dense grid, closed-loop
spectral radius, delay margin, gain margins up and down, modulus margin) on every sample.
If a target fails, the tuner backs off along the straight line from the start to the result
in the tuned (log) coordinates to the largest fraction that meets every target (bisection),
provided the start meets them; otherwise it reports that no point met them.

Samples: the nominal plant and ``N`` plants from the +-20 % box on K_s, m_jc, B_eq, B_eqjc
(:func:`lfjc.studies.tune.sample_plants`), each combined with the scenarios given in turn (sample
``i`` runs scenario ``i mod len(scenarios)``: its sensor, delay, friction and disturbances in
the differentiable twin, and its mismatch times the box factors as the plant). Without a
scenario the cost is simulated on the ideal path.

Tuned parameters (few, so that the budget holds): a bandwidth scale ``s`` and shape factors,
all relative to the start and optimized in ``log``:

* LQR: ``s`` and ``r``: position budget / s, velocity budget / (s r).
* GDI, AGDI: ``s``, ``d1``, ``d2``, ``wf``: c1 = c1_0 s d1, c2 = c2_0 s^2, c3 = c3_0 s d2,
  c4 = c4_0 s^2, w = w_0 wf (bandwidth of both error dynamics, their damping, the priority
  weight of the outer row). Every other gain keeps its config value.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from lfjc.derive import build_controller
from lfjc.derive.cards import CARDS
from lfjc.sim.diffsim import DiffSim
from lfjc.analysis.loop import (ControllerModel, controller_linearization, delayed_plant_matrices, frequency_response,
                                plant_sensor_series, sensor_matrices, series_loop)
from lfjc.analysis.margins import TARGET_MODULUS_MARGIN
from lfjc.model import PARAM_NAMES, param_vector
from lfjc.tuning.check import comment_safe
from lfjc.tuning.margin_search import worst_margins
from lfjc.tuning.parameterization import ACCEPTABLE_OBJ_CHANGE, ACCEPTABLE_TOL, TuneError, lqr_gain_expr, sample_plants
from lfjc.tuning.tuner import BestIterate, GuardedObjective, weighted_itae

CONTROLLERS = tuple(c.name for c in CARDS if c.robust_shape is not None)   # lfjc.derive.cards
MARGIN_SENSOR = "rig"
MARGIN_DELAY = 1.0
# The grid constraints use m = 0.5 plus this, so that the dense check of lfjc.studies.margins (7500
# frequencies, crossings refined) still finds >= 0.5 between the grid points.
GRID_MARGIN_PAD = 0.01
N_FREQ = 160
F_MIN_HZ = 0.2
SHAPES = {c.name: c.robust_shape for c in CARDS if c.robust_shape is not None}
DEFAULT_BOX = 4.0  # every factor in [1/4, 4] of its start


def frequency_grid(T_s: float, n: int = N_FREQ) -> np.ndarray:
    """Angular frequencies (rad/s) of the constraints: log-spaced from F_MIN_HZ to the Nyquist
    frequency (included), where the modulus margins of these loops lie (10-100 Hz)."""
    w_ny = math.pi / T_s
    return np.logspace(math.log10(2 * math.pi * F_MIN_HZ), math.log10(w_ny), n)


# --- the parameterization ------------------------------------------------------------------

@dataclass
class Shape:
    names: tuple          # the tuned factors, all 1 at the start
    keys: list            # (section, key) of the config values they set
    values0: np.ndarray   # config values at the start
    values: ca.Function   # factors (SX) -> config values
    p: ca.Function        # factors (SX) -> law.p


def shape_parameterization(cfg, law) -> Shape:
    f = ca.SX.sym("f", len(SHAPES[law.name]))
    if law.name == "lqr":
        if not cfg.lqr.discrete:
            raise TuneError("[lqr].discrete = false: the tuner differentiates the discrete Riccati equation")
        pb0, vb0 = cfg.lqr.position_budget, cfg.lqr.velocity_budget
        vals = ca.vertcat(pb0 / f[0], vb0 / (f[0] * f[1]))
        keys = [("lqr", "position_budget"), ("lqr", "velocity_budget")]
        p = lqr_gain_expr(cfg, vals[0], vals[1]).T
    elif law.name in ("gdi", "agdi"):
        t = cfg.two_loop
        s, d1, d2, wf = f[0], f[1], f[2], f[3]
        vals = ca.vertcat(t.c1 * s * d1, t.c2 * s * s, t.c3 * s * d2, t.c4 * s * s, t.w * wf)
        keys = [("two_loop", k) for k in ("c1", "c2", "c3", "c4", "w")]
        p = ca.SX(ca.DM(law.p))
        names = list(law.param_names)
        for j, (_, k) in enumerate(keys):
            p[names.index(k)] = vals[j]
    else:
        raise TuneError(f"{law.name}: the robust tuner takes {', '.join(CONTROLLERS)}")
    values0 = np.array([getattr(getattr(cfg, sec), k) for sec, k in keys], float)
    return Shape(SHAPES[law.name], keys, values0, ca.Function("shape_values", [f], [vals]),
                 ca.Function("shape_p", [f], [p]))


def config_of(cfg, shape: Shape, factors) -> object:
    vals = np.array(shape.values(np.asarray(factors, float))).ravel()
    out = cfg
    for (sec, k), v in zip(shape.keys, vals):
        out = out.replace(sec, **{k: float(v)})
    return out


# --- the loop's frequency response as an expression of the gains ----------------------------

def controller_functions(law, p_ref=None):
    """``ctrl_lin: p -> (A_k, B_k, C_k, D_k)``, the controller linearized at rest as CasADi
    expressions of its gains, on the states :func:`lfjc.studies.margins.controller_linearization`
    keeps at ``p_ref`` (default ``law.p``)."""
    kept = controller_linearization(law, p_ref).kept
    p = ca.SX.sym("p", law.n_p)
    y = ca.SX.sym("y", 4)
    z = ca.SX.sym("z", law.nz)
    u, zn, _ = law.step(y, ca.DM.zeros(5), z, p)
    z0 = law.init(ca.DM.zeros(4), ca.DM.zeros(5), p)
    J = [ca.jacobian(zn, z), ca.jacobian(zn, y), ca.jacobian(u, z), ca.jacobian(u, y)]
    J = [ca.substitute(M, ca.vertcat(y, z), ca.vertcat(ca.DM.zeros(4), z0)) for M in J]
    A, B, C, D = J
    A, B, C = A[kept, kept], B[kept, :], C[:, kept]
    return ca.Function("ctrl_lin", [p], [ca.densify(A), ca.densify(B), ca.densify(C), ca.densify(D)]), kept


def plant_sensor_matrices(cfg_plant, cfg_ctrl, sensor: str = MARGIN_SENSOR, delay: float = MARGIN_DELAY):
    """``(A, B, Cy)`` of ``v -> delay -> plant (ZOH) -> sensor -> y`` for the plant of
    ``cfg_plant`` and the sensor path of ``cfg_ctrl`` (as :func:`lfjc.studies.margins.build_loop`)."""
    return plant_sensor_series(delayed_plant_matrices(cfg_plant, delay), sensor_matrices(cfg_ctrl, sensor))


def plant_response(A, B, Cy, w, T_s) -> np.ndarray:
    """``P(e^{j w T_s})`` (len(w) x 4), complex."""
    return frequency_response(A, B, Cy, w, T_s)[:, :, 0]


def loop_response_expr(ctrl_lin, p, P: np.ndarray, w, T_s):
    """``(Re L, Im L)`` at ``w`` (column vectors) for one plant response ``P`` (len(w) x 4), as
    expressions of the gains ``p``: ``L = -K P`` with the controller's response
    ``K = C (zI - A)^-1 B + D`` solved in the real block form ``[[cI - A, -sI], [sI, cI - A]]``."""
    A, B, C, D = ctrl_lin(p)
    nk = A.shape[0]
    re, im = [], []
    for k, wk in enumerate(w):
        c, s = math.cos(wk * T_s), math.sin(wk * T_s)
        if nk:
            I = ca.DM.eye(nk)
            M = ca.vertcat(ca.horzcat(c * I - A, -s * I), ca.horzcat(s * I, c * I - A))
            X = ca.solve(M, ca.vertcat(B, ca.DM.zeros(nk, 4)))
            Kr, Ki = C @ X[:nk, :] + D, C @ X[nk:, :]
        else:
            Kr, Ki = D, ca.DM.zeros(1, 4)
        Pr, Pi = ca.DM(P[k].real.reshape(4, 1)), ca.DM(P[k].imag.reshape(4, 1))
        re.append(-(Kr @ Pr - Ki @ Pi))
        im.append(-(Kr @ Pi + Ki @ Pr))
    return ca.vertcat(*re), ca.vertcat(*im)


def modulus_function(cfg, law, plant_cfgs, w=None, p_ref=None):
    """``lfjc_robust_margins: p -> (|1 + L|, |2 + L|)``, each ``len(w) x len(plant_cfgs)``: the
    loop of :func:`lfjc.studies.margins.build_loop` (rig sensing, one sample of delay) around each plant
    config, controller ``law`` (built on ``cfg``) with gains ``p``."""
    T_s = cfg.sampling.T_s
    w = frequency_grid(T_s) if w is None else np.asarray(w, float)
    ctrl_lin, _ = controller_functions(law, p_ref)
    p = ca.SX.sym("p", law.n_p)
    m1, m2 = [], []
    for pc in plant_cfgs:
        P = plant_response(*plant_sensor_matrices(pc, cfg), w, T_s)
        re, im = loop_response_expr(ctrl_lin, p, P, w, T_s)
        m1.append(ca.sqrt((1 + re) ** 2 + im ** 2))
        m2.append(ca.sqrt((2 + re) ** 2 + im ** 2))
    return ca.Function("lfjc_robust_margins", [p], [ca.horzcat(*m1), ca.horzcat(*m2)], ["p"], ["mod1", "mod2"])


class RigLoopStability:
    """Closed-loop spectral radius of the rig loop (one sample of delay) around every plant,
    numerically (eigenvalues), for controller gains ``p``."""

    def __init__(self, cfg, law, plant_cfgs, p_ref=None):
        self.ctrl_lin, self.kept = controller_functions(law, p_ref)
        self.plants = [delayed_plant_matrices(pc, MARGIN_DELAY) for pc in plant_cfgs]
        self.sens = sensor_matrices(cfg, MARGIN_SENSOR)

    def radii(self, p) -> np.ndarray:
        A, B, C, D = (np.array(M) for M in self.ctrl_lin(np.asarray(p, float)))
        cm = ControllerModel(A, B, C, D, self.kept, [], np.zeros(0))
        out = []
        for pl in self.plants:
            Al, Bl, Cl = series_loop(pl, self.sens, cm)
            out.append(float(np.max(np.abs(np.linalg.eigvals(Al - Bl @ Cl)))))
        return np.array(out)


# --- samples -----------------------------------------------------------------------------------

def samples(cfg, n: int, seed: int = 0, scenarios=()):
    """``[(plant_config, theta[13], scenario or None)]``: the nominal plant and ``n`` plants of
    the +-20 % box; sample ``i`` takes scenario ``i mod len(scenarios)``, whose mismatch
    factors multiply the plant."""
    th = np.column_stack([param_vector(cfg), sample_plants(cfg, n, seed)]) if n else param_vector(cfg)[:, None]
    def with_plant(theta):
        return cfg.replace("plant", **{name: float(theta[j]) for j, name in enumerate(PARAM_NAMES)})
    out = []
    for i in range(th.shape[1]):
        sc = scenarios[i % len(scenarios)] if scenarios else None
        theta = th[:, i].copy() if sc is None else sc.plant_theta(with_plant(th[:, i]))[:len(PARAM_NAMES)]
        out.append((with_plant(theta), theta, sc))
    return out


# --- the tuner ---------------------------------------------------------------------------------

@dataclass
class RobustResult:
    controller: str
    names: tuple
    keys: list
    factors: np.ndarray
    values0: np.ndarray
    values: np.ndarray
    cost0: float
    cost: float
    status: str
    success: bool
    iterations: int
    wall_s: float
    metrics0: dict
    metrics: dict
    min_mod1: float        # min over samples and grid of |1 + L| at the result (the constraint)
    min_mod2: float
    worst: dict            # lfjc.studies.tune.worst_margins of the result over the samples
    worst0: dict           # ... of the start
    backoff: float         # 1 = IPOPT's result kept; t < 1: start + t (result - start)
    n_samples: int
    rejected: int
    settings: dict
    config: object = None
    config_text: str = ""
    evaluations: dict = field(default_factory=dict)


def robust_tune(cfg, controller: str, n: int = 8, seed: int = 0, scenarios=(), reference: str = "both",
                w_xc: float = 1.0, max_iter: int = 40, max_wall_s: float = 110.0, duration: float | None = None,
                modulus: float = TARGET_MODULUS_MARGIN, box: float = DEFAULT_BOX, backend: str | None = None,
                n_freq: int = N_FREQ, progress=None, verbose: bool = False,
                command: str | None = None) -> RobustResult:
    """Tune ``controller`` from ``cfg`` (the start) over the nominal plant and ``n`` sampled
    plants (combined with ``scenarios``, :class:`lfjc.sim.scenario.Scenario`), with the margin
    constraints of the module docstring; IPOPT with at most ``max_iter`` iterations and
    ``max_wall_s`` seconds. Returns the result with its config (``config_text``), whose header
    records ``command`` (default: the equivalent ``lfjc tune`` command)."""
    if controller not in CONTROLLERS:
        raise TuneError(f"the robust tuner takes --controller {', '.join(CONTROLLERS)}, got {controller!r}")
    if reference not in ("square", "sine", "both"):
        raise TuneError(f"reference must be square, sine or both, got {reference!r}")
    if n < 1:
        raise TuneError(f"--robust must be >= 1 with --margin-constraints, got {n}")
    if max_iter < 1:
        raise TuneError(f"--max-iter must be >= 1, got {max_iter}")
    if not (max_wall_s > 0 and math.isfinite(max_wall_s)):
        raise TuneError(f"--max-wall must be a finite number of seconds > 0, got {max_wall_s!r}")
    if not (0 < modulus < 1):
        raise TuneError(f"modulus margin target must be in (0, 1), got {modulus!r}")
    if duration is not None and duration * cfg.sampling.sample_rate < 2:
        raise TuneError(f"--duration {duration:g} s is shorter than two samples")
    t_start = time.perf_counter()
    law = build_controller(controller, cfg)
    shape = shape_parameterization(cfg, law)
    smp = samples(cfg, n, seed, tuple(scenarios))
    pcs = [s[0] for s in smp]
    refs = ("square", "sine") if reference == "both" else (reference,)

    # the simulated loops: one DiffSim per scenario (ideal path without one)
    groups = {}
    for i, (_, theta, sc) in enumerate(smp):
        groups.setdefault(id(sc) if sc is not None else None, (sc, []))[1].append(i)
    sims = []
    for sc, idx in groups.values():
        ds = DiffSim(cfg, law, duration, backend, "twin" if sc is not None else "ideal", sc)
        TH = np.column_stack([smp[i][1] for i in idx])
        sims.append((ds, idx, TH))
    T_h = sims[0][0].duration
    rho_max = math.exp(-cfg.sampling.T_s / T_h)

    ny = len(shape.names)
    y = ca.MX.sym("y", ny)
    f_of_y = ca.exp(y)
    ys = ca.SX.sym("y", ny)
    p_sx = shape.p(ca.exp(ys))
    p_of_y = ca.Function("p_of_y", [ys], [p_sx])
    p = p_of_y(y)
    cost = 0
    n_all = len(smp)
    rms = []
    for r in refs:
        total = 0
        for ds, idx, TH in sims:
            perf = ds.perf if len(idx) == 1 else ds.perf.map(len(idx), "thread", min(2, os.cpu_count() or 1))
            out = perf(p, ca.DM(TH), ca.DM(ds.refs(r)))
            total = total + ca.sum2(weighted_itae(out, w_xc))
        cost = cost + ca.log(total / n_all)
    rho_sim = ca.vertcat(*[ds.rho(p, ca.DM(TH[:, k])) for ds, idx, TH in sims for k in range(len(idx))])

    mod = modulus_function(cfg, law, pcs, frequency_grid(cfg.sampling.T_s, n_freq))
    mod1, mod2 = mod(p_sx)
    m_grid = modulus + GRID_MARGIN_PAD
    g_sx = ca.vertcat(ca.vec(mod1), ca.vec(mod2))
    g_fun = ca.Function("robust_g", [ys], [g_sx])
    G = g_fun(y)
    g_lo = np.full(g_sx.shape[0], m_grid)
    stab = RigLoopStability(cfg, law, pcs)
    p_fun = ca.Function("p_fun", [y], [p])

    class Objective(GuardedObjective):
        def eval(self, arg):
            val = GuardedObjective.eval(self, arg)
            if math.isfinite(val[0]) and not np.all(stab.radii(np.array(p_fun(arg[0])).ravel()) < 1.0):
                self.rejected += 1
                return [float("nan")]
            return val

    objective = Objective(ca.Function("robust_cost", [y], [cost, ca.mmax(rho_sim)]),
                          ca.Function("robust_grad", [y], [ca.gradient(cost, y)]), ny, rho_max)
    y0 = np.zeros(ny)
    c0, r_sim0 = (float(v) for v in objective.cost_rho(y0))
    p0 = np.array(p_fun(y0)).ravel()
    r_rig0 = stab.radii(p0)
    if not (r_sim0 <= rho_max and np.all(r_rig0 < 1.0)):
        raise TuneError(f"infeasible start: the {controller} loop is unstable on a sample (spectral radius "
                        f"{max(r_sim0, float(np.max(r_rig0))):.6g}); the robust tuner starts from a stable point")
    if not math.isfinite(c0):
        raise TuneError(f"infeasible start: the {controller} closed loop gives a non-finite ITAE")
    g0 = np.array(g_fun(y0)).ravel()

    opts = {"ipopt": {"hessian_approximation": "limited-memory", "max_iter": max_iter,
                      "max_wall_time": float(max_wall_s), "tol": 1e-6, "acceptable_tol": ACCEPTABLE_TOL,
                      "acceptable_iter": 5, "acceptable_obj_change_tol": ACCEPTABLE_OBJ_CHANGE,
                      "print_level": 5 if verbose else 0, "sb": "yes"},
            "print_time": verbose, "show_eval_warnings": False}
    tol = 1e-9
    best = BestIterate(ny, g_lo.size, lambda g: bool(np.all(g >= g_lo - tol)), y0,
                       c0 if np.all(g0 >= g_lo) else math.inf, name="lfjc_robust_best")
    best.progress = progress
    opts["iteration_callback"] = best
    lb = -math.log(box) * np.ones(ny)
    solver = ca.nlpsol("lfjc_robust_tune", "ipopt", {"x": y, "f": objective(y), "g": G}, opts)
    t_nlp = time.perf_counter()
    sol = solver(x0=y0, lbx=lb, ubx=-lb, lbg=g_lo, ubg=np.inf)
    nlp_s = time.perf_counter() - t_nlp
    stats = solver.stats()
    y_sol = np.clip(np.array(sol["x"]).ravel(), lb, -lb)
    f_sol = float(objective.cost_rho(y_sol)[0]) if np.all(stab.radii(np.array(p_fun(y_sol)).ravel()) < 1) \
        else math.inf
    best.offer(y_sol, f_sol, np.array(g_fun(y_sol)).ravel())
    y_opt = best.y

    # final check with lfjc.studies.margins on every sample, back-off along start -> result if needed
    def check(yy):
        c = config_of(cfg, shape, np.exp(yy))
        return worst_margins(c, controller, [config_of(pc, shape, np.exp(yy)) for pc in pcs])

    worst0 = check(y0)
    worst = check(y_opt)
    t_back = 1.0
    if not worst["met"] and worst0["met"]:
        lo, hi = 0.0, 1.0
        w_lo = worst0
        while hi - lo > 1e-3:
            mid = 0.5 * (lo + hi)
            wm = check(mid * y_opt)
            if wm["met"]:
                lo, w_lo = mid, wm
            else:
                hi = mid
        t_back, worst = lo, w_lo
        y_opt = lo * y_opt
    if not worst["met"]:
        raise TuneError(f"infeasible: neither the start nor the tuned {controller} gains meet the margin targets "
                        f"on all {len(pcs)} samples (worst modulus margin {worst['modulus_margin']:.4f} at the "
                        f"result, {worst0['modulus_margin']:.4f} at the start)")
    c1 = float(objective.cost_rho(y_opt)[0])
    G1 = np.array(g_fun(y_opt)).ravel().reshape(2, -1)

    factors = np.exp(y_opt)
    tuned = config_of(cfg, shape, factors)
    p1 = np.array(p_fun(y_opt)).ravel()
    if not np.allclose(build_controller(controller, tuned).p, p1, rtol=1e-7, atol=1e-12):
        raise RuntimeError("tuned config does not reproduce the tuned gains")

    def metrics(yy):
        pp = np.array(p_fun(yy)).ravel()
        out = {}
        for r in ("square", "sine"):
            vals = []
            for ds, idx, TH in sims:
                for k in range(len(idx)):
                    vals.append(ds.evaluate(r, pp, TH[:, k]))
            out[r] = {k: float(np.mean([v[k] for v in vals])) for k in ("itae_xc", "itae_xjc", "rms_u", "peak_u")}
        return out

    status = stats.get("return_status", "?")
    res = RobustResult(
        controller=controller, names=shape.names, keys=[f"{a}.{b}" for a, b in shape.keys], factors=factors,
        values0=shape.values0, values=np.array(shape.values(factors)).ravel(), cost0=c0, cost=c1,
        status=status, success=bool(stats.get("success", False)), iterations=int(stats.get("iter_count", -1)),
        wall_s=time.perf_counter() - t_start, metrics0=metrics(y0), metrics=metrics(y_opt),
        min_mod1=float(G1[0].min()), min_mod2=float(G1[1].min()), worst=worst, worst0=worst0,
        backoff=t_back, n_samples=n_all, rejected=objective.rejected,
        settings={"robust": n, "seed": seed, "scenarios": [s.name for s in scenarios],
                  "scenario_files": [s.path for s in scenarios], "reference": reference,
                  "w_xc": w_xc, "max_iter": max_iter, "max_wall_s": max_wall_s, "duration_s": T_h,
                  "modulus": modulus, "grid_modulus": m_grid, "n_freq": n_freq, "box": box,
                  "margin_loop": {"sensor": MARGIN_SENSOR, "delay": MARGIN_DELAY}, "nlp_wall_s": nlp_s,
                  "backend": sims[0][0].backend},
        config=tuned, evaluations={"cost": objective.n_eval, "gradient": objective.n_grad})
    res.config_text = _header(res, command) + tuned.to_toml()
    return res


def _header(r: RobustResult, command: str | None = None) -> str:
    s = r.settings
    scen = "".join(f" --scenario {f}" for f in s["scenario_files"])
    w = r.worst
    fmt = lambda v: "n/a" if v is None else ("inf" if v == math.inf else f"{v:.4g}")  # noqa: E731
    if command is None:  # called from Python: the equivalent command
        command = (f"lfjc tune --controller {r.controller} --margin-constraints --robust {s['robust']} "
                   f"--seed {s['seed']}{scen} --reference {s['reference']} --max-iter {s['max_iter']} "
                   f"--max-wall {s['max_wall_s']:g} --duration {s['duration_s']:g}")
    lines = [
        f"# Tuned by `{comment_safe(command)}` (docs/tuning.md, section 9)",
        f"# cost J = sum_r log(mean over {r.n_samples} samples of ITAE_xjc + {s['w_xc']:g} ITAE_xc):"
        f" {r.cost0:.6g} -> {r.cost:.6g}; IPOPT: {r.status}, {r.iterations} iterations; back-off {r.backoff:.3g}",
        "# factors: " + ", ".join(f"{n} {v:.6g}" for n, v in zip(r.names, r.factors)),
        "# tuned: " + ", ".join(f"{k} {a:.6g} -> {b:.6g}" for k, a, b in zip(r.keys, r.values0, r.values)),
        f"# worst of {r.n_samples} samples, rig loop with 1 sample of delay: rho {w['spectral_radius']:.5f}, "
        f"DM {fmt(w['delay_margin_samples'])} samples, GM up {fmt(w['gain_margin_up_db'])} dB, "
        f"GM down {fmt(w['gain_margin_down_db'])} dB, modulus margin {w['modulus_margin']:.4f}; "
        f"targets {'met' if w['met'] else 'NOT met'}",
        "",
    ]
    return "\n".join(lines) + "\n"
