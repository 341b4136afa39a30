"""Automatic tuning through the differentiable closed loop, the same problem for every law.

The problem (single shooting: the decision variables are the tuning parameters only; the
whole closed loop is simulated inside the cost, and IPOPT gets exact gradients by reverse-mode
AD through the compiled simulation, :mod:`lfjc.sim.diffsim`)::

    minimize   J(v) = sum_{scenarios s} log( mean_{plants i} [ ITAE_xjc(s, i) + w_xc ITAE_xc(s, i) ] )
    subject to lo_j <= v_j <= hi_j                          every tuned parameter
               rho(v, theta_i) <= exp(-T_s / T)             every plant i: the loop linearized
                                                            at rest is stable, every mode
                                                            decays faster than the horizon T
               mean_i rms_u(s, i) <= rms_limit              optional (--rms-limit), equal effort
               |u| <= voltage_limit                         by construction (see below)

* ``log`` makes the sum over scenarios scale-free (the square wave's ITAE is 15-40x the
  sine's): each scenario's relative improvement counts the same, and no controller's ITAE
  is used as a normalizer. For one scenario the minimizer is that of the plain weighted ITAE.
* The voltage limit: the simulated loop clamps the applied voltage at ``voltage_limit``
  exactly as the firmware does, so every candidate satisfies ``|u| <= voltage_limit`` and
  the cost already pays for saturating. It is not an NLP constraint on the *commanded*
  voltage because that is infeasible for every controller on the square wave (a
  proportional law asks for ``K * 0.04 m`` at each jump: 244 V for the default LQR).
  ``peak_u`` and ``rms_u`` are reported; ``--rms-limit`` adds an effort constraint.
* Stability is a domain constraint: the cost is NaN where ``rho > rho_max`` (see
  :class:`GuardedObjective`), so IPOPT's line search never accepts an unstable point.
* Plants: the nominal config plant, or with ``--robust N`` N plants drawn uniformly from
  the box ``[1 - 0.2, 1 + 0.2] x nominal`` on ``K_s, m_jc, B_eq, B_eqjc`` (seeded); the
  cost is the mean over them, and the stability constraint holds for each.

Tuning parameters (the same rule for every controller, each mapped to one config key):

* GDI / AGDI: every gain of ``law.p`` (``law.param_names`` are the keys of ``[two_loop]``
  and ``[agdi]``) whose default is non-zero, bounded ``[v0 / F, v0 F]`` (``F`` =
  ``--bound-factor``, default 10) and optimized in ``log(v / v0)``. Gains whose default is
  0 are held unless given explicit bounds (``--bound NAME=LO:HI``, optimized linearly).
  Gains a config rule derives (``[two_loop] damping = "critical"``: c2, c4) follow their
  source gain inside the graph and are not tuned.
* LQR: the Bryson budgets ``position_budget`` and ``velocity_budget`` of ``[lqr]``, with
  ``K`` from the discrete Riccati equation *inside* the differentiated graph (structure-
  preserving doubling, 30 iterations, checked against scipy). ``voltage_budget`` is held:
  scaling all three budgets by one factor leaves K unchanged. Tuning the weights, not K,
  keeps the result an LQR that the config can express; with only two shape parameters it
  is a smaller search space than the two-loop laws get, which the docs report.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lfjc.core.config import derived_keys
from lfjc.core.ipopt import IterationCallback
from lfjc.derive import LABELS, ControllerLaw, build_controller
from lfjc.sim.diffsim import PATHS, DiffSim, spectral_radius
from lfjc.model import PARAM_NAMES, linearize, param_vector
from lfjc.sim.twin import MISMATCH_PARAMS, UNCERTAINTY

SCENARIOS = ("square", "sine", "both")
UNCERTAIN_PARAMS = MISMATCH_PARAMS  # the box of lfjc.sim.twin, shared with the Monte Carlo study
LQR_TUNED = ("position_budget", "velocity_budget")
SDA_ITERATIONS = 30
# IPOPT stopping: converged (tol) or "acceptable": 5 iterations in a row with the relative
# cost change below ACCEPTABLE_OBJ_CHANGE and the scaled KKT error below ACCEPTABLE_TOL.
ACCEPTABLE_TOL = 1.0
ACCEPTABLE_OBJ_CHANGE = 1e-6


class TuneError(ValueError):
    """The tuning problem cannot be set up (bad bounds, infeasible start); one line."""


def sample_plants(cfg, n: int, seed: int = 0) -> np.ndarray:
    """``n`` plants as columns (13 x n): the four uncertain parameters uniform in
    ``nominal x [1 - UNCERTAINTY, 1 + UNCERTAINTY]``, the rest nominal."""
    theta0 = param_vector(cfg)
    rng = np.random.default_rng(seed)
    th = np.tile(theta0[:, None], (1, n))
    for name in UNCERTAIN_PARAMS:
        i = PARAM_NAMES.index(name)
        th[i] *= 1 + UNCERTAINTY * rng.uniform(-1, 1, n)
    return th


# --- parameterizations: tuning variables v (config keys) -> law gains p -------------------

@dataclass
class Parameterization:
    """What is tuned: ``keys[j] = (section, key)`` with start ``v0[j]`` and bounds, and
    ``p_of_v: v -> p`` (an SX Function, differentiable) giving the law's gains."""

    keys: list
    v0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    log_scaled: np.ndarray  # bool per variable: optimized in log(v / v0), else linearly
    p_of_v: ca.Function
    held: list


