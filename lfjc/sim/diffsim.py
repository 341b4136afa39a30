"""The closed loop as a differentiable function of the gains and the plant parameters.

``performance_function`` accumulates the one-sample Function of :mod:`lfjc.sim.simulate`
(``sample_function``: plant, sampling, saturation, controller) with ``mapaccum`` over a whole
horizon in MX and reduces the log to the metrics::

    lfjc_perf: (p[np], theta[13], ref[5 x N]) -> (itae_xc, itae_xjc, peak_u, rms_u, iae_xc, iae_xjc)

Every output has exact derivatives by algorithmic differentiation (forward or reverse mode;
reverse is what the gradient of a scalar cost uses). Treatment of the non-smooth parts:

* ``|e|`` in ITAE/IAE is the exact absolute value; its derivative is the subgradient
  ``sign(e)`` (0 at e = 0). ITAE therefore equals :func:`lfjc.sim.metrics.itae` to rounding, and
  the kinks only occur where a logged error is exactly zero.
* ``peak_u = max_k |u_k|`` is exact; its derivative is the subgradient of the maximal sample.
  The applied voltage is clamped at the limit inside the loop, so while it saturates its
  derivative with respect to the gains is 0 (the clamp's subgradient).
* The encoder and DAC quantizers of the ``rig`` sensor path have derivative 0 almost
  everywhere, which would make the gradient wrong rather than just non-smooth. The
  differentiable simulation therefore has two paths: ``ideal`` (the simulator's ideal
  sensor) and ``twin`` (the rig-like twin of :mod:`lfjc.sim.twin` with its encoder quantization
  replaced by the equivalent additive noise, see :func:`twin_tuning_config`).

``stability_function`` gives the spectral radius of the loop's sampled-data linearization at
rest, ``ds_next/ds`` restricted to the states on a feedback cycle with the plant
(:func:`feedback_states`), as a smooth function of ``(p, theta)`` (normalized repeated
squaring, Gelfand's formula), for the tuner's stability constraint.

:class:`DiffSim` compiles ``lfjc_perf`` together with its reverse-mode derivative
(``adj1_lfjc_perf_...``) into one shared library (cached like :func:`lfjc.core.native.compile_function`)
and loads it with ``casadi.external``, which then supplies gradients and Jacobians from the
compiled adjoint: a 10 s gradient costs tens of milliseconds instead of about half a second
in CasADi's virtual machine.
"""

from __future__ import annotations

import os
from pathlib import Path

import casadi as ca
import numpy as np

from lfjc.derive import ControllerLaw
from lfjc.model import PARAM_NAMES, param_vector
from lfjc.model.sensor import NZ as VF_NZ
from lfjc.signals.reference import reference_samples
from lfjc.core.native import _compiler, compile_function
from lfjc.sim.simulate import sample_function

PERF_OUTPUTS = ("itae_xc", "itae_xjc", "peak_u", "rms_u", "iae_xc", "iae_xjc")
PERF_UNITS = {"itae_xc": "m s^2", "itae_xjc": "m s^2", "peak_u": "V", "rms_u": "V",
              "iae_xc": "m s", "iae_xjc": "m s"}
# Squarings in the spectral-radius estimate: rho(J) ~ ||J^(2^K)||^(1/2^K). The error in
# log(rho) is about log(cond)/2^K, below 1e-5 for K = 20 and any reasonable conditioning.
N_SQUARINGS = 20


def n_samples(cfg, duration: float | None = None) -> int:
    """Samples in a horizon of ``duration`` seconds (default: ``[reference].duration``)."""
    duration = cfg.reference.duration if duration is None else duration
    return int(round(duration / cfg.sampling.T_s))


def scenario_refs(cfg, kind: str, n: int) -> np.ndarray:
    """The reference of a paper scenario over ``n`` samples, shape (5, n) (CasADi layout)."""
    rc = cfg.reference
    t = np.arange(n) * cfg.sampling.T_s
    return np.ascontiguousarray(reference_samples(kind, t, rc.frequency, rc.amplitude, rc.offset).T)


