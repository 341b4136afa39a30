"""LQR baseline on the voltage-input linear model (paper Section 5; formulation note §4).

``u = -K (y - [r, r, r', r'])``, K from Bryson's rule:
``Q = diag(1/pb^2, 1/pb^2, 1/vb^2, 1/vb^2)``, ``R = 1/Vb^2`` with the position, velocity and
voltage budgets of the config (default 2 mm, 0.1 m/s, the voltage limit). The discrete
Riccati solution at T_s (ZOH) is the default because the law runs sampled.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from lfjc.derive import ControllerLaw
from lfjc.model import linearize


def bryson_weights(lqr_cfg):
    pb, vb, ub = lqr_cfg.position_budget, lqr_cfg.velocity_budget, lqr_cfg.voltage_budget
    Q = np.diag([1 / pb**2, 1 / pb**2, 1 / vb**2, 1 / vb**2])
    R = np.array([[1 / ub**2]])
    return Q, R


def zoh(A, B, T_s):
    """Exact zero-order-hold discretization ``(Ad, Bd)``."""
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * T_s)
    return E[:n, :n], E[:n, n:]


def lqr_gain(cfg, r_scale: float = 1.0) -> np.ndarray:
    """State-feedback gain K (1x4, V per SI unit of the state), R multiplied by ``r_scale``."""
    A, B = linearize(cfg)
    Q, R = bryson_weights(cfg.lqr)
    R = R * r_scale
    if cfg.lqr.discrete:
        Ad, Bd = zoh(A, B, cfg.sampling.T_s)
        P = solve_discrete_are(Ad, Bd, Q, R)
        K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    else:
        P = solve_continuous_are(A, B, Q, R)
        K = np.linalg.solve(R, B.T @ P)
    return K


def build_lqr(cfg, r_scale: float = 1.0) -> ControllerLaw:
    """The LQR as a :class:`ControllerLaw` (parameters p = K, no internal state)."""
    y = ca.SX.sym("y", 4)
    ref = ca.SX.sym("ref", 5)
    z = ca.SX.sym("z", 1)  # unused: keeps every array of the generated C non-empty
    K = ca.SX.sym("K", 4)
    x_ref = ca.vertcat(ref[0], ref[0], ref[1], ref[1])
    u_lin = -ca.dot(K, y - x_ref)
    lim = cfg.limits.voltage_limit
    u = ca.fmin(ca.fmax(u_lin, -lim), lim)
    step = ca.Function("lqr_step", [y, ref, z, K], [u, z, u_lin],
                       ["y", "ref", "z", "p"], ["u", "z_next", "diag"])
    init = ca.Function("lqr_init", [y, ref, K], [ca.DM.zeros(1)], ["y0", "ref0", "p"], ["z0"])
    Kv = lqr_gain(cfg, r_scale).ravel()
    return ControllerLaw("lqr", step, init, Kv, ("u_unsat",), ("K_xc", "K_xjc", "K_vc", "K_vjc"),
                         {"r_scale": r_scale})