def _section_of(cfg, name: str) -> str:
    hits = [s for s, sec in cfg.sections.items()
            if name in {f.name for f in dataclasses.fields(sec)} and s not in ("plant",)]
    if len(hits) != 1:
        raise TuneError(f"gain {name!r} of the law has {'no' if not hits else 'an ambiguous'} "
                        f"config key; cannot write it to the tuned config")
    return hits[0]


def _bounds(names, v0, factor, explicit):
    lo, hi, logs, held = [], [], [], []
    free = []
    for j, (n, v) in enumerate(zip(names, v0)):
        if n in explicit:
            a, b = explicit[n]
            if not (a < b):
                raise TuneError(f"--bound {n}: lower bound {a:g} must be below upper bound {b:g}")
            if not (a <= v <= b):
                raise TuneError(f"infeasible start: {n} = {v:g} is outside its bounds [{a:g}, {b:g}]")
            lo.append(a), hi.append(b), logs.append(False), free.append(j)
        elif v != 0:
            a, b = sorted((v / factor, v * factor))
            lo.append(a), hi.append(b), logs.append(True), free.append(j)
        else:
            held.append(n)
    return free, np.array(lo), np.array(hi), np.array(logs, bool), held


def _derived_gains(cfg, names, keys_all, explicit) -> dict:
    """{index of a derived gain: (index of its source gain, rule)} of the config's derivation
    rules (``[two_loop] damping = "critical"``: c2 from c1, c4 from c3): those gains are not
    tuned but follow their source, so the tuned config keeps its rule."""
    out = {}
    for j, (sec, key) in enumerate(keys_all):
        section = getattr(cfg, sec)
        rules = derived_keys(section)
        if key in rules:
            src, rule = rules[key]
            if key in explicit:
                raise TuneError(f"--bound {key}: [{sec}].{key} is computed from {src} "
                                f'({section.DERIVED_BY} = "{getattr(section, section.DERIVED_BY)}"); '
                                f"bound {src}, or tune a config with the rule off")
            out[j] = (names.index(src), rule)
    return out


def two_loop_parameterization(cfg, law: ControllerLaw, factor: float, explicit: dict) -> Parameterization:
    names = list(law.param_names)
    keys_all = [(_section_of(cfg, n), n) for n in names]
    derived = _derived_gains(cfg, names, keys_all, explicit)
    tunable = [j for j in range(len(names)) if j not in derived]
    sub, lo, hi, logs, held = _bounds([names[j] for j in tunable], law.p[tunable], factor, explicit)
    free = [tunable[k] for k in sub]
    v = ca.SX.sym("v", len(free))
    p = ca.SX(ca.DM(law.p))
    for k, j in enumerate(free):
        p[j] = v[k]
    for j, (src, rule) in derived.items():
        p[j] = rule(p[src])
    return Parameterization([keys_all[j] for j in free], law.p[free].copy(), lo, hi, logs,
                            ca.Function("p_of_v", [v], [p]), held)


def lqr_gain_expr(cfg, position_budget, velocity_budget):
    """K (1 x 4, 1 x 5 with ``[lqr].design = "delay"``) of the discrete LQR with Bryson weights as a CasADi expression of the two
    budgets (structure-preserving doubling for the DARE; the plant model is the config's)."""
    A, B = linearize(cfg)
    from lfjc.derive.lqr import delay_augmented, zoh
    Ad, Bd = zoh(A, B, cfg.sampling.T_s)
    pb, vb = position_budget, velocity_budget
    q = [1 / pb**2, 1 / pb**2, 1 / vb**2, 1 / vb**2]
    if cfg.lqr.design == "delay":  # [x; u_prev], derive/lqr.py
        Ad, Bd = delay_augmented(Ad, Bd)
        q.append(0)
    Ad, Bd = ca.DM(Ad), ca.DM(Bd)
    n = Ad.shape[0]
    Q = ca.diag(ca.vertcat(*q))
    R = 1.0 / cfg.lqr.voltage_budget**2
    Ak, G, H, eye = Ad, Bd @ Bd.T / R, Q, ca.DM.eye(n)
    for _ in range(SDA_ITERATIONS):
        W = ca.solve(eye + G @ H, eye)
        Ak, G, H = Ak @ W @ Ak, G + Ak @ W @ G @ Ak.T, H + Ak.T @ H @ W @ Ak
    return ca.solve(R + Bd.T @ H @ Bd, Bd.T @ H @ Ad)


