"""The paper's Section 4 (semi-global practical stability) as checks on simulated runs, and
proof that the checks can fail.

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

Each check is a function that returns its failures (an empty list when it passes). The
``test_*`` functions assert the checks on the law; :func:`test_every_mutation_fails_a_check`
runs the same checks on deliberately wrong variants of the law
(:data:`lfjc.derive.agdi.MUTATIONS`, options of the law builder only) and asserts that each
variant fails at least one of them; ``CAUGHT`` records which checks catch which variant.
"""

import casadi as ca
import numpy as np
import pytest

from lfjc.derive.agdi import MUTATIONS, build_two_loop, derive_two_loop, with_gains
from lfjc.model import PARAM_NAMES, param_vector
from lfjc.signals.reference import reference_samples
from lfjc.sim.simulate import ClosedLoop

DURATION = 120.0  # s
SECTION4_GAINS = dict(w=0.0, c3=30.0, c4=225.0, eta_o=2.0, eta_i=2.0, k1=1.0, k2=100.0, k3=1.0, k4=100.0,
                      C_hat_max_o=100.0, C_hat_max_i=10.0, epsilon_o=0.3, epsilon_i=0.9)
X0 = np.array([0.01, 0.01, 0.0, 0.0])  # m, m, m/s, m/s
MISMATCH = {"K_s": 1.2, "B_eqjc": 2.0}  # true plant / controller's model
AT_BOUND_SHARE = 0.05  # an adaptive gain may sit at its projection bound this share of the run
# Long saturation (the anti-windup trap of the formulation note): 0.25 m square wave, 0.5 Hz,
# unshaped, fast adaptation, adaptation not frozen while the voltage saturates.
SATURATION_GAINS = dict(k2=1e3, k4=1e3, eta_i=5.0, eta_o=5.0, C_hat_max_o=50.0, C_hat_max_i=20.0)

# Which checks catch which mutation (measured by test_every_mutation_fails_a_check; the test
# asserts this table, so a change in what the checks see shows up here).
CAUGHT = {
    "robust_off": {"lyapunov_decreases", "sliding_dynamics", "band_shrinks"},
    "robust_sign": {"gains_off_bounds", "errors_settle", "lyapunov_decreases", "sliding_dynamics", "band_shrinks"},
    "printed_adaptation": {"gains_off_bounds"},
    "no_projection": {"bounded_under_saturation"},
}


class Section4:
    """The Section 4 runs of one law (the law, or one of its mutations)."""

    def __init__(self, cfg, mutations=()):
        # Section 4 is about the paper's adaptation (eqs. 28-29), whatever law the config ships
        self.cfg = cfg.replace("two_loop", prefilter="none").replace("agdi", adaptation="paper")
        self.law = build_two_loop(self.cfg, True, mutations=mutations)
        self.loop = ClosedLoop(self.cfg, self.law, "ideal")
        theta = param_vector(self.cfg).copy()
        for n, f in MISMATCH.items():
            theta[PARAM_NAMES.index(n)] *= f
        self.theta = theta
        T_s = self.cfg.sampling.T_s
        t = np.arange(int(round(DURATION / T_s))) * T_s
        rc = self.cfg.reference
        self.refs = reference_samples("sine", t, rc.frequency, rc.amplitude, rc.offset)
        self._runs = {}

    def run(self, **gains):
        key = tuple(sorted(gains.items()))
        if key not in self._runs:
            g = dict(SECTION4_GAINS)
            g.update(gains)
            p = with_gains(self.law, **g)
            res = self.loop.run_refs(self.refs, p=p, theta=self.theta, x0=X0)
            self._runs[key] = (res, {n: res.diag[:, i] for i, n in enumerate(res.diag_names)}, p)
        return self._runs[key]

    def saturation_run(self):
        c = self.cfg.replace("agdi", freeze_on_saturation=False)
        law = build_two_loop(c, True, mutations=self.law.info["mutations"])
        res = ClosedLoop(c, law, "ideal").run("square", 60.0, frequency=0.5, amplitude=0.25,
                                              p=with_gains(law, **SATURATION_GAINS))
        return res, {n: res.diag[:, i] for i, n in enumerate(res.diag_names)}


