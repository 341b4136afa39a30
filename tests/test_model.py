"""The plant model: CasADi equals an independent energy-based derivation; the linearization
equals the corrected voltage-input matrices; RK4 converges at fourth order."""


import numpy as np
import pytest
import sympy as sp

from lfjc.model import PARAM_NAMES, linearize, param_vector, plant_ode, plant_ode_parametric, plant_step
from lfjc.model.energy import derive_equations_of_motion
from lfjc.model.symbolic import casadi_to_sympy


def test_casadi_model_equals_lagrangian_derivation_symbolically():
    xs, V_m, xdot_lagrange, params = derive_equations_of_motion()
    theta = [params[n] for n in PARAM_NAMES]
    (xdot_casadi,) = casadi_to_sympy(plant_ode_parametric(), [list(xs), [V_m], theta])
    for k in range(4):
        diff = sp.simplify(sp.together(xdot_casadi[k] - xdot_lagrange[k]))
        assert diff == 0, f"xdot[{k}] differs: {diff}"


def test_plant_ode_is_named_with_named_io(cfg):
    f = plant_ode(cfg)
    assert f.name() == "plant_ode"
    assert f.name_in() == ["x", "u"] and f.name_out() == ["xdot"]
    assert f.size_in(0) == (4, 1) and f.size_in(1) == (1, 1)


def test_linearization_equals_corrected_voltage_input_matrices(cfg):
    p = cfg.plant
    A, B = linearize(cfg)
    J = p.M_c + p.eta_g * p.K_g**2 * p.J_m / p.r_mp**2
    damping = p.B_eq + p.eta_g * p.K_g**2 * p.K_t * p.K_m / (p.R_m * p.r_mp**2)
    A_ref = np.array([
        [0, 0, 1, 0],
        [0, 0, 0, 1],
        [-p.K_s / J, p.K_s / J, -damping / J, 0],
        [p.K_s / p.m_jc, -p.K_s / p.m_jc, 0, -p.B_eqjc / p.m_jc],
    ])
    B_ref = np.array([[0], [0], [p.eta_g * p.eta_m * p.K_g * p.K_t / (p.R_m * p.r_mp * J)], [0]])
    np.testing.assert_allclose(A, A_ref, rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(B, B_ref, rtol=1e-14)
    # Derived values quoted in plant-and-hardware.md: 1.726 N/V over J_eq, 7.74 N s/m.
    assert B[2, 0] * J == pytest.approx(1.726, abs=1e-3)
    assert damping - p.B_eq == pytest.approx(7.74, abs=1e-2)
    # Back-EMF damping must appear once, not twice (the paper's eq. 6 has only B_eq).
    assert A[2, 2] == pytest.approx(-(4.3 + 7.7437) / J, rel=1e-4)


def test_undamped_coupled_mode_matches_documented_frequency(cfg):
    A, _ = linearize(cfg)
    w2 = np.sort(np.linalg.eigvals(-A[2:, :2]).real)  # M^-1 K of the two-mass system
    assert w2[0] == pytest.approx(0.0, abs=1e-9)
    assert np.sqrt(w2[1]) == pytest.approx(37.7, abs=0.1)  # sqrt(K_s (1/J_eq + 1/m_jc))


def test_rk4_converges_at_fourth_order(cfg):
    from lfjc.derive.lqr import zoh
    x0 = np.array([0.01, -0.005, 0.1, 0.0])
    u = 3.0
    T = 0.02
    A, B = linearize(cfg)
    Ad, Bd = zoh(A, B, T)  # the model is linear: its exact sampled solution
    exact = Ad @ x0 + Bd.ravel() * u
    errs = [np.max(np.abs(np.array(plant_step(cfg, T, n)(x0, u)).ravel() - exact)) for n in (2, 4, 8)]
    orders = [np.log2(errs[i] / errs[i + 1]) for i in range(2)]
    for o in orders:
        assert 3.7 < o < 4.3, f"observed RK4 order {orders}, errors {errs}"


def test_parametric_step_equals_numeric_step(cfg):
    from lfjc.model import plant_step_parametric
    x0 = np.array([0.01, -0.005, 0.1, 0.02])
    a = np.array(plant_step(cfg, 1e-3, 4)(x0, 2.0)).ravel()
    b = np.array(plant_step_parametric(1e-3, 4)(x0, 2.0, param_vector(cfg))).ravel()
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-16)


def test_velocity_filter_passes_ramps_and_rejects_steps(cfg):
    from lfjc.model.sensor import vfilter_functions
    init, step = vfilter_functions(50.0, 0.9, 1e-3)
    z = np.array(init([0.0, 0.0])).ravel()
    v = None
    for k in range(200):  # ramp of 0.1 m/s on the cart, 0 on the joint cart
        v, z = step([0.1 * k * 1e-3, 0.0], z)
        z = np.array(z).ravel()
    v = np.array(v).ravel()
    assert v[0] == pytest.approx(0.1, rel=1e-3) and abs(v[1]) < 1e-12
    # At rest at a non-zero position the estimate is zero and the state stays put.
    z0 = np.array(init([0.05, -0.02])).ravel()
    v, z1 = step([0.05, -0.02], z0)
    np.testing.assert_allclose(np.array(v).ravel(), 0, atol=1e-12)
    np.testing.assert_allclose(np.array(z1).ravel(), z0, atol=1e-15)
