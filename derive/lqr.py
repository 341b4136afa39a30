"""LQR baseline on the voltage-input linear model (paper Section 5; formulation note §4).

``u = -K (y - [r, r, r', r'])``, K from Bryson's rule:
``Q = diag(1/pb^2, 1/pb^2, 1/vb^2, 1/vb^2)``, ``R = 1/Vb^2`` with the position, velocity and
voltage budgets of the config (default 2 mm, 0.1 m/s, the voltage limit). The discrete
Riccati solution at T_s (ZOH) is the default because the law runs sampled.

``[lqr].design`` chooses the model the Riccati equation is solved on:

* ``"state"``: the sampled plant, ``x+ = Ad x + Bd u``. The law is ``u = -K e`` with no state.
* ``"delay"``: the sampled plant augmented with one sample of computation delay, the field's
  standard for a known fixed delay in a sampled design (Franklin, Powell and Workman,
  *Digital Control of Dynamic Systems*, computation delay; the same augmentation as
  derive/lqi.py): ``x+ = Ad x + Bd u_prev``, ``u_prev+ = u``, and
  ``u = -K_x e - K_uprev u_prev`` with ``u_prev`` the clamped command sent one sample earlier
  (the controller state ``z``). The velocity filter stays outside the design model (its
  output is what the law reads); the budgets are chosen so the loop with the filter in it
  meets the margin targets (docs/margins.md).

The numbers (ZOH, Riccati solution, gain) are solved in extended precision and rounded once
to double (:mod:`lfjc.model.extended`), so the gains emitted into ``generated_c/`` are the
same on every CPU; scipy's double-precision solution is computed beside them as a check.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import solve_continuous_are, solve_discrete_are

from lfjc.derive import ControllerLaw
from lfjc.model import extended, linearize
from lfjc.model.sensor import saturate

# The extended-precision gain and scipy's double one agree to this (relative to max |K|), or
# the design is refused: a guard against solving for another solution of the Riccati equation.
DOUBLE_CHECK_RTOL = 1e-7


def bryson_weights(lqr_cfg):
    pb, vb, ub = lqr_cfg.position_budget, lqr_cfg.velocity_budget, lqr_cfg.voltage_budget
    Q = np.diag([1 / pb**2, 1 / pb**2, 1 / vb**2, 1 / vb**2])
    R = np.array([[1 / ub**2]])
    return Q, R


def bryson_weights_ext(lqr_cfg, r_scale: float = 1.0):
    """:func:`bryson_weights` (R times ``r_scale``) as extended-precision matrices
    (lfjc.model.extended, in the precision of the enclosing block), the reciprocals of the
    budgets' squares not rounded to double."""
    pb, vb, ub = (extended.num(v) for v in (lqr_cfg.position_budget, lqr_cfg.velocity_budget,
                                             lqr_cfg.voltage_budget))
    Q = extended.zeros(4, 4)
    for i, w in enumerate((1 / pb**2, 1 / pb**2, 1 / vb**2, 1 / vb**2)):
        Q[i][i] = w
    return Q, [[extended.num(r_scale) / ub**2]]


def zoh_ext(A, B, T_s):
    """:func:`zoh` as extended-precision matrices, not rounded (``A``, ``B`` numpy arrays)."""
    return extended.zoh(extended.mat(A), extended.mat(B), extended.num(T_s))


def zoh(A, B, T_s):
    """Exact zero-order-hold discretization ``(Ad, Bd)``: the blocks of
    ``expm([[A, B], [0, 0]] T_s)``, in extended precision, rounded to double."""
    with extended.precision():
        Ad, Bd = zoh_ext(A, B, T_s)
        return extended.to_double(Ad), extended.to_double(Bd)


def delay_augmented(Ad, Bd):
    """``(Aa, Ba)`` of ``[x; u_prev]``: the sampled plant driven by the command of the previous
    sample (numpy arrays, or extended-precision matrices for both)."""
    if not isinstance(Ad, np.ndarray):
        n = len(Ad)
        Aa, Ba = extended.zeros(n + 1, n + 1), extended.zeros(n + 1, 1)
        extended.put(Aa, 0, 0, Ad)
        extended.put(Aa, 0, n, Bd)
        Ba[n][0] = extended.num(1)
        return Aa, Ba
    n = Ad.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n], Aa[:n, n:] = Ad, Bd
    Ba = np.zeros((n + 1, 1))
    Ba[n, 0] = 1.0
    return Aa, Ba