# --- the checks --------------------------------------------------------------------------

def check_gains_bounded(s4):
    """C_hat finite, inside [0, C_hat_max] and not still growing after 60 s (120 s run)."""
    res, d, _ = s4.run()
    out = []
    for k, hi in (("C_hat_o", SECTION4_GAINS["C_hat_max_o"]), ("C_hat_i", SECTION4_GAINS["C_hat_max_i"])):
        c = d[k]
        if not np.all(np.isfinite(c)):
            out.append(f"{k} not finite")
            continue
        if c.min() < 0 or c.max() > hi:
            out.append(f"{k} left [0, {hi}]: {c.min():.3g}..{c.max():.3g}")
        first, second = c[res.t < 60].max(), c[res.t >= 60].max()
        if second > 1.05 * first + 1e-9:
            out.append(f"{k} still growing: max {first:.3g} then {second:.3g}")
    return out


def check_gains_off_bounds(s4):
    """The law, not the projection, bounds C_hat: at its bound less than 5 % of the run."""
    _, d, _ = s4.run()
    out = []
    for k, hi in (("C_hat_o", SECTION4_GAINS["C_hat_max_o"]), ("C_hat_i", SECTION4_GAINS["C_hat_max_i"])):
        share = np.mean(d[k] >= hi * (1 - 1e-9))
        if not share < AT_BOUND_SHARE:
            out.append(f"{k} at C_hat_max {share:.1%} of the run")
    return out


def _band(res, t_from=60.0):
    """Largest joint-cart and cart error after ``t_from`` (m)."""
    k = res.t >= t_from
    r = res.ref[k, 0]
    return max(np.max(np.abs(res.x[k, 1] - r)), np.max(np.abs(res.x[k, 0] - r)))


def check_errors_settle(s4):
    """Errors end in a band 20x below the start error, and the band does not grow."""
    res, _, _ = s4.run()
    if not np.all(np.isfinite(res.x)):
        return ["state not finite"]
    start = np.max(np.abs(res.x[:10, :2] - res.ref[:10, :1]))
    band_early, band_late = _band(res, 30.0), _band(res, 90.0)
    out = []
    if not band_late < 0.05 * start:
        out.append(f"errors did not settle: {band_late:.3g} m from a {start:.3g} m start")
    if not band_late <= 1.1 * band_early:
        out.append(f"band grew: {band_early:.3g} m after 30 s, {band_late:.3g} m after 90 s")
    return out


def check_lyapunov_decreases(s4):
    """V_o decreases on 95 % of the 10 ms steps where it is above 10x its steady bound.

    Theorem 1 is stated for the outer loop ("let us assess the outer loop controller case");
    the inner loop's V_i starts inside its own steady ripple here, so it has nothing to show.
    """
    res, d, _ = s4.run()
    V = d["V_o"]
    if not np.all(np.isfinite(V)):
        return ["V_o not finite"]
    V_star = V[res.t >= 60.0].max()  # the practical bound reached in steady state
    # from 50 ms on (the outer analysis assumes x_c = x_c_cmd, which the inner loop
    # establishes only after its own transient), on a 10 ms grid (V' sign, not sample noise)
    Vg = V[res.t >= 0.05][::10]
    outside = Vg[:-1] > 10 * V_star
    if outside.sum() < 5:
        return [f"the run never left 10 V* (V* = {V_star:.3g}): nothing to check"]
    decreasing = np.diff(Vg)[outside] < 0
    if not decreasing.mean() >= 0.95:
        return [f"V_o decreased on only {decreasing.mean():.0%} of the 10 ms steps outside 10 V* (V* = {V_star:.3g})"]
    return []


SLIDING_WINDOW = 30.0  # s: the transient and six periods of the sine
_MN = {}  # the outer loop's (M_o1, N_o1) as a mapped Function, per config


