"""Tuning variables (config keys) to a law's gains, the same rule for every law (see
:mod:`lfjc.tuning.tuner`), and the sampled plants of the robust cost."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lfjc.core.config import derived_keys
from lfjc.derive import ControllerLaw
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


