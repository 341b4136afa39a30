"""The two-loop GDI/AGDI law: derivation, tracking, the weight w, anti-windup."""

import casadi as ca
import numpy as np
import pytest

from lfjc.derive import build_controller
from lfjc.derive.agdi import DIAG_NAMES, derive_two_loop, flat_voltage, scale_bandwidth, with_gains
from lfjc.sim.metrics import itae
from lfjc.sim.simulate import ClosedLoop


def _diag(res):
    return {n: res.diag[:, i] for i, n in enumerate(res.diag_names)}


@pytest.fixture(scope="module")
def loops(cfg):
    out = {}
    for name in ("gdi", "agdi"):
        law = build_controller(name, cfg)
        out[name] = ClosedLoop(cfg, law, "ideal")
    return out


@pytest.fixture(scope="module")
def lqr_itae(cfg):
    cl = ClosedLoop(cfg, build_controller("lqr", cfg), "ideal")
    out = {}
    for ref in ("square", "sine"):
        r = cl.run(ref)
        out[ref] = (itae(r.t, r.x[:, 0] - r.ref[:, 0]), itae(r.t, r.x[:, 1] - r.ref[:, 0]))
    return out


@pytest.mark.parametrize("name", ["gdi", "agdi"])
@pytest.mark.parametrize("ref", ["square", "sine"])
@pytest.mark.slow
def test_two_loop_law_tracks_both_references_stably(loops, lqr_itae, name, ref):
    res = loops[name].run(ref)
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.diag)), f"{name}/{ref}: non-finite"
    e_c, e_jc = res.x[:, 0] - res.ref[:, 0], res.x[:, 1] - res.ref[:, 0]
    # settled at the end of each half period of the square wave / along the sine
    end = res.t > res.t[-1] - 0.5
    assert np.max(np.abs(e_jc[end])) < 1e-3, f"{name}/{ref}: joint cart off by {np.max(np.abs(e_jc[end]))} m"
    assert np.max(np.abs(e_c[end])) < 1e-3, f"{name}/{ref}: cart off by {np.max(np.abs(e_c[end]))} m"
    assert np.max(np.abs(res.x[:, :2])) < 0.05, f"{name}/{ref}: excursion beyond 50 mm"
    # no worse than twice the Bryson LQR on either cart (a stability-and-sanity bound)
    i_c, i_jc = itae(res.t, e_c), itae(res.t, e_jc)
    assert i_c < 2 * lqr_itae[ref][0] and i_jc < 2 * lqr_itae[ref][1], (i_c, i_jc, lqr_itae[ref])


@pytest.mark.parametrize("prefilter", ["none", "governed"])
@pytest.mark.parametrize("deviation", ["linear", "quadratic"])
@pytest.mark.slow
def test_cart_command_derivatives_equal_finite_differences(cfg, prefilter, deviation):
    c = cfg.replace("two_loop", prefilter=prefilter, deviation=deviation)
    law = build_controller("gdi", c)
    res = ClosedLoop(c, law, "ideal").run("sine", 3.0)
    d = _diag(res)
    g, d1, d2, T = d["x_c_cmd_nom"], d["x_c_cmd_d1"], d["x_c_cmd_d2"], res.T_s
    k = slice(200, -1)  # after the start transient
    fd1 = (g[2:] - g[:-2]) / (2 * T)
    fd2 = (d1[2:] - d1[:-2]) / (2 * T)
    err1 = np.max(np.abs(fd1 - d1[1:-1])[k]) / np.max(np.abs(d1))
    err2 = np.max(np.abs(fd2 - d2[1:-1])[k]) / np.max(np.abs(d2))
    assert err1 < 1e-3, f"x_c_cmd' differs from finite differences by {err1:.2e} (relative)"
    assert err2 < 1e-2, f"x_c_cmd'' differs from finite differences by {err2:.2e} (relative)"


def test_derived_inversion_matches_the_model_gains(cfg):
    d = derive_two_loop(cfg, adaptive=False)
    f = ca.Function("f", [d["x"], d["rho"], d["rc"], d["delta"], d["p"]], [d["N_i"], d["N_o1"], d["g_d2"]])
    law = build_controller("gdi", cfg)
    N_i, N_o, _ = f(np.zeros(4), np.zeros(5), np.zeros(5), 0, law.p)
    pl = cfg.plant
    assert float(N_i) == pytest.approx(pl.force_per_volt / pl.J_eq, rel=1e-12)
    assert float(N_o) == pytest.approx(pl.K_s / pl.m_jc, rel=1e-12)
    assert not ca.depends_on(d["g_d2"], d["u"]), "x_c_cmd'' must not depend on the voltage"