def sliding_terms(s4, res, d, p):
    """Along the run, the outer loop's terms of eqs. 32 and 37-40 (the scaled inverse):

        S_o' = (pi_N - 1) (M - N lambda) - pi_N C sat(S_o / eps) + d,
        V_o' = S_o S_o' <= |S_o| ((1 - pi_N) |M - N lambda| + |d|) - pi_N C S_o sat(S_o / eps)

    ``M, N`` are the controller model's (``M_o1, N_o1`` of :func:`derive_two_loop`),
    ``lambda = x_jc`` the outer null control (``null_gain_outer = 0``), and ``d`` what the
    analysis leaves out, computed here from the true plant: the parameter mismatch and the
    cascade's lag ``N (x_c - x_c_cmd)``. Returns ``(S_dot_predicted, V_dot_bound)`` over the
    first :data:`SLIDING_WINDOW` seconds.
    """
    cfg = s4.cfg
    n = int(round(SLIDING_WINDOW / res.T_s))
    if cfg.sha256 not in _MN:
        dd = derive_two_loop(cfg, True)
        f = ca.Function("MN", [dd["x"], dd["rho"], dd["rc"], dd["p"]], [dd["M_o1"], dd["N_o1"]])
        _MN[cfg.sha256] = f.map(n)
    x, ref = res.x[:n], res.ref[:n]
    M, N = (np.array(a).ravel() for a in _MN[cfg.sha256](x.T, ref.T, ref.T, p))
    pl = cfg.plant
    dK = (MISMATCH["K_s"] - 1) * pl.K_s
    dB = (MISMATCH["B_eqjc"] - 1) * pl.B_eqjc
    dist = (dK * (x[:, 0] - x[:, 1]) - dB * x[:, 3]) / pl.m_jc + N * (x[:, 0] - d["x_c_cmd"][:n])
    M_null = M - N * x[:, 1]
    pi, S, C = d["pi_N_o"][:n], d["S_o"][:n], d["C_o"][:n]
    sat = np.clip(S / SECTION4_GAINS["epsilon_o"], -1.0, 1.0)
    S_dot = (pi - 1) * M_null - pi * C * sat + dist
    V_bound = np.abs(S) * ((1 - pi) * np.abs(M_null) + np.abs(dist)) - pi * C * S * sat
    return S_dot, V_bound


def check_sliding_dynamics(s4):
    """V_o' against the bound of eqs. 37-40 computed along the run, sample by sample (from
    50 ms to 30 s): the measured V_o' stays below the bound (to 5 % of the robust term's share) on
    99 % of the samples, and where the gain meets eqs. 39-40 (the bound is negative), V_o
    decreases on 99 % of them."""
    res, d, p = s4.run()
    if not (np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.diag))):
        return ["run not finite"]
    _, V_bound = sliding_terms(s4, res, d, p)
    n = V_bound.size
    S, T_s = d["S_o"][:n], res.T_s
    V_dot = S[:-1] * np.diff(S) / T_s  # S_k (S_{k+1} - S_k) / T_s
    k = res.t[:n - 1] >= 0.05
    robust = (d["pi_N_o"][:n] * d["C_o"][:n] * np.abs(S) * np.minimum(np.abs(S) / SECTION4_GAINS["epsilon_o"], 1))[:-1]
    tol = 0.05 * robust + 1e-9
    ok = V_dot[k] <= V_bound[:-1][k] + tol[k]
    out = []
    if not ok.mean() >= 0.99:
        out.append(f"V_o' exceeded the bound of eqs. 37-40 on {1 - ok.mean():.1%} of the samples")
    met = k & (V_bound[:-1] < -tol)  # where the gain meets eqs. 39-40 (the bound is negative)
    if met.sum() < 100:
        out.append(f"the bound of eqs. 39-40 was negative on only {met.sum()} samples: nothing to check")
    elif not np.mean(V_dot[met] < 0) >= 0.99:
        out.append(f"V_o decreased on only {np.mean(V_dot[met] < 0):.1%} of the samples where eqs. 39-40 hold")
    return out