def lqr_parameterization(cfg, law: ControllerLaw, factor: float, explicit: dict) -> Parameterization:
    if not cfg.lqr.discrete:
        raise TuneError("[lqr].discrete = false: the tuner differentiates the discrete Riccati "
                        "equation; set discrete = true")
    unknown = set(explicit) - set(LQR_TUNED)
    if unknown:
        raise TuneError(f"--bound {sorted(unknown)[0]}: lqr tunes only {', '.join(LQR_TUNED)}")
    v0 = np.array([cfg.lqr.position_budget, cfg.lqr.velocity_budget])
    free, lo, hi, logs, held = _bounds(list(LQR_TUNED), v0, factor, explicit)
    v = ca.SX.sym("v", 2)
    K = lqr_gain_expr(cfg, v[0], v[1])
    return Parameterization([("lqr", n) for n in LQR_TUNED], v0, lo, hi, logs,
                            ca.Function("p_of_v", [v], [K.T]), held)


def lqr_gain_parameterization(cfg, law: ControllerLaw, factor: float) -> Parameterization:
    """The four entries of K directly, each in ``[K0 / F, K0 F]`` (sign kept): a check that
    tuning the Bryson budgets does not handicap the LQR. K has no config key, so a result
    of this parameterization cannot be written as a config."""
    names = list(law.param_names)
    free, lo, hi, logs, held = _bounds(names, law.p, factor, {})
    v = ca.SX.sym("v", len(names))
    return Parameterization([("lqr.K", n) for n in names], law.p.copy(), lo, hi, logs,
                            ca.Function("p_of_v", [v], [v]), held)


def parameterization(cfg, law, factor=10.0, explicit=None, lqr_parameters="budgets") -> Parameterization:
    explicit = explicit or {}
    from lfjc.derive.cards import card
    tuner = card(law.name).tuner
    if tuner == "lqr" and lqr_parameters == "gains":
        return lqr_gain_parameterization(cfg, law, factor)
    if tuner == "lqr":
        return lqr_parameterization(cfg, law, factor, explicit)
    if tuner != "two_loop":
        raise TuneError(f"{law.name}: no tuning parameterization (its gains follow from the [lqr] budgets "
                        f"and [{law.name}]); tune lqr's budgets instead")
    unknown = set(explicit) - set(law.param_names)
    if unknown:
        raise TuneError(f"--bound {sorted(unknown)[0]}: {law.name} has no gain of that name")
    return two_loop_parameterization(cfg, law, factor, explicit)


# --- the tuner ---------------------------------------------------------------------------

@dataclass
class TuneResult:
    controller: str
    keys: list
    v0: np.ndarray
    v: np.ndarray
    p0: np.ndarray
    p: np.ndarray
    cost0: float
    cost: float
    status: str
    success: bool
    iterations: int
    wall_s: float
    metrics0: dict
    metrics: dict
    rho0: float
    rho: float
    rho_max: float
    held: list
    settings: dict
    rejected: int = 0
    evaluations: dict = dataclasses.field(default_factory=dict)
    config_text: str = ""


class GuardedObjective(ca.Callback):
    """The cost as a CasADi Callback: value from the compiled forward simulation, gradient
    from the compiled reverse-mode derivative (exact).

    The value is ``NaN`` (an evaluation error for IPOPT, whose line search then backs off)
    where the linearized loop of some plant has ``rho > rho_max``, so the stability
    constraint holds at every iterate and trial point, not only at the solution. Keeping it
    out of the NLP's constraint functions leaves only simple bounds (and the optional RMS
    constraint), so every accepted step decreases the cost (Armijo); with a general
    constraint whose violation sits at round-off level, IPOPT's filter accepted large cost
    increases on this piecewise-smooth cost.
    """

    def __init__(self, cost_rho: ca.Function, grad: ca.Function, ny: int, rho_max: float):
        ca.Callback.__init__(self)
        self.cost_rho, self.grad, self.ny, self.rho_max = cost_rho, grad, ny, rho_max
        self.rejected = 0
        self.n_eval = self.n_grad = 0
        self.max_abs_grad = 0.0
        self._jac = None
        self.construct("lfjc_tune_cost", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.ny)

    def get_sparsity_out(self, i):
        return ca.Sparsity.scalar()

    def eval(self, arg):
        self.n_eval += 1
        f, rho = self.cost_rho(arg[0])
        f = float(f)
        if not (float(rho) <= self.rho_max and math.isfinite(f)):
            self.rejected += 1
            f = float("nan")
        return [f]

    def gradient(self, y):
        self.n_grad += 1
        g = np.array(self.grad(y)).ravel()
        if np.all(np.isfinite(g)):
            self.max_abs_grad = max(self.max_abs_grad, float(np.max(np.abs(g))))
        return g

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _ObjectiveGradient(self, name, opts)
        return self._jac


class _ObjectiveGradient(ca.Callback):
    def __init__(self, obj: "GuardedObjective", name, opts):
        ca.Callback.__init__(self)
        self.obj = obj
        self.construct(name, opts)

    def get_n_in(self):
        return 2  # y, and the nominal output f

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.obj.ny) if i == 0 else ca.Sparsity.scalar()

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.obj.ny)

    def eval(self, arg):
        return [ca.DM(self.obj.gradient(arg[0])).T]


