"""LQI baseline: the LQR with integral action on the joint cart's error, designed for the
loop as it runs (sampled, optionally one sample of computation delay).

Why this design (docs/formulation.md, "LQI"): a law without integral action keeps an offset
under a constant disturbance, so a fair comparison with AGDI's integral sliding surface
needs one with it; and a computation delay is a known, fixed part of the loop, so the field's
standard for it in a sampled design is to augment the sampled plant with the delayed command
(Franklin, Powell and Workman, *Digital Control of Dynamic Systems*, ch. on computation delay)
and solve the discrete Riccati equation on the augmented system.

Augmented sampled model, error coordinates ``e = x - [r, r, r', r']`` (constant positions are
equilibria of the plant at 0 V, so a set-point is an operating point), at T_s with ZOH:

    e_{k+1}    = Ad e_k + Bd u_applied,k
    xi_{k+1}   = xi_k + T_s (x_jc,k - r_k)              integral of the joint cart's error
    u_prev,k+1 = u_k                                    only when design_delay = 1:
                                                        u_applied,k = u_prev,k

``u_k = -K [e_k; xi_k; u_prev,k]`` with Bryson weights: the LQR's budgets on e and u, and
``1/integral_budget^2`` on xi. The controller state is ``z = [xi, u_prev]`` (u_prev is the
clamped command actually sent; its gain is 0 when design_delay = 0). Anti-windup by
conditional integration: xi is held while the command saturates and the error would drive
it further into the limit.

The gains are solved in extended precision and rounded once to double, as the LQR's
(:mod:`lfjc.model.extended`; derive/lqr.py), so that they are the same on every CPU.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import solve_discrete_are

from lfjc.derive import ControllerLaw
from lfjc.derive.lqr import bryson_weights, bryson_weights_ext, check_against_double, zoh_ext
from lfjc.model import extended, linearize
from lfjc.model.sensor import saturate

PARAM_NAMES = ("K_xc", "K_xjc", "K_vc", "K_vjc", "K_xi", "K_uprev")


def augmented_model(cfg, delay: int, extended_precision: bool = False):
    """``(Aa, Ba)`` of the sampled plant with the integral state (and the delayed command):
    numpy arrays (rounded to double), or, with ``extended_precision``, extended-precision
    matrices in the precision of the enclosing block (lfjc.model.extended)."""
    if not extended_precision:
        with extended.precision():
            Aa, Ba = augmented_model(cfg, delay, True)
            return extended.to_double(Aa), extended.to_double(Ba)
    A, B = linearize(cfg)
    T_s = extended.num(cfg.sampling.T_s)
    Ad, Bd = zoh_ext(A, B, T_s)
    n = 5 + delay
    Aa, Ba = extended.zeros(n, n), extended.zeros(n, 1)
    extended.put(Aa, 0, 0, Ad)
    Aa[4][1], Aa[4][4] = T_s, extended.num(1)
    if delay:
        extended.put(Aa, 0, 5, Bd)
        Ba[5][0] = extended.num(1)
    else:
        extended.put(Ba, 0, 0, Bd)
    return Aa, Ba


def lqi_gain(cfg) -> np.ndarray:
    """The 6 gains ``[K_e (4), K_xi, K_uprev]`` (V per SI unit; K_uprev = 0 without delay)."""
    return check_against_double(lqi_gain_extended(cfg), _lqi_gain_double(cfg), "LQI")


def lqi_gain_extended(cfg, dps: int = extended.DPS) -> np.ndarray:
    """:func:`lqi_gain` solved at ``dps`` digits (lfjc.model.extended) and rounded to double,
    without the check against the double-precision solution."""
    delay = int(cfg.lqi.design_delay)
    with extended.precision(dps):
        Aa, Ba = augmented_model(cfg, delay, True)
        Q, R = bryson_weights_ext(cfg.lqr)
        Qa = extended.zeros(len(Aa), len(Aa))
        extended.put(Qa, 0, 0, Q)
        Qa[4][4] = 1 / extended.num(cfg.lqi.integral_budget) ** 2
        K = extended.to_double(extended.dlqr_gain(Aa, Ba, Qa, R)).ravel()
    return np.concatenate([K, np.zeros(6 - K.size)])


def _lqi_gain_double(cfg) -> np.ndarray:
    """The same design in double precision (scipy), the check of :func:`lqi_gain`."""
    delay = int(cfg.lqi.design_delay)
    Aa, Ba = augmented_model(cfg, delay)
    Q, R = bryson_weights(cfg.lqr)
    Qa = np.zeros_like(Aa)
    Qa[:4, :4] = Q
    Qa[4, 4] = 1.0 / cfg.lqi.integral_budget**2
    P = solve_discrete_are(Aa, Ba, Qa, R)
    K = np.linalg.solve(R + Ba.T @ P @ Ba, Ba.T @ P @ Aa).ravel()
    return np.concatenate([K, np.zeros(6 - K.size)])


def build_lqi(cfg) -> ControllerLaw:
    """The LQI as a :class:`ControllerLaw` (p = the 6 gains, z = [xi, u_prev])."""
    y = ca.SX.sym("y", 4)
    ref = ca.SX.sym("ref", 5)
    z = ca.SX.sym("z", 2)
    K = ca.SX.sym("K", 6)
    T_s = cfg.sampling.T_s
    lim = cfg.limits.voltage_limit
    e = y - ca.vertcat(ref[0], ref[0], ref[1], ref[1])
    xi, u_prev = z[0], z[1]
    u_unsat = -(ca.dot(K[:4], e) + K[4] * xi + K[5] * u_prev)
    u = saturate(u_unsat, lim)
    e_jc = e[1]
    # Integrate unless saturated with the integral's contribution pushing further out.
    winding = ca.logic_and(ca.fabs(u_unsat) > lim, u_unsat * (-K[4] * e_jc) > 0)
    xi_next = ca.if_else(winding, xi, xi + T_s * e_jc)
    step = ca.Function("lqi_step", [y, ref, z, K], [u, ca.vertcat(xi_next, u), ca.vertcat(u_unsat, xi)],
                       ["y", "ref", "z", "p"], ["u", "z_next", "diag"])
    init = ca.Function("lqi_init", [y, ref, K], [ca.DM.zeros(2)], ["y0", "ref0", "p"], ["z0"])
    return ControllerLaw("lqi", step, init, lqi_gain(cfg), ("u_unsat", "xi"), PARAM_NAMES,
                         {"design_delay": int(cfg.lqi.design_delay)})
