"""The plant: Quanser IP02 cart coupled by a spring to a free joint cart (paper eqs. 1-3).

State ``x = [x_c, x_jc, v_c, v_jc]`` (m, m, m/s, m/s), input ``u = V_m`` (V).

One definition of the equations, :func:`plant_rhs`, serves the numeric Function
(:func:`plant_ode`), the parametric one used for sensitivities and identification
(:func:`plant_ode_parametric`), the linearization (:func:`linearize`) and the sampled plant
step that is simulated and code-generated (:func:`plant_step`).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from lfjc.config import Config, PlantParams, load_config

STATE_NAMES = ("x_c", "x_jc", "v_c", "v_jc")
PARAM_NAMES = tuple(f.name for f in dataclasses.fields(PlantParams))

__all__ = [
    "STATE_NAMES", "PARAM_NAMES", "load_params", "plant_rhs", "plant_ode",
    "plant_ode_parametric", "plant_step", "plant_step_parametric", "plant_step_affine", "linearize",
    "param_vector",
]


def load_params(path=None) -> PlantParams:
    """Plant parameters from a config file (``None``: the default config)."""
    return load_config(path).plant


def _params_of(params) -> PlantParams:
    return params.plant if isinstance(params, Config) else params


def param_vector(params) -> np.ndarray:
    """The plant parameters as a vector ordered like :data:`PARAM_NAMES`."""
    p = _params_of(params)
    return np.array([getattr(p, n) for n in PARAM_NAMES], dtype=float)


def plant_rhs(x, u, p):
    """Right-hand side of paper eqs. 1-3 with volts as the input.

    ``p`` is anything with the attributes of :class:`PlantParams` (numbers or CasADi
    symbols). ``J_eq = M_c + eta_g K_g^2 J_m / r_mp^2`` (Quanser's definition).
    """
    x_c, x_jc, v_c, v_jc = x[0], x[1], x[2], x[3]
    J_eq = p.M_c + p.eta_g * p.K_g**2 * p.J_m / p.r_mp**2
    F_c = p.eta_g * p.K_g * p.K_t / (p.R_m * p.r_mp) * (p.eta_m * u - p.K_g * p.K_m * v_c / p.r_mp)
    a_c = (-p.K_s * (x_c - x_jc) - p.B_eq * v_c + F_c) / J_eq
    a_jc = (p.K_s * (x_c - x_jc) - p.B_eqjc * v_jc) / p.m_jc
    return ca.vertcat(v_c, v_jc, a_c, a_jc)


class _SymParams:
    """Attribute view of a symbolic parameter vector ordered like :data:`PARAM_NAMES`."""

    def __init__(self, theta):
        for i, n in enumerate(PARAM_NAMES):
            setattr(self, n, theta[i])


def plant_ode(params) -> ca.Function:
    """``plant_ode: (x[4], u) -> xdot[4]`` with the parameters as constants."""
    p = _params_of(params)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    return ca.Function("plant_ode", [x, u], [plant_rhs(x, u, p)], ["x", "u"], ["xdot"])


def plant_ode_parametric() -> ca.Function:
    """``plant_ode_p: (x[4], u, theta[13]) -> xdot[4]``, theta ordered like PARAM_NAMES."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    theta = ca.SX.sym("theta", len(PARAM_NAMES))
    return ca.Function("plant_ode_p", [x, u, theta], [plant_rhs(x, u, _SymParams(theta))],
                       ["x", "u", "theta"], ["xdot"])


def _rk4(f, x, u, h, n):
    for _ in range(n):
        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u)
        k3 = f(x + h / 2 * k2, u)
        k4 = f(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def plant_step(params, T_s: float, substeps: int) -> ca.Function:
    """``plant_step: (x[4], u) -> x_next[4]``: one sample T_s of zero-order-held ``u``,
    ``substeps`` classical RK4 steps. This is what the simulator runs and what the virtual
    cart of the firmware harness runs as generated C."""
    p = _params_of(params)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    xn = _rk4(lambda xx, uu: plant_rhs(xx, uu, p), x, u, T_s / substeps, substeps)
    return ca.Function("plant_step", [x, u], [xn], ["x", "u"], ["x_next"])


def plant_step_parametric(T_s: float, substeps: int) -> ca.Function:
    """``plant_step_p: (x[4], u, theta[13]) -> x_next[4]`` (parameters as an input)."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    theta = ca.SX.sym("theta", len(PARAM_NAMES))
    sp = _SymParams(theta)
    # Common-subexpression elimination: the derived coefficients (J_eq, ...) once per step.
    xn = ca.cse(_rk4(lambda xx, uu: plant_rhs(xx, uu, sp), x, u, T_s / substeps, substeps))
    return ca.Function("plant_step_p", [x, u, theta], [xn], ["x", "u", "theta"], ["x_next"])


def plant_step_affine(T_s: float, substeps: int) -> ca.Function:
    """``plant_step_affine: theta[13] -> (Phi[4x4], Gamma[4x1])`` with
    ``plant_step_p(x, u, theta) = Phi x + Gamma u``.

    The plant is linear in ``(x, u)``, so one RK4 step of it is exactly this affine map; its
    matrices are the Jacobians of the RK4 step itself (not a different discretization).
    The simulator uses it to run one sample in ~40 operations instead of ~450.
    """
    step = plant_step_parametric(T_s, substeps)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    theta = ca.SX.sym("theta", len(PARAM_NAMES))
    xn = step(x, u, theta)
    Phi, Gamma = ca.jacobian(xn, x), ca.jacobian(xn, u)
    if ca.depends_on(ca.vertcat(ca.vec(Phi), Gamma), ca.vertcat(x, u)):
        raise AssertionError("the sampled plant is not linear in (x, u)")
    return ca.Function("plant_step_affine", [theta], [ca.densify(Phi), ca.densify(Gamma)],
                       ["theta"], ["Phi", "Gamma"])


def linearize(params, x0=None, u0: float = 0.0):
    """``(A, B)`` of the plant at ``(x0, u0)`` (default the origin) from CasADi Jacobians.

    The model is linear, so the point does not matter; it is accepted for generality.
    Returns numpy arrays of shapes (4, 4) and (4, 1), input in volts.
    """
    f = plant_ode(params)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    xdot = f(x, u)
    jac = ca.Function("plant_jacobians", [x, u], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
    x0 = np.zeros(4) if x0 is None else np.asarray(x0, float)
    A, B = jac(x0, u0)
    return np.array(A), np.array(B)