def check_against_double(K: np.ndarray, K_double: np.ndarray, what: str) -> np.ndarray:
    """``K`` when it agrees with the double-precision ``K_double`` to :data:`DOUBLE_CHECK_RTOL`."""
    scale = np.max(np.abs(K_double))
    if not np.all(np.isfinite(K_double)) or np.max(np.abs(K - K_double)) > DOUBLE_CHECK_RTOL * scale:
        raise ArithmeticError(f"{what}: the extended-precision gain {K.ravel().tolist()} and the double "
                              f"one {K_double.ravel().tolist()} disagree")
    return K


def lqr_gain(cfg, r_scale: float = 1.0) -> np.ndarray:
    """State-feedback gain K (1x4, or 1x5 ``[K_x, K_uprev]`` with ``design = "delay"``; V per SI
    unit of the state), R multiplied by ``r_scale``."""
    return check_against_double(lqr_gain_extended(cfg, r_scale), _lqr_gain_double(cfg, r_scale), "LQR")


def lqr_gain_extended(cfg, r_scale: float = 1.0, dps: int = extended.DPS) -> np.ndarray:
    """:func:`lqr_gain` solved at ``dps`` digits (lfjc.model.extended) and rounded to double,
    without the check against the double-precision solution."""
    A, B = linearize(cfg)
    with extended.precision(dps):
        Q, R = bryson_weights_ext(cfg.lqr, r_scale)
        if cfg.lqr.design == "delay":
            Aa, Ba = delay_augmented(*zoh_ext(A, B, cfg.sampling.T_s))
            Qa = extended.zeros(5, 5)
            extended.put(Qa, 0, 0, Q)
            K = extended.dlqr_gain(Aa, Ba, Qa, R)
        elif cfg.lqr.discrete:
            K = extended.dlqr_gain(*zoh_ext(A, B, cfg.sampling.T_s), Q, R)
        else:
            K = extended.clqr_gain(extended.mat(A), extended.mat(B), Q, R)
        return extended.to_double(K)


def _lqr_gain_double(cfg, r_scale: float = 1.0) -> np.ndarray:
    """The same design in double precision (scipy), the check of :func:`lqr_gain`."""
    A, B = linearize(cfg)
    Q, R = bryson_weights(cfg.lqr)
    R = R * r_scale
    if cfg.lqr.design == "delay" or cfg.lqr.discrete:
        Ad, Bd = zoh(A, B, cfg.sampling.T_s)
        if cfg.lqr.design == "delay":
            Ad, Bd = delay_augmented(Ad, Bd)
            Q = np.pad(Q, ((0, 1), (0, 1)))
        P = solve_discrete_are(Ad, Bd, Q, R)
        return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


PARAM_NAMES = ("K_xc", "K_xjc", "K_vc", "K_vjc")


def build_lqr(cfg, r_scale: float = 1.0) -> ControllerLaw:
    """The LQR as a :class:`ControllerLaw`: parameters p = K; with ``design = "state"`` no
    internal state, with ``"delay"`` z = [u_prev] (the command sent one sample earlier)."""
    delay = cfg.lqr.design == "delay"
    y = ca.SX.sym("y", 4)
    ref = ca.SX.sym("ref", 5)
    z = ca.SX.sym("z", 1)  # "state": unused, keeps every array of the generated C non-empty
    K = ca.SX.sym("K", 5 if delay else 4)
    x_ref = ca.vertcat(ref[0], ref[0], ref[1], ref[1])
    u_lin = -ca.dot(K[:4], y - x_ref)
    if delay:
        u_lin = u_lin - K[4] * z[0]
    lim = cfg.limits.voltage_limit
    u = saturate(u_lin, lim)
    z_next = u if delay else z
    step = ca.Function("lqr_step", [y, ref, z, K], [u, z_next, u_lin],
                       ["y", "ref", "z", "p"], ["u", "z_next", "diag"])
    init = ca.Function("lqr_init", [y, ref, K], [ca.DM.zeros(1)], ["y0", "ref0", "p"], ["z0"])
    Kv = lqr_gain(cfg, r_scale).ravel()
    names = PARAM_NAMES + (("K_uprev",) if delay else ())
    return ControllerLaw("lqr", step, init, Kv, ("u_unsat",), names,
                         {"r_scale": r_scale, "design": cfg.lqr.design})