def test_flat_voltage_reproduces_the_plant(cfg):
    # along r = A sin(w t) the model's steady voltage, from the transfer function
    from lfjc.model import linearize
    A, B = linearize(cfg)
    fv = flat_voltage(cfg)
    w, amp = 2 * np.pi * 0.7, 0.01
    G = (np.array([[0, 1, 0, 0]]) @ np.linalg.solve(1j * w * np.eye(4) - A, B))[0, 0]
    t = 0.3
    rho = amp * np.array([np.sin(w * t), w * np.cos(w * t), -w**2 * np.sin(w * t),
                          -w**3 * np.cos(w * t), w**4 * np.sin(w * t)])
    a, b = fv(rho)
    V = float(a) + float(b) * rho[4]
    V_tf = (amp / G * np.exp(1j * w * t)).imag
    assert V == pytest.approx(V_tf, rel=1e-9, abs=1e-12)


def test_weight_w_trades_load_priority_for_cart_priority(cfg, loops):
    law = loops["gdi"].law
    out = {}
    for w in (0.0, 5.0):
        r = loops["gdi"].run("sine", p=with_gains(law, w=w))
        out[w] = (itae(r.t, r.x[:, 0] - r.ref[:, 0]), itae(r.t, r.x[:, 1] - r.ref[:, 0]))
    assert out[0.0][1] < 0.2 * out[5.0][1], f"w=0 should favour the joint cart: {out}"
    assert out[5.0][0] < 0.2 * out[0.0][0], f"large w should favour the cart: {out}"


def test_step_function_is_finite_with_finite_derivatives_at_the_origin(cfg):
    for name in ("gdi", "agdi"):
        for dev in ("linear", "quadratic"):
            law = build_controller(name, cfg.replace("two_loop", deviation=dev))
            y, ref = ca.SX.sym("y", 4), ca.SX.sym("r", 5)
            z = law.init(np.zeros(4), np.zeros(5), law.p)
            u, zn, dg = law.step(y, ref, z, law.p)
            J = ca.Function("J", [y, ref], [u, ca.jacobian(ca.vertcat(u, zn, dg), ca.vertcat(y, ref))])
            u0, J0 = J(np.zeros(4), np.zeros(5))
            assert np.isfinite(float(u0)) and np.all(np.isfinite(np.array(J0))), f"{name}/{dev}: NaN at 0"


def test_scaled_inverse_projection_stays_in_unit_interval(loops):
    d = _diag(loops["agdi"].run("square", 5.0))
    for k in ("pi_N_o", "pi_N_i"):
        assert np.all(d[k] > 0) and np.all(d[k] <= 1), f"{k} outside (0, 1]"


@pytest.mark.parametrize("freeze", [True, False])
@pytest.mark.slow
def test_adaptive_gains_stay_bounded_and_finite_under_long_saturation(cfg, freeze):
    # a 0.25 m square wave, unshaped, with fast adaptation: the voltage sits at its limit
    # the paper's adaptation (C_hat in [0, C_hat_max]), whatever law the config ships
    c = cfg.replace("two_loop", prefilter="none").replace("agdi", freeze_on_saturation=freeze, adaptation="paper")
    law = build_controller("agdi", c)
    p = with_gains(law, k2=1e3, k4=1e3, eta_i=5.0, eta_o=5.0, C_hat_max_o=50.0, C_hat_max_i=20.0)
    res = ClosedLoop(c, law, "ideal").run("square", 60.0, frequency=0.5, amplitude=0.25, p=p)
    d = _diag(res)
    sat = np.mean(d["saturated"])
    assert sat > 0.05, f"the run should saturate the voltage (saturated {sat:.1%} of the time)"
    for k, hi in (("C_hat_o", 50.0), ("C_hat_i", 20.0)):
        assert np.all(np.isfinite(d[k])), f"{k} not finite"
        assert d[k].min() >= 0 and d[k].max() <= hi + 1e-12, f"{k} left [0, {hi}]: {d[k].min()}..{d[k].max()}"
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.u))


def test_bandwidth_scaling_speeds_up_every_time_constant(loops):
    law = loops["agdi"].law
    p2 = scale_bandwidth(law, 2.0)
    ix = {n: i for i, n in enumerate(law.param_names)}
    assert p2[ix["c1"]] == pytest.approx(2 * law.p[ix["c1"]])
    assert p2[ix["c2"]] == pytest.approx(4 * law.p[ix["c2"]])
    assert p2[ix["prefilter_jerk"]] == pytest.approx(8 * law.p[ix["prefilter_jerk"]])
    assert p2[ix["prefilter_voltage"]] == law.p[ix["prefilter_voltage"]], "the voltage budget is physical"


def test_diagnostics_are_named_as_logged(loops):
    for law in (loops["gdi"].law, loops["agdi"].law):
        assert law.diag_names == DIAG_NAMES
        assert law.step.size1_out(2) == len(DIAG_NAMES)
        for k in ("pi_N_o", "pi_N_i", "S_o", "S_i", "V_o", "V_i", "C_hat_o", "C_hat_i", "x_c_cmd", "u_eq"):
            assert k in law.diag_names