class BestIterate(IterationCallback):
    """IPOPT iteration callback keeping the lowest-cost iterate whose constraints hold
    (``feasible(g)``); it starts from ``y0`` with cost ``f0`` (``inf`` when the start is not
    feasible). Used by :func:`tune` and :func:`lfjc.studies.robust_tune.robust_tune`."""

    def __init__(self, nx, ng, feasible, y0, f0, name="lfjc_tune_best"):
        self.feasible = feasible
        self.y, self.f = np.array(y0, float), float(f0)
        self.progress = None  # progress(k, cost, best_cost) after every IPOPT iteration
        IterationCallback.__init__(self, nx, ng, name)

    def offer(self, y, f, g):
        if math.isfinite(f) and f < self.f and self.feasible(g):
            self.y, self.f = np.array(y, float), f

    def iteration(self, d):
        self.offer(np.array(d["x"]).ravel(), float(d["f"]), np.array(d["g"]).ravel())
        if self.progress is not None:
            self.progress(self.k, float(d["f"]), self.f)


def weighted_itae(out, w_xc):
    """The tuners' cost of one run from its ``(ITAE_xc, ITAE_xjc)``: ITAE_xjc + w_xc ITAE_xc."""
    return out[1] + w_xc * out[0]


def tune(cfg, controller: str, scenario: str = "both", robust: int = 0, seed: int = 0,
         w_xc: float = 1.0, bound_factor: float = 10.0, bounds: dict | None = None,
         rms_limit: float | None = None, max_iter: int = 100, duration: float | None = None,
         verbose: bool = False, backend: str | None = None,
         lqr_parameters: str = "budgets", path: str = "ideal", sim_cfg=None,
         plant_scenario=None, progress=None, command: str | None = None) -> TuneResult:
    """Tune one controller (see the module docstring for the problem); returns the result
    with the complete tuned config as TOML in ``config_text``.

    ``sim_cfg`` (default ``cfg``) is the config the simulated loop is built from, e.g. ``cfg``
    with a ``[twin]`` overlay for ``path="twin"``; the tuned config is ``cfg`` with the tuned
    keys changed, so the overlay does not leak into it. ``plant_scenario`` (``path="twin"``):
    a :class:`lfjc.sim.scenario.Scenario` the differentiable twin runs instead of ``[twin]``
    (``scenario`` names the reference signals). ``command``: the command line recorded in the
    header of ``config_text`` (default: the equivalent ``lfjc tune`` command)."""
    if scenario not in SCENARIOS:
        raise TuneError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    if robust < 0:
        raise TuneError(f"--robust must be >= 0, got {robust}")
    if max_iter < 1:
        raise TuneError(f"--max-iter must be >= 1, got {max_iter}")
    if duration is not None and duration * cfg.sampling.sample_rate < 2:
        raise TuneError(f"--duration {duration:g} s is shorter than two samples")
    if not (bound_factor > 1 and math.isfinite(bound_factor)):
        raise TuneError(f"--bound-factor must be a finite number > 1, got {bound_factor!r}")
    t_start = time.perf_counter()
    law = build_controller(controller, cfg)
    par = parameterization(cfg, law, bound_factor, bounds, lqr_parameters)
    if not par.keys:
        raise TuneError(f"{controller}: no gain to tune (all defaults are 0 and no --bound given)")
    if path not in PATHS:
        raise TuneError(f"--path must be one of {', '.join(PATHS)}, got {path!r}")
    sim_cfg = cfg if sim_cfg is None else sim_cfg
    if plant_scenario is not None and path != "twin":
        raise TuneError("a plant scenario needs --path twin")
    ds = DiffSim(sim_cfg, law, duration, backend, path, plant_scenario)
    scen = ("square", "sine") if scenario == "both" else (scenario,)
    thetas = sample_plants(cfg, robust, seed) if robust else param_vector(cfg)[:, None]
    n_plants = thetas.shape[1]
    rho_max = math.exp(-cfg.sampling.T_s / ds.duration)

    # decision variable y: log(v / v0) or (v - lo) / (hi - lo)
    ny = len(par.keys)
    y = ca.MX.sym("y", ny)
    v_parts, y_lo, y_hi, y0 = [], [], [], []
    for j in range(ny):
        if par.log_scaled[j]:
            v_parts.append(par.v0[j] * ca.exp(y[j]))
            y_lo.append(-math.log(bound_factor)), y_hi.append(math.log(bound_factor))
            y0.append(0.0)
        else:
            v_parts.append(par.lo[j] + (par.hi[j] - par.lo[j]) * y[j])
            y_lo.append(0.0), y_hi.append(1.0), y0.append((par.v0[j] - par.lo[j]) / (par.hi[j] - par.lo[j]))
    v_of_y = ca.Function("v_of_y", [y], [ca.vertcat(*v_parts)])
    v = ca.MX.sym("v", ny)  # the cost is built on v; the NLP composes it with v(y)
    p = par.p_of_v(v)

    perf_map = ds.perf if n_plants == 1 else ds.perf.map(n_plants, "thread", min(2, os.cpu_count() or 1))
    TH = ca.DM(thetas)
    cost = 0
    g, g_lo, g_hi, g_names = [], [], [], []
    for s in scen:
        out = perf_map(p, TH, ca.DM(ds.refs(s)))
        cost = cost + ca.log(ca.sum2(weighted_itae(out, w_xc)) / n_plants)
        if rms_limit is not None:
            g.append(ca.sum2(out[3]) / n_plants), g_lo.append(-ca.inf), g_hi.append(rms_limit)
            g_names.append(f"rms_u {s}")
    rho_all = ca.vertcat(*[ds.rho(p, TH[:, i]) for i in range(n_plants)])
    G = ca.vertcat(*g) if g else ca.MX(0, 1)

    fg_v = ca.Function("tune_fg", [v], [cost, G, p, ca.mmax(rho_all)])
    cost, G, _, rho_y = fg_v(v_of_y(y))
    y0 = np.array(y0)
    c0, g0, p0, r0 = (np.array(a).ravel() for a in fg_v(par.v0))
    c0 = float(c0[0])
    if not r0[0] <= rho_max:
        worst = int(np.argmax([float(ds.rho(p0, thetas[:, i])) for i in range(n_plants)]))
        raise TuneError(f"infeasible start: the linearized {controller} loop ({path} path) has spectral radius "
                        f"{r0[0]:.6g} > {rho_max:.6g}" + (f" (plant {worst})" if n_plants > 1 else ""))
    if not math.isfinite(c0):
        raise TuneError(f"infeasible start: the {controller} closed loop at the start gains "
                        "gives a non-finite ITAE")
    for name, val, hi in zip(g_names, g0, g_hi):
        if not val <= hi:
            raise TuneError(f"infeasible start: RMS voltage ({name}) is {val:.6g} V > {hi:.6g} V")

    opts = {"ipopt": {"hessian_approximation": "limited-memory", "max_iter": max_iter,
                      # The cost is piecewise smooth (|e|, the clamp), so the KKT error stalls
                      # near a kink; stop when the cost has stopped moving instead.
                      "tol": 1e-6, "acceptable_tol": ACCEPTABLE_TOL, "acceptable_iter": 5,
                      "acceptable_obj_change_tol": ACCEPTABLE_OBJ_CHANGE,
                      "print_level": 5 if verbose else 0, "sb": "yes"},
            "print_time": verbose, "show_eval_warnings": False}
    g_hi_v = np.array(g_hi)
    best = BestIterate(ny, len(g_names), lambda g: bool(np.all(g <= g_hi_v)), y0, c0)
    best.progress = progress  # progress(k, cost, best_cost) after every IPOPT iteration
    opts["iteration_callback"] = best
    objective = GuardedObjective(ca.Function("tune_cost", [y], [cost, rho_y]),
                                  ca.Function("tune_grad", [y], [ca.gradient(cost, y)]), ny, rho_max)
    solver = ca.nlpsol("lfjc_tune", "ipopt", {"x": y, "f": objective(y), "g": G}, opts)
    sol = solver(x0=y0, lbx=y_lo, ubx=y_hi, lbg=g_lo, ubg=g_hi)
    stats = solver.stats()
    best.offer(np.array(sol["x"]).ravel(), float(sol["f"]), np.array(sol["g"]).ravel())
    # The result is the best feasible iterate IPOPT visited (its last one need not be: the
    # filter line search may accept a cost increase on a piecewise-smooth cost).
    y_opt = np.clip(best.y, y_lo, y_hi)
    v_opt = np.clip(np.array(v_of_y(y_opt)).ravel(), par.lo, par.hi)  # exactly inside the bounds
    c1, g1, p1, _ = (np.array(a).ravel() for a in fg_v(v_opt))
    v_0 = par.v0.copy()

    tuned_cfg = None
    if not (controller == "lqr" and lqr_parameters == "gains"):
        tuned_cfg = cfg
        for (sec, key), val in zip(par.keys, v_opt):
            tuned_cfg = tuned_cfg.replace(sec, **{key: float(val)})
        law_tuned = build_controller(controller, tuned_cfg)
        if not np.allclose(law_tuned.p, p1, rtol=1e-7, atol=1e-12):
            raise RuntimeError("tuned config does not reproduce the tuned gains")

    def metrics(pp):
        return {s: ds.evaluate(s, pp) for s in ("square", "sine")}

    res = TuneResult(
        controller=controller, keys=[f"{a}.{b}" for a, b in par.keys], v0=v_0, v=v_opt,
        p0=np.asarray(p0), p=np.asarray(p1), cost0=c0, cost=float(c1[0]),
        status=stats.get("return_status", "?"), success=bool(stats.get("success", False)),
        iterations=int(stats.get("iter_count", -1)), wall_s=time.perf_counter() - t_start,
        metrics0=metrics(p0), metrics=metrics(p1), rejected=objective.rejected,
        evaluations={"cost": objective.n_eval, "gradient": objective.n_grad,
                     "max_abs_gradient": objective.max_abs_grad},
        rho0=spectral_radius(sim_cfg, law, p0, path=path, scenario=plant_scenario),
        rho=spectral_radius(sim_cfg, law, p1, path=path, scenario=plant_scenario),
        rho_max=rho_max,
        held=par.held,
        settings={"scenario": scenario, "robust": robust, "seed": seed, "w_xc": w_xc,
                  "bound_factor": bound_factor, "bounds": bounds or {}, "rms_limit": rms_limit,
                  "max_iter": max_iter, "duration_s": ds.duration, "backend": ds.backend,
                  "shooting": "single", "hessian": "L-BFGS", "lqr_parameters": lqr_parameters,
                  "path": path, **({"plant_scenario": plant_scenario.metadata()} if plant_scenario else {})},
    )
    res.config_text = "" if tuned_cfg is None else _tuned_header(res, command) + tuned_cfg.to_toml()
    return res


