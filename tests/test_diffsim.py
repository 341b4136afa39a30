"""The differentiable closed loop: same numbers as the simulator, exact gradients (checked
against central finite differences), the stability estimate, the LQR gain as an expression."""

import numpy as np
import pytest

from lfjc.derive import build_controller
from lfjc.sim.diffsim import DiffSim, PERF_OUTPUTS, spectral_radius
from lfjc.sim.metrics import compute_metrics
from lfjc.model import PARAM_NAMES
from lfjc.sim.simulate import ClosedLoop

SHORT = 0.6  # s: short horizons keep the suite fast; the structure is the same at 10 s


@pytest.fixture(scope="module")
def lqr_law(cfg):
    return build_controller("lqr", cfg)


@pytest.fixture(scope="module")
def lqr_vm(cfg, lqr_law):
    return DiffSim(cfg, lqr_law, SHORT, backend="vm")


@pytest.fixture(scope="module")
def gdi_vm(cfg):
    return DiffSim(cfg, build_controller("gdi", cfg), SHORT, backend="vm")


def _fd(f, x, rel=1e-6):
    g = np.zeros(x.size)
    for j in range(x.size):
        h = rel * max(abs(x[j]), 1e-12)
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        g[j] = (f(xp) - f(xm)) / (2 * h)
    return g


@pytest.mark.parametrize("kind", ["square", "sine"])
def test_performance_function_equals_closed_loop_metrics(cfg, lqr_law, lqr_vm, kind):
    res = ClosedLoop(cfg, lqr_law, "ideal").run(kind, duration=SHORT)
    m = compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u)
    d = lqr_vm.evaluate(kind)
    for k in PERF_OUTPUTS:
        assert d[k] == pytest.approx(m[k], rel=1e-10, abs=1e-15), f"{k}: diffsim {d[k]} vs sim {m[k]}"


@pytest.mark.slow
def test_compiled_with_adjoint_equals_virtual_machine(cfg, lqr_law, lqr_vm):
    comp = DiffSim(cfg, lqr_law, SHORT, backend="compiled")
    a, b = comp.jacobian("sine"), lqr_vm.jacobian("sine")
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-18)


@pytest.mark.parametrize("which", ["lqr", "gdi"])
def test_gradient_matches_central_finite_differences(which, lqr_vm, gdi_vm):
    ds = lqr_vm if which == "lqr" else gdi_vm
    kind = "sine"  # no saturation on the sine: the loop is smooth in every parameter
    (_, _), dp, dth = ds.jacobian(kind)
    p0, th0 = ds.law.p.copy(), ds.theta.copy()
    fd_p = _fd(lambda p: ds.evaluate(kind, p=p)["itae_xjc"], p0)
    fd_th = _fd(lambda th: ds.evaluate(kind, theta=th)["itae_xjc"], th0)
    for name, ad, fd, x in [("gain", dp[1], fd_p, p0), ("plant", dth[1], fd_th, th0)]:
        # compare normalized sensitivities so gains of very different scale weigh alike
        s_ad, s_fd = ad * x, fd * x
        scale = np.max(np.abs(s_fd))
        assert scale > 0
        err = np.max(np.abs(s_ad - s_fd)) / scale
        assert err < 1e-4, f"{which} {name}: AD and central differences differ by {err:.2e} (relative)"


def test_plant_gradient_names_cover_every_plant_parameter(lqr_vm):
    _, _, dth = lqr_vm.jacobian("sine")
    assert dth.shape == (2, len(PARAM_NAMES))
    assert np.all(np.isfinite(dth))


@pytest.mark.parametrize("which", ["lqr", "gdi"])
def test_stability_estimate_matches_eigenvalues(cfg, which, lqr_vm, gdi_vm):
    ds = lqr_vm if which == "lqr" else gdi_vm
    for scale in (1.0, 1.5, 0.5):
        p = ds.law.p * scale
        est = float(ds.rho(p, ds.theta))
        exact = spectral_radius(cfg, ds.law, p)
        assert est == pytest.approx(exact, abs=1e-5), f"{which} x{scale}: {est} vs eig {exact}"


def test_unstable_gains_show_spectral_radius_above_one(cfg, lqr_law, lqr_vm):
    p = lqr_law.p.copy()
    p[0] = -p[0]  # positive feedback on the cart position
    assert float(lqr_vm.rho(p, lqr_vm.theta)) > 1.0


def test_lqr_gain_expression_equals_scipy_riccati(cfg):
    from lfjc.derive.lqr import lqr_gain
    from lfjc.studies.tune import lqr_gain_expr
    # design "delay": the augmented plant has a zero row (u_prev+ = u), and the doubling's 30
    # iterations end 2e-7 (relative) from scipy's solution at the most aggressive budgets
    for design, rtol in (("state", 1e-9), ("delay", 1e-6)):
        for pb, vb in [(0.002, 0.1), (0.0004, 0.03), (0.01, 0.5)]:
            c = cfg.replace("lqr", position_budget=pb, velocity_budget=vb, design=design)
            K = np.array(lqr_gain_expr(c, pb, vb)).ravel()
            ref = lqr_gain(c).ravel()
            assert K.size == ref.size == (4 if design == "state" else 5)
            np.testing.assert_allclose(K, ref, rtol=rtol, err_msg=f"{design}, budgets {pb}, {vb}")


@pytest.fixture(scope="module")
def rig_cfg(cfg):
    from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
    return apply_twin_overlay(cfg, default_twin_overlay())


def test_twin_path_equals_twin_loop_with_quantization_as_noise(rig_cfg):
    from lfjc.sim.diffsim import twin_noise, twin_tuning_config
    from lfjc.sim.twin import TwinLoop
    law = build_controller("lqr", rig_cfg)
    ds = DiffSim(rig_cfg, law, SHORT, backend="vm", path="twin")
    tcfg = twin_tuning_config(rig_cfg)
    assert not tcfg.twin.quantization and tcfg.twin.noise_std > rig_cfg.twin.noise_std
    theta = np.concatenate([ds.theta, [tcfg.twin.coulomb_c, tcfg.twin.coulomb_jc]])
    res = TwinLoop(tcfg, law, backend="vm").run_refs(ds.refs("sine").T, theta=theta,
                                                    noise=twin_noise(rig_cfg, ds.n).T)
    m = compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u)
    d = ds.evaluate("sine")
    for k in ("itae_xc", "itae_xjc", "rms_u"):
        assert d[k] == pytest.approx(m[k], rel=1e-10), f"{k}: diffsim {d[k]} vs twin {m[k]}"


def test_twin_path_gradient_matches_central_finite_differences(rig_cfg):
    law = build_controller("lqr", rig_cfg.replace("lqr", velocity_budget=0.5))  # stable with the delay
    ds = DiffSim(rig_cfg, law, SHORT, backend="vm", path="twin")
    (_, _), dp, _ = ds.jacobian("sine")
    p0 = law.p.copy()
    fd = _fd(lambda p: ds.evaluate("sine", p=p)["itae_xjc"], p0)
    err = np.max(np.abs((dp[1] - fd) * p0)) / np.max(np.abs(fd * p0))
    assert err < 1e-4, f"twin path: AD and central differences differ by {err:.2e} (relative)"
