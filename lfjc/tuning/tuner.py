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

from lfjc.core.ipopt import IterationCallback
from lfjc.derive import build_controller
from lfjc.sim.diffsim import PATHS, DiffSim, spectral_radius
from lfjc.model import param_vector
from lfjc.tuning.check import comment_safe
from lfjc.tuning.parameterization import ACCEPTABLE_OBJ_CHANGE, ACCEPTABLE_TOL, SCENARIOS, TuneError, parameterization, sample_plants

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