def _trapezoid_time_weights(n: int, T_s: float):
    """Row vectors ``(w_t, w)`` with ``sum(w_t * |e|) = trapz(t |e|, t)`` and ``sum(w |e|) =
    trapz(|e|, t)`` on the grid ``t_k = k T_s``, the rule of :mod:`lfjc.sim.metrics`."""
    w = np.full(n, T_s)
    w[0] = w[-1] = T_s / 2
    t = np.arange(n) * T_s
    return ca.DM(w * t).T, ca.DM(w).T


PATHS = ("ideal", "twin")


def twin_tuning_config(cfg):
    """The config whose twin is differentiable: ``[twin].quantization`` is replaced by its
    additive-noise model (uniform error of one encoder count, variance ``q^2 / 12``, added
    to ``noise_std^2``); the 16-bit DAC's 0.3 mV step is dropped. Filtered velocities, the
    one-sample delay and the smooth Coulomb friction are kept as configured."""
    return cfg.replace("twin", quantization=False, noise_std=tuning_scenario(cfg).noise_std)


def tuning_scenario(cfg, scenario=None):
    """:func:`twin_tuning_config` for a :class:`lfjc.sim.scenario.Scenario` (default the config's
    ``[twin]``): quantization replaced by its additive-noise model, everything else kept."""
    from lfjc.sim.scenario import Scenario
    sc = Scenario.from_twin(cfg) if scenario is None else scenario
    var = sc.noise_std**2 + (cfg.hardware.encoder_m_per_count**2 / 12 if sc.quantization else 0.0)
    return sc.replace(quantization=False, noise_std=float(np.sqrt(var)))


def twin_noise(cfg, n: int, scenario=None) -> np.ndarray:
    """The position noise of the differentiable twin, (2, n) m: ``tuning_scenario``'s
    ``noise_std``, seeded by the scenario's (``[twin]``) ``noise_seed`` (the same realization
    for every candidate: common random numbers, so the cost is a deterministic function of
    the gains)."""
    sc = tuning_scenario(cfg, scenario)
    rng = np.random.default_rng(sc.noise_seed)
    return sc.noise_std * rng.standard_normal((2, n)) if sc.noise_std > 0 else np.zeros((2, n))


def _twin_sample(cfg, law, sc):
    """The twin's sample for scenario ``sc`` and ``plant(theta_twin)``, its plant argument as a
    differentiable expression of the plant parameters (:func:`lfjc.sim.loop.plant_parameters`)."""
    from lfjc.sim.loop import plant_parameters
    from lfjc.sim.twin import twin_options
    from lfjc.sim.loop import loop_sample
    opts = twin_options(cfg, sc)
    return loop_sample(cfg, law, opts), plant_parameters(cfg, opts), opts


def _reduce_log(cfg, L, R, n):
    wt, w = _trapezoid_time_weights(n, cfg.sampling.T_s)
    e_c = ca.fabs(L[0, :] - R[0, :])
    e_jc = ca.fabs(L[1, :] - R[0, :])
    u = L[8, :]
    return [ca.dot(wt, e_c), ca.dot(wt, e_jc), ca.mmax(ca.fabs(u)),
            ca.sqrt(ca.sumsqr(u) / n), ca.dot(w, e_c), ca.dot(w, e_jc)]


