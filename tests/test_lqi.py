"""LQI baseline (derive/lqi.py): the Riccati design on the augmented sampled plant, integral
action that removes a constant offset, the delay it is designed for, and anti-windup."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from lfjc.derive import build_controller
from lfjc.derive.lqi import augmented_model, lqi_gain
from lfjc.derive.lqr import bryson_weights
from lfjc.model import plant_step


@pytest.mark.parametrize("delay", [0, 1])
def test_gain_is_the_riccati_optimum_of_the_augmented_plant(cfg, delay):
    c = cfg.replace("lqi", design_delay=delay)
    K = lqi_gain(c)[: 5 + delay]
    Aa, Ba = augmented_model(c, delay)
    Q, R = bryson_weights(c.lqr)
    Qa = np.zeros_like(Aa)
    Qa[:4, :4], Qa[4, 4] = Q, 1 / c.lqi.integral_budget**2
    P = solve_discrete_are(Aa, Ba, Qa, R)
    # Stationarity of the cost in K: (R + B'PB) K = B'PA, and the closed loop is stable.
    np.testing.assert_allclose((R + Ba.T @ P @ Ba) @ K[None, :], Ba.T @ P @ Aa, rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(Aa - Ba @ K[None, :]))) < 1
    if delay == 0:
        assert lqi_gain(c)[5] == 0.0


def _run(cfg, name, offset_v, steps, delay=0, r=0.02):
    """The law's own CasADi step on the model's plant step, with a constant voltage offset at
    the plant input (a matched disturbance) and ``delay`` samples of computation delay."""
    law = build_controller(name, cfg)
    init, step = law.constant_functions()
    f = plant_step(cfg, cfg.sampling.T_s, cfg.sampling.rk4_substeps)
    ref = np.array([r, 0, 0, 0, 0.0])
    x = np.zeros(4)
    z = np.array(init(x, ref)).ravel()
    pending = [0.0] * delay
    xs = []
    for _ in range(steps):
        u, z, _ = step(x, ref, z)
        u, z = float(u), np.array(z).ravel()
        pending.append(u)
        x = np.array(f(x, pending.pop(0) + offset_v)).ravel()
        xs.append(x.copy())
    return np.array(xs)


@pytest.mark.slow
def test_integral_action_removes_the_offset_that_lqr_keeps(cfg):
    lqr = _run(cfg, "lqr", 0.5, 6000)
    lqi = _run(cfg, "lqi", 0.5, 10000, delay=1)
    assert abs(lqr[-1, 1] - 0.02) > 5e-5          # LQR: a steady offset of the joint cart
    assert abs(lqi[-1, 1] - 0.02) < 2e-6          # LQI: it decays to none (1.5 um left at 10 s, 20 um at 6 s)
    assert np.all(np.isfinite(lqi))


def test_design_delay_is_what_keeps_the_delayed_twin_loop_stable():
    """On the previous defaults' [lqr] budgets (configs/tuning/defaults_2026-12-13.toml; the
    shipped ones are slow enough that the loop holds either way)."""
    from lfjc.core.config import PROJECT_ROOT, load_config
    from lfjc.sim.diffsim import spectral_radius
    from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
    cfg = load_config(PROJECT_ROOT / "configs" / "tuning" / "defaults_2026-12-13.toml")
    rho = {}
    for d in (0, 1):
        c = cfg.replace("lqi", design_delay=d)
        rho[d] = spectral_radius(apply_twin_overlay(c, default_twin_overlay()), build_controller("lqi", c),
                                 path="twin")
    assert rho[1] < 1.0 < rho[0], rho


def test_integrator_holds_while_saturated_and_winding(cfg):
    law = build_controller("lqi", cfg)
    _, step = law.constant_functions()
    T_s = cfg.sampling.T_s
    ref = np.array([0.0, 0, 0, 0, 0])
    z = np.array([0.0, 0.0])
    small = np.array([0.0, -1e-5, 0, 0])           # tiny error: not saturated, integrates
    u, zn, d = step(small, ref, z)
    assert abs(float(u)) < cfg.limits.voltage_limit
    assert float(zn[0]) == pytest.approx(T_s * -1e-5, rel=1e-12)
    big = np.array([0.0, -0.05, 0, 0])             # large joint-cart error: saturated
    u, zn, d = step(big, ref, z)
    assert abs(float(d[0])) > cfg.limits.voltage_limit
    K_xi = law.p[4]
    pushes_out = float(d[0]) * (-K_xi * -0.05) > 0
    assert float(zn[0]) == (0.0 if pushes_out else pytest.approx(T_s * -0.05))
    assert float(zn[1]) == float(u)                # u_prev is the clamped command sent