def _tuned_header(r: TuneResult, command: str | None = None) -> str:
    s = r.settings
    if command is None:  # called from Python: the equivalent command, in the current spellings
        command = (f"lfjc tune --controller {r.controller} --reference {s['scenario']} --sensor {s['path']}"
                   + (f" --robust {s['robust']} --seed {s['seed']}" if s["robust"] else ""))
    lines = [
        f"# Tuned by `{comment_safe(command)}`",
        f"# cost J = sum_s log(mean_i ITAE_xjc + {s['w_xc']:g} ITAE_xc), T = {s['duration_s']:g} s:"
        f" {r.cost0:.6g} -> {r.cost:.6g}; IPOPT: {r.status}, {r.iterations} iterations",
        "# tuned: " + ", ".join(f"{k} {a:.6g} -> {b:.6g}" for k, a, b in zip(r.keys, r.v0, r.v)),
        "",
    ]
    return "\n".join(lines) + "\n"


# --- tuned-vs-tuned comparison -------------------------------------------------------------



def tuned_compare(configs: dict, baseline_cfg, duration: float | None = None, twin_overlay=None,
                  out_dir=None) -> dict:
    """Each controller from its own (tuned) config through ``lfjc.studies.compare.run_compare`` (and,
    with ``twin_overlay``, ``lfjc.studies.twin_compare.run_twin_compare``), beside all three from
    ``baseline_cfg`` (the untuned defaults). ``configs`` maps controller name to Config.

    Returns ``{"T": ..., "rows": {setting: {scenario: {LABEL: metrics}}}}`` with settings
    ``default`` (baseline config, ideal sensor), ``tuned`` (ideal), ``tuned_rig`` (the
    simulator's rig sensor path) and, with an overlay, ``default_twin`` and ``tuned_twin``.
    """
    import tempfile
    from pathlib import Path

    from lfjc.studies.compare import run_compare

    keys = ("itae_xc", "itae_xjc", "peak_u", "rms_u")
    tmp = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="lfjc-tuned-"))
    rows = {}
    base = run_compare(baseline_cfg, tmp / "default", duration, "ideal", sweep=False, figures=False)
    rows["default"] = {s: {lab: {k: base["sim"][s][lab][k] for k in keys} for lab in base["sim"][s]}
                       for s in ("square", "sine")}
    for sensor, setting in (("ideal", "tuned"), ("rig", "tuned_rig")):
        rows[setting] = {"square": {}, "sine": {}}
        for name, c in configs.items():
            r = run_compare(c, tmp / f"{name}_{sensor}", duration, sensor, sweep=False, figures=False)
            for s in ("square", "sine"):
                rows[setting][s][LABELS[name]] = {k: r["sim"][s][LABELS[name]][k] for k in keys}
    if twin_overlay is not None:
        from lfjc.sim.twin import apply_twin_overlay
        from lfjc.studies.twin_compare import run_twin_compare
        for setting, cfgs in (("default_twin", {n: baseline_cfg for n in configs}), ("tuned_twin", configs)):
            rows[setting] = {"square": {}, "sine": {}}
            for name, c in cfgs.items():
                cells = run_twin_compare(apply_twin_overlay(c, twin_overlay), duration, controllers=(name,))
                for s in ("square", "sine"):
                    m = cells[(name, s)]["twin"][1]
                    rows[setting][s][LABELS[name]] = {k: float(m[k]) for k in keys}
    T = base["T"]
    return {"T": T, "units": "ITAE in m s^2 over T, voltages in V", "rows": rows,
            "configs": {n: str(c.path) for n, c in configs.items()},
            "twin_overlay": str(twin_overlay) if twin_overlay is not None else None}