def performance_function(cfg, law: ControllerLaw, n: int, path: str = "ideal", scenario=None) -> ca.Function:
    """``lfjc_perf_<path>_<law>_<n>: (p, theta[13], ref[5 x n]) -> PERF_OUTPUTS`` over ``n``
    samples, starting at rest at the origin.

    ``path = "ideal"``: :func:`lfjc.sim.simulate.sample_function` with the ideal sensor (controller
    state ``law.init(0, ref_0, p)``, as :class:`lfjc.sim.simulate.ClosedLoop` does).
    ``path = "twin"``: :func:`lfjc.sim.twin.twin_sample_function` of :func:`twin_tuning_config`
    (filtered velocities from noisy positions, the configured delay and friction, the noise
    of :func:`twin_noise` baked in); ``theta`` is the plant, the twin's Coulomb forces are
    appended from the config. The rig's quantizers are not differentiable (derivative 0),
    so neither path contains them. ``scenario`` (twin path; default the config's ``[twin]``):
    a :class:`lfjc.sim.scenario.Scenario` whose sensor, delay, friction and disturbances (baked
    in like the noise) the twin path runs; its mismatch is not applied (``theta`` is the plant).
    """
    if path not in PATHS:
        raise ValueError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
    P = ca.MX.sym("p", law.n_p)
    TH = ca.MX.sym("theta", len(PARAM_NAMES))
    R = ca.MX.sym("ref", 5, n)
    tag = f"{path}_{law.name}_{law.nz}_{law.n_p}_{n}"
    if path == "ideal":
        sample = sample_function(cfg, law, "ideal")
        acc = sample.mapaccum(f"lfjc_perf_acc_{n}", n, [0], [0])
        z0 = law.init(ca.MX.zeros(4), R[:, 0], P)
        s0 = ca.vertcat(ca.MX.zeros(4), z0, ca.MX.zeros(VF_NZ))
        _, L = acc(s0, R, P, TH)
    else:
        from lfjc.model.sensor import velocity_filter
        sc = tuning_scenario(cfg, scenario)
        sample, plant, opts = _twin_sample(cfg, law, sc)
        acc = sample.mapaccum(f"lfjc_perf_twin_acc_{n}", n, [0], [0])
        W = ca.DM(twin_noise(cfg, n, scenario))
        vf_init, _ = velocity_filter(cfg.velocity_filter, cfg.sampling.T_s)
        pos0 = W[:, 0]
        z0 = law.init(ca.vertcat(pos0, 0, 0), R[:, 0], P)
        s0 = ca.vertcat(ca.MX.zeros(4), z0, vf_init(pos0), ca.MX.zeros(opts.holds))
        theta_twin = ca.vertcat(TH, sc.coulomb_c, sc.coulomb_jc)
        ins = [s0, R, P, plant(theta_twin), W]
        if opts.disturbance:
            ins.append(ca.DM(sc.disturbance_samples(np.arange(n) * cfg.sampling.T_s).T))
        if scenario is not None:
            tag += "_" + "".join(ch if ch.isalnum() else "_" for ch in sc.name)
        _, L = acc(*ins)
    outs = _reduce_log(cfg, L, R, n)
    return ca.Function(f"lfjc_perf_{tag}", [P, TH, R], outs, ["p", "theta", "ref"], list(PERF_OUTPUTS))


def feedback_states(A: np.ndarray, n_plant: int = 4) -> list:
    """Indices of the loop states that lie on a cycle with the plant at this linearization:
    influenced by the plant state (directly or through other states) *and* influencing it.

    The rest are not dynamics of the feedback loop, and their eigenvalues are their own:
    reference shaping (the prefilter is driven by the reference only), held states (the
    ideal path's velocity filter, unused controller entries) and states that feed nothing
    back (e.g. an integral whose robust-term gain is zero at rest). Eigenvalues of a
    block-triangular matrix are those of its diagonal blocks, so dropping them is exact.
    """
    G = A != 0  # G[i, j]: state j enters the update of state i

    def closure(start, adj):
        seen = set(start)
        frontier = list(start)
        while frontier:
            j = frontier.pop()
            for i in np.flatnonzero(adj[:, j]):
                if i not in seen:
                    seen.add(int(i))
                    frontier.append(int(i))
        return seen

    plant = range(n_plant)
    downstream = closure(plant, G)      # influenced by the plant
    upstream = closure(plant, G.T)      # influencing the plant
    return sorted(downstream & upstream)


