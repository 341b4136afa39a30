"""The same equations of motion derived with sympy from energies (Lagrange with dissipation).

Generalized coordinates ``q = (x_c, x_jc)``. The cart's kinetic energy includes the motor
rotor spinning at ``K_g v_c / r_mp`` (which is what makes ``J_eq`` larger than ``M_c``); the
spring stores ``K_s (x_c - x_jc)^2 / 2``; Rayleigh's function holds the viscous damping; the
motor's electrical force is the generalized force on ``x_c``. This is an independent route to
eqs. 1-3, used by the tests to prove the CasADi model equal to it symbolically.
"""

from __future__ import annotations

import sympy as sp

SYMBOLS = sp.symbols("R_m K_t K_m K_g eta_g eta_m J_m r_mp M_c B_eq m_jc K_s B_eqjc", positive=True)


def derive_equations_of_motion():
    """Return ``(state, u, xdot, params)`` with ``xdot`` a sympy 4-vector.

    ``params`` maps parameter names to their sympy symbols.
    """
    R_m, K_t, K_m, K_g, eta_g, eta_m, J_m, r_mp, M_c, B_eq, m_jc, K_s, B_eqjc = SYMBOLS
    t = sp.symbols("t")
    V_m = sp.symbols("V_m")
    x_c = sp.Function("x_c")(t)
    x_jc = sp.Function("x_jc")(t)
    q = [x_c, x_jc]
    qd = [sp.diff(qi, t) for qi in q]

    omega_m = K_g * qd[0] / r_mp  # rotor speed, rad/s
    # The gearbox efficiency scales the rotor inertia seen at the cart (Quanser's J_eq).
    T = sp.Rational(1, 2) * M_c * qd[0] ** 2 + sp.Rational(1, 2) * eta_g * J_m * omega_m**2 \
        + sp.Rational(1, 2) * m_jc * qd[1] ** 2
    V = sp.Rational(1, 2) * K_s * (q[0] - q[1]) ** 2
    D = sp.Rational(1, 2) * B_eq * qd[0] ** 2 + sp.Rational(1, 2) * B_eqjc * qd[1] ** 2
    # Motor: armature current i = (eta_m V_m - K_m omega_m) / R_m, shaft torque K_t i,
    # through the gearbox (eta_g K_g) and the pinion (1/r_mp) to a force on the cart.
    i_a = (eta_m * V_m - K_m * omega_m) / R_m
    Q = [eta_g * K_g * K_t * i_a / r_mp, 0]

    L = T - V
    eqs = [sp.diff(sp.diff(L, qd[k]), t) - sp.diff(L, q[k]) + sp.diff(D, qd[k]) - Q[k] for k in range(2)]
    acc = [sp.diff(qi, t, 2) for qi in q]
    sol = sp.solve(eqs, acc, dict=True)[0]

    xs = sp.symbols("x_c x_jc v_c v_jc")
    subs = {sp.Derivative(x_c, t): xs[2], sp.Derivative(x_jc, t): xs[3], x_c: xs[0], x_jc: xs[1]}
    a = [sp.simplify(sol[acc[k]].subs(subs)) for k in range(2)]
    xdot = sp.Matrix([xs[2], xs[3], a[0], a[1]])
    params = {s.name: s for s in SYMBOLS}
    return sp.Matrix(xs), V_m, xdot, params