def tuned_compare_markdown(res: dict) -> str:
    titles = {"default": "default gains, ideal sensor", "tuned": "tuned, ideal sensor",
              "tuned_rig": "tuned, rig sensor path (encoder + filtered velocity + DAC)",
              "default_twin": "default gains, twin", "tuned_twin": "tuned, twin"}
    lines = [f"T = {res['T']:g} s; {res['units']}; ratio = controller / LQR of the same row.", ""]
    for key, title in (("itae_xjc", "ITAE x_jc"), ("itae_xc", "ITAE x_c")):
        lines += [f"{title}:", "", "| setting | scenario | LQR | GDI | AGDI | GDI/LQR | AGDI/LQR |",
                  "|---|---|---|---|---|---|---|"]
        for setting, by_s in res["rows"].items():
            for s in ("square", "sine"):
                m = by_s[s]
                lq, gd, ag = (m[lab][key] for lab in ("LQR", "GDI", "AGDI"))
                lines.append(f"| {titles[setting]} | {s} | {lq:.4g} | {gd:.4g} | {ag:.4g} | "
                             f"{gd / lq:.3f} | {ag / lq:.3f} |")
        lines.append("")
    lines += ["RMS voltage (V):", "", "| setting | scenario | LQR | GDI | AGDI |", "|---|---|---|---|---|"]
    for setting, by_s in res["rows"].items():
        for s in ("square", "sine"):
            m = by_s[s]
            lines.append(f"| {titles[setting]} | {s} | " + " | ".join(f"{m[lab]['rms_u']:.3g}"
                                                                     for lab in ("LQR", "GDI", "AGDI")) + " |")
    return "\n".join(lines) + "\n"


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
# target of lfjc.studies.margins (delay margin >= 1 further sample, gain margin >= 6 dB up and down,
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
    """:func:`lfjc.studies.margins.margins` of the loop of the controller built on ``cfg``
    around each plant config of ``plants`` (``sensor`` path, ``delay`` samples), in order."""
    from lfjc.analysis.loop import build_loop
    from lfjc.analysis.margins import margins
    law = build_controller(controller, cfg)
    return [margins(build_loop(pc, law, sensor, delay)) for pc in plants]