def loop_jacobian_function(cfg, law: ControllerLaw, path: str = "ideal", scenario=None) -> ca.Function:
    """``lfjc_loop_jac: (p, theta) -> A``: ``ds_next/ds`` of the sampled loop at rest
    (``x = 0``, ``ref = 0``, ``z = law.init(0, 0, p)``, saturation inactive). ``path =
    "twin"``: the twin's loop (velocity filter and delay included) without noise and
    without friction (its smooth sign would linearize to a large viscous term)."""
    ref0 = ca.SX.zeros(5)
    p = ca.SX.sym("p", law.n_p)
    th = ca.SX.sym("theta", len(PARAM_NAMES))
    if path == "ideal":
        sample = sample_function(cfg, law, "ideal")
        s = ca.SX.sym("s", sample.size1_in(0))
        s_next, _ = sample(s, ref0, p, th)
        tail = ca.SX.zeros(VF_NZ)
    else:
        sc = tuning_scenario(cfg, scenario).replace(coulomb_c=0.0, coulomb_jc=0.0)
        sample, plant, opts = _twin_sample(cfg, law, sc)
        s = ca.SX.sym("s", sample.size1_in(0))
        ins = [s, ref0, p, plant(ca.vertcat(th, 0, 0)), ca.SX.zeros(2)]
        if opts.disturbance:
            ins.append(ca.SX.zeros(3))
        s_next, _ = sample(*ins)
        tail = ca.SX.zeros(VF_NZ + opts.holds)
    A = ca.jacobian(s_next, s)
    s_rest = ca.vertcat(ca.SX.zeros(4), law.init(ca.SX.zeros(4), ref0, p), tail)
    A_rest = ca.substitute(A, s, s_rest)
    return ca.Function("lfjc_loop_jac", [p, th], [A_rest], ["p", "theta"], ["A"])


def spectral_radius_expr(A) -> ca.SX:
    """Smooth estimate of the spectral radius of square ``A`` by Gelfand's formula:
    ``rho ~ ||A^(2^K)||_F^(1/2^K)``, squaring with normalization so nothing over/underflows."""
    log_scale = 0
    M = A
    for k in range(N_SQUARINGS):
        nrm = ca.sqrt(ca.sumsqr(M) + 1e-300)
        M = M / nrm
        log_scale = log_scale + ca.log(nrm) / 2**k
        M = ca.mtimes(M, M)
    nrm = ca.sqrt(ca.sumsqr(M) + 1e-300)
    log_scale = log_scale + ca.log(nrm) / 2**N_SQUARINGS
    return ca.exp(log_scale)


def loop_states(cfg, law: ControllerLaw, p_ref=None, theta_ref=None, path: str = "ideal", scenario=None) -> list:
    """The loop states kept for the stability check: :func:`feedback_states` at
    ``(p_ref, theta_ref)`` (default: the law's gains, the config's plant)."""
    jac = loop_jacobian_function(cfg, law, path, scenario)
    p_ref = law.p if p_ref is None else np.asarray(p_ref, float)
    theta_ref = param_vector(cfg) if theta_ref is None else np.asarray(theta_ref, float)
    return feedback_states(np.array(jac(p_ref, theta_ref)))


def stability_function(cfg, law: ControllerLaw, p_ref=None, path: str = "ideal", scenario=None) -> ca.Function:
    """``lfjc_rho: (p, theta) -> rho``, spectral radius of the linearized sampled loop on
    the states of :func:`loop_states` (chosen once, at ``p_ref``), as a smooth expression."""
    jac = loop_jacobian_function(cfg, law, path, scenario)
    keep = loop_states(cfg, law, p_ref, path=path, scenario=scenario)
    p = ca.SX.sym("p", law.n_p)
    th = ca.SX.sym("theta", len(PARAM_NAMES))
    A = jac(p, th)[keep, keep]
    rho = spectral_radius_expr(A)
    return ca.Function("lfjc_rho", [p, th], [rho], ["p", "theta"], ["rho"])


def spectral_radius(cfg, law: ControllerLaw, p=None, theta=None, p_ref=None, path: str = "ideal",
                    scenario=None) -> float:
    """Exact spectral radius (numpy eigenvalues) of the same reduced linearization."""
    jac = loop_jacobian_function(cfg, law, path, scenario)
    keep = loop_states(cfg, law, p_ref, path=path, scenario=scenario)
    p = law.p if p is None else np.asarray(p, float)
    theta = param_vector(cfg) if theta is None else np.asarray(theta, float)
    A = np.array(jac(p, theta))
    return float(np.max(np.abs(np.linalg.eigvals(A[np.ix_(keep, keep)]))))


