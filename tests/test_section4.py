"""The paper's Section 4 (semi-global practical stability) as checks on simulated runs.

Setting: 120 s of the paper's sine (0.2 Hz, 20 mm) on a plant the controller's model does not
know (K_s +20 %, B_eqjc x2), both carts starting 10 mm off the reference, the law as printed
(no prefilter: the sine's own derivatives), the default inner loop, and ``SECTION4_GAINS``:

- ``w = 0``: Theorem 1 is about sliding on the joint-cart constraint; with ``w > 0`` the
  outer loop deliberately leaves that constraint unmet (the cart-priority compromise), so
  ``S_o`` cannot go to a small band;
- the outer loop at 15 rad/s (``c3 = 30, c4 = 225``), a quarter of the inner loop's speed:
  the analysis treats ``x_c = x_c_cmd``, which needs the cascade's time-scale separation;
- an active robust term with adaptation: the tuned ``[agdi]`` defaults leave it nearly off,
  which would make these checks vacuous.

The boundary-layer widths stay where the layer's gain ``C/eps`` is well below the sampling
rate; below that (eps ~ 0.03 m/s here) the sampled loop chatters and the continuous-time
argument of Section 4 no longer applies.
"""

import numpy as np
import pytest

from lfjc.derive import build_controller
from lfjc.derive.agdi import with_gains
from lfjc.model import PARAM_NAMES, param_vector
from lfjc.reference import reference_samples
from lfjc.sim import ClosedLoop

DURATION = 120.0  # s
SECTION4_GAINS = dict(w=0.0, c3=30.0, c4=225.0, eta_o=2.0, eta_i=2.0, k1=1.0, k2=100.0, k3=1.0, k4=100.0,
                      C_hat_max_o=100.0, C_hat_max_i=10.0, epsilon_o=0.3, epsilon_i=0.9)
X0 = np.array([0.01, 0.01, 0.0, 0.0])  # m, m, m/s, m/s


@pytest.fixture(scope="module")
def setting(cfg):
    c = cfg.replace("two_loop", prefilter="none")
    law = build_controller("agdi", c)
    loop = ClosedLoop(c, law, "ideal")
    theta = param_vector(c).copy()
    theta[PARAM_NAMES.index("K_s")] *= 1.2
    theta[PARAM_NAMES.index("B_eqjc")] *= 2.0
    t = np.arange(int(round(DURATION / c.sampling.T_s))) * c.sampling.T_s
    refs = reference_samples("sine", t, c.reference.frequency, c.reference.amplitude, c.reference.offset)

    def run(**gains):
        g = dict(SECTION4_GAINS)
        g.update(gains)
        res = loop.run_refs(refs, p=with_gains(law, **g), theta=theta, x0=X0)
        return res, {n: res.diag[:, i] for i, n in enumerate(res.diag_names)}
    return run


@pytest.fixture(scope="module")
def nominal(setting):
    return setting()


def _band(res, t_from=60.0):
    """Largest joint-cart and cart error after ``t_from`` (m)."""
    k = res.t >= t_from
    r = res.ref[k, 0]
    return max(np.max(np.abs(res.x[k, 1] - r)), np.max(np.abs(res.x[k, 0] - r)))


def test_adaptive_gains_stay_bounded_over_120_s(nominal):
    res, d = nominal
    for k, hi in (("C_hat_o", SECTION4_GAINS["C_hat_max_o"]), ("C_hat_i", SECTION4_GAINS["C_hat_max_i"])):
        c = d[k]
        assert np.all(np.isfinite(c)), f"{k} not finite"
        assert c.min() >= 0 and c.max() <= hi, f"{k} left [0, {hi}]"
        first, second = c[res.t < 60].max(), c[res.t >= 60].max()
        assert second <= 1.05 * first + 1e-9, f"{k} still growing: max {first:.3g} then {second:.3g}"


def test_errors_settle_into_a_band_that_does_not_grow(nominal):
    res, _ = nominal
    start = np.max(np.abs(res.x[:10, :2] - res.ref[:10, :1]))
    band_early, band_late = _band(res, 30.0), _band(res, 90.0)
    assert band_late < 0.05 * start, f"errors did not settle: {band_late:.3g} m from a {start:.3g} m start"
    assert band_late <= 1.1 * band_early, f"band grew: {band_early:.3g} m after 30 s, {band_late:.3g} m after 90 s"


def test_lyapunov_function_decreases_outside_the_practical_bound(nominal):
    # Theorem 1 is stated for the outer loop ("let us assess the outer loop controller case");
    # the inner loop's V_i starts inside its own steady ripple here, so it has nothing to show.
    res, d = nominal
    late = res.t >= 60.0
    for key in ("V_o",):
        V = d[key]
        V_star = V[late].max()  # the practical bound reached in steady state
        step = 10  # 10 ms grid: V' sign along the trajectory, not sample noise
        # from 50 ms on: the outer loop's analysis assumes x_c = x_c_cmd, which the inner
        # loop establishes only after its own transient
        Vg = V[res.t >= 0.05][::step]
        outside = Vg[:-1] > 10 * V_star
        assert outside.sum() >= 5, f"{key}: the run never left the bound (nothing to check)"
        decreasing = np.diff(Vg)[outside] < 0
        assert decreasing.mean() >= 0.95, (
            f"{key}: V decreased on only {decreasing.mean():.0%} of the 10 ms steps outside 10 V* "
            f"(V* = {V_star:.3g})")


def test_error_band_shrinks_as_nu0_and_epsilon_shrink(setting):
    # The band of Theorems 1-2 is the outer loop's: the joint-cart error and S_o. (The cart is
    # the outer loop's virtual input; its error also carries the w compromise.)
    bands = {}
    for nu0 in (1e3, 1e-6):
        for eps in (0.3, 0.1):
            res, d = setting(nu0_outer=nu0, epsilon_o=eps, epsilon_i=3 * eps)
            assert np.all(np.isfinite(res.x)), f"nu0={nu0}, eps={eps}: not finite"
            k = res.t >= 60.0
            bands[(nu0, eps)] = (np.max(np.abs(res.x[k, 1] - res.ref[k, 0])), np.max(np.abs(d["S_o"][k])))
    for i, what in enumerate(("joint-cart error (m)", "S_o (m/s)")):
        for eps in (0.3, 0.1):
            assert bands[(1e-6, eps)][i] < bands[(1e3, eps)][i], f"{what} band should shrink with nu0: {bands}"
        for nu0 in (1e3, 1e-6):
            assert bands[(nu0, 0.1)][i] < 0.5 * bands[(nu0, 0.3)][i], f"{what} band should shrink with eps: {bands}"