def worst_of(per_plant: list) -> dict:
    """The worst value of each margin over ``per_plant`` (dicts of
    :func:`lfjc.studies.margins.margins`) and whether every target holds on every plant."""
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
    if not worst["stable"]:  # margins of an unstable loop are not defined (lfjc.studies.margins)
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


# --- the check of every tuned result: the margins of the loop as it runs -------------------
#
# Every `lfjc tune` mode checks the config it is about to write (docs/tuning.md, section 10):
# the controller built on that config, in the loop as it runs on the rig (lfjc.studies.margins
# build_loop with the "rig" sensor path: encoder positions at unity gain, velocities from the
# config's [velocity_filter]; one sample of computation delay; the config's sample rate), around
# the nominal plant and `plants` plants of the +-20 % box (plant_configs: the plants of the
# margin line search and of the robust tuner), against the targets of lfjc.studies.margins
# (TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN) and closed-loop stability.

CHECK_SENSOR = "rig"
CHECK_DELAY = 1.0   # samples of computation delay: the rig's, as in the margin line search and robust tuner
CHECK_PLANTS = 8    # sampled plants besides the nominal one: the default of --margins and --margin-constraints


def _fmt(v, spec: str = ".4g") -> str:
    if v is None:
        return "n/a"
    return "inf" if v == math.inf else f"{v:{spec}}"


def comment_safe(text: str) -> str:
    """``text`` for one comment line of a written config: control characters (a newline in a
    path) escaped, so that nothing of it can become a TOML line."""
    return "".join(c if c.isprintable() else f"\\x{ord(c):02x}" if ord(c) < 256 else f"\\u{ord(c):04x}"
                   for c in text)


