"""The simulation core: compiled loop equals the VM and an independent numpy loop; sensor
paths; references; metrics; the LQR baseline."""

import numpy as np
import pytest

from lfjc.derive.lqr import build_lqr, zoh
from lfjc.sim.metrics import itae, step_figures
from lfjc.model import linearize
from lfjc.signals.reference import reference_samples
from lfjc.sim.simulate import ClosedLoop
from lfjc.sim.sim_reference import simulate_state_feedback_numpy


@pytest.fixture(scope="module")
def lqr(cfg):
    """The LQR as static state feedback (design "state"), which these checks recompute."""
    return build_lqr(cfg.replace("lqr", design="state"))


@pytest.fixture(scope="module")
def loop_ideal(cfg, lqr):
    return ClosedLoop(cfg, lqr, "ideal")


def test_compiled_loop_equals_numpy_per_step_loop(cfg, lqr, loop_ideal):
    res = loop_ideal.run("square", duration=3.0)
    xs, us = simulate_state_feedback_numpy(cfg, lqr.p, res.ref)
    assert np.max(np.abs(res.x - xs)) < 1e-12, np.max(np.abs(res.x - xs))
    assert np.max(np.abs(res.u - us)) < 1e-9


def test_compiled_and_virtual_machine_agree(cfg, lqr, loop_ideal):
    vm = ClosedLoop(cfg, lqr, "rig", backend="vm")
    rig = ClosedLoop(cfg, lqr, "rig")
    a, b = rig.run("sine", duration=1.5), vm.run("sine", duration=1.5)
    assert np.max(np.abs(a.x - b.x)) < 1e-12
    assert np.max(np.abs(a.u - b.u)) < 1e-9


def test_run_lengths_not_multiple_of_chunk(loop_ideal):
    a = loop_ideal.run("sine", duration=2.5)
    b = loop_ideal.run("sine", duration=1.234)
    assert a.t.size == 2500 and b.t.size == 1234
    np.testing.assert_array_equal(a.x[:1234], b.x)


def test_rig_sensor_quantizes_positions_and_estimates_velocities(cfg, lqr):
    res = ClosedLoop(cfg, lqr, "rig").run("sine", duration=2.0)
    k_enc = cfg.hardware.encoder_m_per_count
    counts = res.y[:, :2] / k_enc
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.max(np.abs(res.y[:, :2] - res.x[:, :2])) <= k_enc / 2 + 1e-12
    # Filtered-derivative velocities follow the true ones (lag plus quantization noise).
    late = res.t > 0.5
    rms = lambda a: np.sqrt(np.mean(a**2))  # noqa: E731
    err = rms(res.y[late, 2] - res.x[late, 2])
    assert err < 0.25 * rms(res.x[late, 2]), (err, rms(res.x[late, 2]))
    lsb = 2 * cfg.hardware.dac_range / 2**cfg.hardware.dac_bits
    np.testing.assert_allclose(res.u / lsb, np.round(res.u / lsb), atol=1e-6)


def test_voltage_is_saturated_at_the_limit(cfg, loop_ideal):
    res = loop_ideal.run("square", duration=1.0)
    assert np.max(np.abs(res.u)) == pytest.approx(cfg.limits.voltage_limit)


def test_lqr_closed_loop_is_stable(cfg, lqr):
    A, B = linearize(cfg)
    Ad, Bd = zoh(A, B, cfg.sampling.T_s)
    rho = np.max(np.abs(np.linalg.eigvals(Ad - Bd @ lqr.p.reshape(1, 4))))
    assert rho < 1.0, rho


def test_lqr_tracks_a_sine(cfg, loop_ideal):
    res = loop_ideal.run("sine", duration=10.0)
    late = res.t > 5.0
    for i, name in ((0, "x_c"), (1, "x_jc")):
        err = np.max(np.abs(res.x[late, i] - res.ref[late, 0]))
        assert err < 0.1 * cfg.reference.amplitude, f"{name} sine tracking error {err} m"


