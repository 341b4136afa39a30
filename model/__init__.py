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

from lfjc.core.config import Config, PlantParams, equivalent_mass, load_config  # noqa: F401  (J_eq's one home)
from lfjc.core.config import state_derivative  # the equations' one home (also the config's plausibility check)

STATE_NAMES = ("x_c", "x_jc", "v_c", "v_jc")
PARAM_NAMES = tuple(f.name for f in dataclasses.fields(PlantParams))

__all__ = [
    "STATE_NAMES", "PARAM_NAMES", "load_params", "plant_rhs", "plant_ode",
    "plant_ode_parametric", "plant_step", "plant_step_parametric", "plant_step_affine", "linearize",
    "param_vector", "equivalent_mass", "force_accelerations", "smooth_sign", "coulomb_forces",
    "rk4",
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


def force_accelerations(f, p):
    """``xdot`` contribution of generalized forces ``f = [F on the cart, F on the joint
    cart]`` (N): ``[0, 0, f_0 / J_eq, f_1 / m_jc]``."""
    return ca.vertcat(0, 0, f[0] / equivalent_mass(p), f[1] / p.m_jc)


def smooth_sign(v, v_s: float):
    """``v / sqrt(v^2 + v_s^2)``: odd, smooth, slope 1/v_s at 0, within 1 % of sign(v) for
    |v| > 7 v_s. Algebraic rather than tanh: the plant with friction runs a third faster."""
    return v / ca.sqrt(v * v + v_s * v_s)


def coulomb_forces(x, F_c, F_jc, v_s: float):
    """The smooth Coulomb friction forces ``[F_c sgn(v_c), F_jc sgn(v_jc)]`` (N, opposing
    motion when subtracted) of the state ``x``; sgn is :func:`smooth_sign`."""
    return ca.vertcat(F_c * smooth_sign(x[2], v_s), F_jc * smooth_sign(x[3], v_s))


def plant_rhs(x, u, p, f=None):
    """Right-hand side of paper eqs. 1-3 with volts as the input.

    ``p`` is anything with the attributes of :class:`PlantParams` (numbers or CasADi
    symbols); the equations are :func:`lfjc.core.config.state_derivative` (in the base layer so the
    config's plausibility check linearizes the same ones), ``J_eq`` is :func:`equivalent_mass`.
    ``f`` (optional) are external generalized
    forces on the two carts, N (friction, disturbances): :func:`force_accelerations` is added.
    """
    xdot = ca.vertcat(*state_derivative(x[0], x[1], x[2], x[3], u, p))
    return xdot if f is None else xdot + force_accelerations(f, p)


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


def rk4(f, x, u, h, n):
    """``n`` classical RK4 steps of size ``h`` of ``xdot = f(x, u)`` with ``u`` held: the one
    integrator of the project (simulator, twin, identification, generated virtual cart)."""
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
    xn = rk4(lambda xx, uu: plant_rhs(xx, uu, p), x, u, T_s / substeps, substeps)
    return ca.Function("plant_step", [x, u], [xn], ["x", "u"], ["x_next"])


def plant_step_parametric(T_s: float, substeps: int) -> ca.Function:
    """``plant_step_p: (x[4], u, theta[13]) -> x_next[4]`` (parameters as an input)."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    theta = ca.SX.sym("theta", len(PARAM_NAMES))
    sp = _SymParams(theta)
    # Common-subexpression elimination: the derived coefficients (J_eq, ...) once per step.
    xn = ca.cse(rk4(lambda xx, uu: plant_rhs(xx, uu, sp), x, u, T_s / substeps, substeps))
    return ca.Function("plant_step_p", [x, u, theta], [xn], ["x", "u", "theta"], ["x_next"])


def plant_step_affine(T_s: float, substeps: int, forces: bool = False) -> ca.Function:
    """``plant_step_affine: theta[13] -> (Phi[4x4], Gamma[4x1])`` with
    ``plant_step_p(x, u, theta) = Phi x + Gamma u``.

    The plant is linear in ``(x, u)``, so one RK4 step of it is exactly this affine map; its
    matrices are the Jacobians of the RK4 step itself (not a different discretization).
    The simulator uses it to run one sample in ~40 operations instead of ~450.

    ``forces=True`` adds a third output ``Gamma_F[4x2]``: the map of generalized forces
    ``f`` (N, held over the step) of :func:`plant_rhs`, ``x_next = Phi x + Gamma u + Gamma_F f``.
    """
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    theta = ca.SX.sym("theta", len(PARAM_NAMES))
    if not forces:
        step = plant_step_parametric(T_s, substeps)
        xn = step(x, u, theta)
        Phi, Gamma = ca.jacobian(xn, x), ca.jacobian(xn, u)
        if ca.depends_on(ca.vertcat(ca.vec(Phi), Gamma), ca.vertcat(x, u)):
            raise AssertionError("the sampled plant is not linear in (x, u)")
        return ca.Function("plant_step_affine", [theta], [ca.densify(Phi), ca.densify(Gamma)],
                           ["theta"], ["Phi", "Gamma"])
    f = ca.SX.sym("f", 2)
    sp = _SymParams(theta)
    w = ca.vertcat(u, f)
    xn = rk4(lambda xx, ww: plant_rhs(xx, ww[0], sp, ww[1:]), x, w, T_s / substeps, substeps)
    Phi, Gamma, Gamma_F = ca.jacobian(xn, x), ca.jacobian(xn, u), ca.jacobian(xn, f)
    if ca.depends_on(ca.vertcat(ca.vec(Phi), Gamma, ca.vec(Gamma_F)), ca.vertcat(x, w)):
        raise AssertionError("the sampled plant is not linear in (x, u, f)")
    return ca.Function("plant_step_affine_f", [theta],
                       [ca.densify(Phi), ca.densify(Gamma), ca.densify(Gamma_F)],
                       ["theta"], ["Phi", "Gamma", "Gamma_F"])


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