def check_band_shrinks(s4):
    """The band of Theorems 1-2 (joint-cart error and S_o after 60 s) shrinks as nu0 and eps
    shrink. (The cart is the outer loop's virtual input; its error also carries the w
    compromise.)"""
    bands = {}
    for nu0 in (1e3, 1e-6):
        for eps in (0.3, 0.1):
            res, d, _ = s4.run(nu0_outer=nu0, epsilon_o=eps, epsilon_i=3 * eps)
            if not np.all(np.isfinite(res.x)):
                return [f"nu0={nu0}, eps={eps}: not finite"]
            k = res.t >= 60.0
            bands[(nu0, eps)] = (np.max(np.abs(res.x[k, 1] - res.ref[k, 0])), np.max(np.abs(d["S_o"][k])))
    out = []
    for i, what in enumerate(("joint-cart error (m)", "S_o (m/s)")):
        for eps in (0.3, 0.1):
            if not bands[(1e-6, eps)][i] < bands[(1e3, eps)][i]:
                out.append(f"{what} band should shrink with nu0 at eps={eps}: {bands}")
        for nu0 in (1e3, 1e-6):
            if not bands[(nu0, 0.1)][i] < 0.5 * bands[(nu0, 0.3)][i]:
                out.append(f"{what} band should shrink with eps at nu0={nu0}: {bands}")
    return out


def check_bounded_under_saturation(s4):
    """Under 60 s of voltage saturation, adaptation not frozen, C_hat stays finite and
    inside [0, C_hat_max] (the anti-windup the formulation note asks for)."""
    res, d = s4.saturation_run()
    out = []
    sat = np.mean(d["saturated"])
    if not sat > 0.05:
        out.append(f"the run should saturate the voltage (saturated {sat:.1%} of the time)")
    for k, hi in (("C_hat_o", SATURATION_GAINS["C_hat_max_o"]), ("C_hat_i", SATURATION_GAINS["C_hat_max_i"])):
        c = d[k]
        if not np.all(np.isfinite(c)):
            out.append(f"{k} not finite")
        elif c.min() < 0 or c.max() > hi + 1e-12:
            out.append(f"{k} left [0, {hi}]: {c.min():.3g}..{c.max():.3g}")
    if not (np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.u))):
        out.append("state or voltage not finite")
    return out


CHECKS = {
    "gains_bounded": check_gains_bounded,
    "gains_off_bounds": check_gains_off_bounds,
    "errors_settle": check_errors_settle,
    "lyapunov_decreases": check_lyapunov_decreases,
    "sliding_dynamics": check_sliding_dynamics,
    "band_shrinks": check_band_shrinks,
    "bounded_under_saturation": check_bounded_under_saturation,
}


@pytest.fixture(scope="module")
def law_s4(cfg):
    return Section4(cfg)


@pytest.mark.parametrize("name", list(CHECKS))
def test_section4_check_holds_for_the_law(law_s4, name):
    failures = CHECKS[name](law_s4)
    assert not failures, "; ".join(failures)


@pytest.mark.slow
def test_every_mutation_fails_a_check(cfg):
    assert set(CAUGHT) == set(MUTATIONS), "every mutation of the law needs a row in CAUGHT"
    seen = {}
    for m in MUTATIONS:
        s4 = Section4(cfg, (m,))
        seen[m] = {name for name, check in CHECKS.items() if check(s4)}
    for m in MUTATIONS:
        assert seen[m], f"mutation {m!r} passes every Section 4 check"
    assert seen == CAUGHT, f"checks that catch each mutation changed: {seen}"