def test_square_reference_and_sine_derivatives():
    t = np.linspace(0, 10, 10001)
    sq = reference_samples("square", t, 0.2, 0.02, 0.01)
    assert set(np.round(sq[:, 0], 12)) == {0.03, -0.01}
    assert sq[0, 0] == pytest.approx(0.03) and np.all(sq[:, 1:] == 0)
    assert sq[t.searchsorted(2.6), 0] == pytest.approx(-0.01)
    s = reference_samples("sine", t, 0.2, 0.02)
    for d in range(1, 5):  # each derivative is the numerical derivative of the one before
        num = np.gradient(s[:, d - 1], t)
        assert np.max(np.abs(num[5:-5] - s[5:-5, d])) < 1e-3 * np.max(np.abs(s[:, d])), d
    with pytest.raises(ValueError, match="unknown reference"):
        reference_samples("triangle", t, 1, 1)


@pytest.mark.parametrize("kind", ["square", "sine"])
def test_reference_samples_equal_the_casadi_function(kind):
    """The vectorised evaluation against the Function on CasADi's virtual machine, sample by
    sample (mapped over a row of times). Square: comparisons and floor are exact, so equal.
    Sine: numpy's sin/cos may differ from the C library's by a few units in the last place;
    each column k is a w^k-scaled product of one of them, so the bound is 16 eps a w^k."""
    from lfjc.signals.reference import NREF, reference_function
    rng = np.random.default_rng(7)
    fn = reference_function(kind)
    for t, f, a, off in ((np.arange(10000) * 1e-3, 0.5, 0.01, 0.0),
                         (np.sort(rng.uniform(0, 500, 4000)), 1.7, 0.3, -0.02),
                         (np.linspace(0, 3, 301), 9.5, 0.002, 0.01)):
        fast = reference_samples(kind, t, f, a, off)
        vm = np.asarray(fn(t.reshape(1, -1), f, a, off)).reshape(NREF, -1).T
        w = 2 * np.pi * f
        tol = 16 * np.finfo(float).eps * (a * w ** np.arange(NREF) + np.r_[abs(off), np.zeros(NREF - 1)])
        assert np.all(np.abs(fast - vm) <= tol), kind
        if kind == "square":
            assert np.all(fast[:, 0] == vm[:, 0])


def test_itae_matches_closed_form():
    T = 10.0
    t = np.linspace(0, T, 100001)
    # integral of t e^{-t} over [0, T] = 1 - (T + 1) e^{-T}
    assert itae(t, np.exp(-t)) == pytest.approx(1 - (T + 1) * np.exp(-T), rel=1e-8)
    # a constant error c: c T^2 / 2, exact for the trapezoid rule
    assert itae(t, -0.003 * np.ones_like(t)) == pytest.approx(0.003 * T**2 / 2, rel=1e-12)


def test_step_figures_on_a_known_response():
    t = np.arange(0, 5, 1e-3)
    tau = 0.1
    r = np.where(t < 2.5, 1.0, 0.0)
    # First-order responses to the jump at t = 0 (the first sample) and to the jump at 2.5 s.
    y = np.where(t < 2.5, 1 - np.exp(-t / tau), np.exp(-(t - 2.5) / tau))
    over, settle = step_figures(t, r, y)
    assert over == pytest.approx(0.0, abs=1e-9)
    # 2 % settling of a first-order lag: tau ln(50), to one sample
    assert settle == pytest.approx(tau * np.log(50), abs=1.5e-3), settle
    # an underdamped response overshoots by exp(-zeta pi / sqrt(1 - zeta^2))
    zeta, wn = 0.5, 20.0
    wd = wn * np.sqrt(1 - zeta**2)
    y2 = np.where(t < 2.5, 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)), 0.0)
    over2, _ = step_figures(t[t < 2.5], r[t < 2.5] * 0 + 1.0, y2[t < 2.5])
    assert np.isnan(over2)  # no jump inside the record: nothing to measure
    r3 = np.where(t < 0.5, 0.0, 1.0)
    y3 = np.where(t < 0.5, 0.0, 1 - np.exp(-zeta * wn * (t - 0.5)) * (np.cos(wd * (t - 0.5))
                                                                 + zeta * wn / wd * np.sin(wd * (t - 0.5))))
    over3, _ = step_figures(t, r3, y3)
    assert over3 == pytest.approx(100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rel=1e-3), over3