def compile_with_adjoint(fn: ca.Function) -> Path:
    """Code-generate ``fn`` and ``fn.reverse(1)`` (named ``adj1_<name>``, the symbol
    ``casadi.external`` looks up for reverse mode) into one shared library in the cache."""
    return compile_function(fn, also=(fn.reverse(1),), suffix="_adj")


class DiffSim:
    """The differentiable closed loop of one controller structure over one horizon.

    ``perf`` is a CasADi Function ``(p, theta, ref) -> PERF_OUTPUTS`` usable in MX graphs
    (compiled with its adjoint unless ``backend='vm'`` or ``$LFJC_SIM_BACKEND=vm``, or no C
    compiler is found); ``rho`` is :func:`stability_function`.
    """

    def __init__(self, cfg, law: ControllerLaw, duration: float | None = None,
                 backend: str | None = None, path: str = "ideal", scenario=None):
        self.cfg, self.law = cfg, law
        self.n = n_samples(cfg, duration)
        self.duration = self.n * cfg.sampling.T_s
        self.theta = param_vector(cfg)
        self.path = path
        self.scenario = scenario
        self.perf_vm = performance_function(cfg, law, self.n, path, scenario)
        backend = backend or os.environ.get("LFJC_SIM_BACKEND", "compiled")
        if backend not in ("compiled", "vm"):
            raise ValueError(f"LFJC_SIM_BACKEND must be 'compiled' or 'vm', got {backend!r}")
        if backend == "compiled" and _compiler() is not None:
            self.perf = ca.external(self.perf_vm.name(), str(compile_with_adjoint(self.perf_vm)))
            self.backend = "compiled"
        else:
            self.perf = self.perf_vm
            self.backend = "vm"
        self.rho = stability_function(cfg, law, path=path, scenario=scenario)
        self._refs = {}
        self._jac = None

    def refs(self, kind: str) -> np.ndarray:
        if kind not in self._refs:
            self._refs[kind] = scenario_refs(self.cfg, kind, self.n)
        return self._refs[kind]

    def evaluate(self, kind: str, p=None, theta=None) -> dict:
        """The metrics of one scenario (``square`` or ``sine``) as a dict of floats."""
        p = self.law.p if p is None else np.asarray(p, float)
        theta = self.theta if theta is None else np.asarray(theta, float)
        out = self.perf(p, theta, self.refs(kind))
        return {k: float(v) for k, v in zip(PERF_OUTPUTS, out)}

    def jacobian(self, kind: str, p=None, theta=None, outputs=("itae_xc", "itae_xjc")):
        """``(values, dp, dtheta)``: the named outputs, and their exact derivatives with
        respect to the gains (shape (len(outputs), np)) and the plant (len(outputs), 13)."""
        p = self.law.p if p is None else np.asarray(p, float)
        theta = self.theta if theta is None else np.asarray(theta, float)
        key = tuple(outputs)
        if self._jac is None or self._jac[0] != key:
            n_p = self.law.n_p
            X = ca.MX.sym("p_theta", n_p + len(PARAM_NAMES))
            R = ca.MX.sym("ref", 5, self.n)
            res = self.perf(X[:n_p], X[n_p:], R)
            y = ca.vertcat(*[res[PERF_OUTPUTS.index(o)] for o in outputs])
            # one reverse sweep per output (few outputs, many inputs)
            fn = ca.Function("lfjc_perf_jac", [X, R], [y, ca.jacobian(y, X)], {"ad_weight": 1.0})
            self._jac = (key, fn)
        y, jac = self._jac[1](np.concatenate([p, theta]), self.refs(kind))
        jac = np.array(jac)
        return np.array(y).ravel(), jac[:, :self.law.n_p], jac[:, self.law.n_p:]