def test_sliding_dynamics_of_eq_32_hold_along_the_run(law_s4):
    # the prediction of eq. 32 (with the scaled inverse, the null term and the plant terms the
    # analysis leaves out) matches the measured S_o' to a small fraction of the robust term
    res, d, p = law_s4.run()
    S_dot, _ = sliding_terms(law_s4, res, d, p)
    n = S_dot.size
    k = res.t[:n - 1] >= 0.05
    resid = (np.diff(d["S_o"][:n]) / res.T_s - S_dot[:-1])[k]
    robust = (d["pi_N_o"][:n] * d["C_o"][:n])[:-1][k]
    assert np.sqrt(np.mean(resid**2)) < 0.01 * np.sqrt(np.mean(robust**2)), (
        f"S_o' residual rms {np.sqrt(np.mean(resid**2)):.3g} against pi C rms {np.sqrt(np.mean(robust**2)):.3g}")


@pytest.fixture(scope="module")
def quadratic(cfg):
    """The default law, paper adaptation, with the paper's quadratic deviation n e^2 on the nominal plant (sine,
    30 s): the inner loop's N_i = 2 n e_i N_lin vanishes at the target."""
    c = cfg.replace("two_loop", deviation="quadratic").replace("agdi", adaptation="paper")
    law = build_two_loop(c, True)
    loop = ClosedLoop(c, law, "ideal")

    def run(**gains):
        res = loop.run("sine", 30.0, p=with_gains(law, **gains))
        return res, {n: res.diag[:, i] for i, n in enumerate(res.diag_names)}
    return run


def test_quadratic_deviation_pi_N_falls_towards_zero_where_the_error_does(quadratic):
    # eqs. 34-35: 0 < pi_N < 1 and pi_N -> 0 <=> N -> 0 <=> e -> 0
    res, d = quadratic()
    k = res.t >= 10.0
    pi = d["pi_N_i"][k]
    e_i = np.abs(res.x[k, 0] - d["x_c_cmd"][k])
    assert np.all(pi > 0) and np.all(pi <= 1), "pi_N_i outside (0, 1]"
    assert pi.min() < 1e-3, f"pi_N_i never fell towards 0 (min {pi.min():.3g})"
    assert np.mean(pi < 0.1) > 0.1, f"pi_N_i below 0.1 on only {np.mean(pi < 0.1):.0%} of the run"
    small, large = np.median(e_i[pi < 0.1]), np.median(e_i[pi > 0.5])
    assert small < 0.3 * large, f"median |e_i| {small:.3g} m where pi_N < 0.1, {large:.3g} m where pi_N > 0.5"


def test_quadratic_deviation_practical_band_shrinks_with_nu(quadratic):
    # Theorem 2: a smaller pi_N* (here a smaller scaling floor nu_min) gives a smaller band.
    # Below nu_min ~ 1e-8 the sampled inner loop saturates and chatters (22 % of the time):
    # the continuous-time argument stops there.
    band = {}
    for nu in (1e-4, 1e-6):
        res, d = quadratic(nu_min_inner=nu)
        k = res.t >= 10.0
        assert np.all(np.isfinite(res.x)) and np.mean(d["saturated"][k]) == 0
        band[nu] = np.max(np.abs(res.x[k, 0] - d["x_c_cmd"][k]))
    assert band[1e-6] < 0.5 * band[1e-4], f"cart error band (m) against nu_min_inner: {band}"
    assert band[1e-6] < 1e-5, f"cart error band {band[1e-6]:.3g} m"


if __name__ == "__main__":
    from lfjc.core.config import load_config
    for m in ((),) + tuple((m,) for m in MUTATIONS):
        s4 = Section4(load_config(), m)
        _, d, _ = s4.run()
        _, d_sat = s4.saturation_run()
        print(m[0] if m else "the law", "| 120 s run: " + ", ".join(
            f"{k} {d[k].min():.3g}..{d[k].max():.3g}" for k in ("C_hat_o", "C_hat_i")),
            "| saturation run, share at C_hat_max: " + ", ".join(
            f"{k} {np.mean(d_sat[k] >= SATURATION_GAINS[k.replace('C_hat', 'C_hat_max')] * (1 - 1e-9)):.1%}"
            for k in ("C_hat_o", "C_hat_i")))
        for name, check in CHECKS.items():
            failures = check(s4)
            print(f"  {name:26s} {('FAILS: ' + '; '.join(failures))[:160] if failures else 'passes'}")