@dataclass
class MarginCheck:
    """The margins of a tuned config's loop as it runs (see the comment above)."""

    controller: str
    sensor: str
    delay: float
    T_s: float
    cutoff_hz: float
    plants: int          # sampled plants besides the nominal one
    seed: int
    per_plant: list      # lfjc.studies.margins.margins of each loop; [0] the nominal plant
    nominal: dict        # worst_of(per_plant[:1])
    worst: dict          # worst_of(per_plant)

    @property
    def met(self) -> bool:
        return bool(self.worst["met"])

    def _where(self, key: str, largest: bool = False) -> str:
        vals = [(m[key], i) for i, m in enumerate(self.per_plant) if m[key] is not None]
        i = (max if largest else min)(vals)[1]
        return "nominal plant" if i == 0 else f"sampled plant {i} of {self.plants}"

    @property
    def misses(self) -> list:
        """One phrase per missed target: the target, the worst value, the plant where it is."""
        from lfjc.analysis.margins import TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN
        w, out = self.worst, []
        if not w["stable"]:
            out.append(f"closed loop unstable, spectral radius {w['spectral_radius']:.6g} >= 1 "
                       f"({self._where('spectral_radius', largest=True)})")
        else:
            if w["delay_margin_samples"] < TARGET_DELAY_MARGIN:
                out.append(f"delay margin {w['delay_margin_samples']:.4g} samples < {TARGET_DELAY_MARGIN:g} "
                           f"({self._where('delay_margin_samples')})")
            for key, name in (("gain_margin_up_db", "gain margin up"), ("gain_margin_down_db", "gain margin down")):
                if w[key] < TARGET_GAIN_MARGIN_DB:
                    out.append(f"{name} {w[key]:.4g} dB < {TARGET_GAIN_MARGIN_DB:g} dB ({self._where(key)})")
        if w["modulus_margin"] < TARGET_MODULUS_MARGIN:
            out.append(f"modulus margin {w['modulus_margin']:.4g} < {TARGET_MODULUS_MARGIN:g} "
                       f"({self._where('modulus_margin')})")
        return out

    def _plants_text(self) -> str:
        if not self.plants:
            return "nominal plant only"
        return f"nominal and {self.plants} sampled plant{'s' if self.plants > 1 else ''}"

    def table(self) -> list:
        """The margins as lines of text: nominal plant, worst plant, targets, verdict."""
        from lfjc.analysis.margins import TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN
        n = self.plants + 1
        box = f" of the +-20 % box (seed {self.seed})" if self.plants else ""
        loop = (f"rig loop (encoder positions, velocity filter {self.cutoff_hz:g} Hz)" if self.sensor == "rig"
                else f"{self.sensor} loop")
        delay = f"{self.delay:g} sample{'s' if self.delay != 1 else ''} of delay"
        lines = [f"margin check: {self.controller}, {loop}, {delay}, T_s = {self.T_s * 1e3:g} ms; "
                 f"{self._plants_text()}{box}",
                 f"  {'':<12} {'rho':>9} {'DM (samples)':>13} {'GM up (dB)':>11} {'GM down (dB)':>13} "
                 f"{'modulus':>8}"]
        for label, w in (("nominal", self.nominal), (f"worst of {n}", self.worst)):
            lines.append(f"  {label:<12} {w['spectral_radius']:>9.6f} {_fmt(w['delay_margin_samples']):>13} "
                         f"{_fmt(w['gain_margin_up_db']):>11} {_fmt(w['gain_margin_down_db']):>13} "
                         f"{w['modulus_margin']:>8.4f}")
        lines.append(f"  {'target':<12} {'< 1':>9} {f'>= {TARGET_DELAY_MARGIN:g}':>13} "
                     f"{f'>= {TARGET_GAIN_MARGIN_DB:g}':>11} {f'>= {TARGET_GAIN_MARGIN_DB:g}':>13} "
                     f"{f'>= {TARGET_MODULUS_MARGIN:g}':>8}")
        lines.append("  targets met" if self.met else "  targets NOT met: " + "; ".join(self.misses))
        return lines

    def header_lines(self, allowed: bool = False) -> list:
        """:meth:`table` as comment lines for the written config."""
        out = ["# " + ln for ln in self.table()]
        if not self.met and allowed:
            out.append("# written with --allow-unsafe although the targets are not met")
        return out

    def error(self) -> str:
        """One line: the missed targets."""
        return (f"{self.controller}: the tuned gains miss the margin targets of the {self.sensor} loop "
                f"({self.delay:g} sample{'s' if self.delay != 1 else ''} of delay, {self._plants_text()}): "
                + "; ".join(self.misses))

    def to_json(self) -> dict:
        def finite(d):  # unbounded margins as null, the convention of `lfjc margins --json`
            return {k: (None if isinstance(v, float) and math.isinf(v) else v) for k, v in d.items()}
        from lfjc.analysis.margins import TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN
        return {"sensor": self.sensor, "delay_samples": self.delay, "T_s": self.T_s, "plants": self.plants + 1,
                "seed": self.seed, "nominal": finite(self.nominal), "worst": finite(self.worst), "met": self.met,
                "misses": self.misses,
                "targets": {"spectral_radius_lt": 1.0, "delay_margin_samples_ge": TARGET_DELAY_MARGIN,
                            "gain_margin_db_ge": TARGET_GAIN_MARGIN_DB, "modulus_margin_ge": TARGET_MODULUS_MARGIN}}


def margin_check(cfg, controller: str, plants: int = CHECK_PLANTS, seed: int = 0,
                 sensor: str = CHECK_SENSOR, delay: float = CHECK_DELAY) -> MarginCheck:
    """The margins of the loop of ``controller`` built on ``cfg`` as it runs (``sensor`` path,
    ``delay`` samples, the config's rate) on the nominal plant and ``plants`` plants of the
    +-20 % box drawn with ``seed`` (:func:`plant_configs`)."""
    if plants < 0:
        raise TuneError(f"the margin check needs >= 0 sampled plants, got {plants}")
    per = plant_margins(cfg, controller, plant_configs(cfg, plants, seed), sensor, delay)
    return MarginCheck(controller, sensor, float(delay), cfg.sampling.T_s, cfg.velocity_filter.cutoff_hz,
                       plants, seed, per, worst_of(per[:1]), worst_of(per))


def insert_header(text: str, lines: list) -> str:
    """``text`` (a config) with the comment ``lines`` after its leading comment lines."""
    rows = text.split("\n")
    k = 0
    while k < len(rows) and rows[k].startswith("#"):
        k += 1
    return "\n".join(rows[:k] + [comment_safe(ln) for ln in lines] + rows[k:])
