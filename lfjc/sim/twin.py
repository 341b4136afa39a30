"""A rig-like twin of the closed loop: friction, delay, noise, quantization, model mismatch,
disturbances: the one loop sample of :mod:`lfjc.sim.loop` with the options of a scenario.

One sample of the twin (formulation note section 5; :func:`lfjc.sim.loop.loop_sample`):

    pos_k = quant(x_k[:2] + n_k)        n_k ~ N(0, noise_std^2) per cart, quant if enabled
    vel_k, zf_{k+1} = vfilter(pos_k)    filtered derivative, as on the rig
    c_k, z_{k+1}, diag_k = controller([pos_k, vel_k], ref_k, z_k, p)
    c_k <- DAC(sat(c_k))                saturation at the voltage limit, DAC quantization if enabled
    u_k = c_{k-1} if computation_delay else c_k     (c_{-1} = 0; fractions: lfjc.sim.loop)
    x_{k+1} = plant_step_twin(x_k, u_k, theta_twin)

``theta_twin = [theta(13) ordered like PARAM_NAMES, F_C cart, F_C joint cart]``; the plant adds
Coulomb friction with a smooth sign ``F_C v / sqrt(v^2 + coulomb_velocity^2)`` to paper eqs. 1-3 on each
cart, as generalized forces of :func:`lfjc.model.plant_rhs`. The controller keeps the config's
parameters; ``twin_theta(cfg)`` applies the ``[twin].mismatch_*`` factors to the simulated plant only.

The options come from a :class:`lfjc.sim.scenario.Scenario`, by default the config's ``[twin]``
section (:meth:`Scenario.from_twin`). The sample Function is accumulated over ``CHUNK`` samples
with ``mapaccum``, optionally mapped over a batch of independent plants (Monte Carlo),
code-generated and compiled once by ``lfjc.sim.simulate.native``; gains, plant parameters, noise and
disturbances are inputs.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np

from lfjc.derive import ControllerLaw
from lfjc.sim.loop import N_THETA, TWIN_PARAM_NAMES, ContinuousPlant, _Params, friction_forces, initial_state
from lfjc.sim.loop import loop_sample, options_for, plant_parameters
from lfjc.model import PARAM_NAMES, plant_rhs, plant_step_affine, rk4, smooth_sign
from lfjc.model.sensor import velocity_filter
from lfjc.sim.scenario import Scenario
from lfjc.core.native import NativeFunction
from lfjc.sim.simulate import CHUNK, SimResult, native, run_references

# The weakly sourced parameters, and the stated uncertainty on them (half-width of a uniform
# box, fraction of nominal) used by the Monte Carlo study and robust tuning alike.
MISMATCH_PARAMS = ("K_s", "m_jc", "B_eq", "B_eqjc")
UNCERTAINTY = 0.2
N_LINEAR = 20    # vec(Ad) (column-major 4x4) and Bd (4)

__all__ = ["TWIN_PARAM_NAMES", "N_THETA", "MISMATCH_PARAMS", "UNCERTAINTY", "smooth_sign", "twin_rhs",
           "twin_plant_step", "twin_theta", "ContinuousPlant", "linear_step_matrices", "twin_sample_function",
           "has_friction", "twin_tag", "TwinLoop", "default_twin_overlay", "apply_twin_overlay"]


def twin_rhs(x, u, p, coulomb_velocity: float, friction: bool = True):
    """Paper eqs. 1-3 plus smooth Coulomb friction on both carts (generalized forces of
    :func:`lfjc.model.plant_rhs`, :func:`lfjc.sim.loop.friction_forces`).

    ``p`` has the attributes of PlantParams plus ``coulomb_c``, ``coulomb_jc`` (N).
    ``friction=False`` leaves the friction terms out of the expression (faster code when both
    Coulomb forces are zero).
    """
    return plant_rhs(x, u, p, friction_forces(x, p, coulomb_velocity) if friction else None)


def twin_plant_step(T_s: float, substeps: int, coulomb_velocity: float,
                    friction: bool = True) -> ca.Function:
    """``twin_plant_step: (x[4], u, theta_twin[15]) -> x_next[4]``: ZOH over T_s, RK4 substeps."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    th = ca.SX.sym("theta", N_THETA)
    p = _Params(th)
    xn = rk4(lambda xx, uu: twin_rhs(xx, uu, p, coulomb_velocity, friction), x, u, T_s / substeps, substeps)
    return ca.Function("twin_plant_step", [x, u, th], [xn], ["x", "u", "theta"], ["x_next"])


def twin_theta(cfg, K_s=None, m_jc=None, B_eq=None, B_eqjc=None) -> np.ndarray:
    """The simulated plant's ``theta_twin``: config values times the ``[twin].mismatch_*``
    factors (or times the factors given here), plus the Coulomb forces."""
    given = {"K_s": K_s, "m_jc": m_jc, "B_eq": B_eq, "B_eqjc": B_eqjc}
    sc = Scenario.from_twin(cfg)
    sc = sc.replace(mismatch=tuple((n, given[n] if given[n] is not None else f) for n, f in sc.mismatch))
    return sc.plant_theta(cfg)


def linear_step_matrices(T_s: float, substeps: int) -> ca.Function:
    """``theta[13] -> (Ad[4x4], Bd[4])`` with ``x_next = Ad x + Bd u``: the friction-free
    plant's RK4 map over one sample, :func:`lfjc.model.plant_step_affine`. Evaluated once per
    run, it replaces ~450 operations per sample by a 4x4 product."""
    return plant_step_affine(T_s, substeps)


def _scenario(cfg, scenario) -> Scenario:
    return Scenario.from_twin(cfg) if scenario is None else scenario


def twin_options(cfg, scenario=None, plant=None):
    """The :class:`lfjc.sim.loop.LoopOptions` of the twin: the scenario's, with at least one held
    command in the state (the twin's state layout ``[x, z, zf, c_prev, ...]``)."""
    sc = _scenario(cfg, scenario)
    return options_for(sc, plant=plant, n_hold=max(1, math.ceil(sc.delay)), name="twin_sample")


def twin_sample_function(cfg, law: ControllerLaw, scenario=None, plant=None) -> ca.Function:
    """One sample of the twin as a CasADi Function (:func:`lfjc.sim.loop.loop_sample`).

    ``twin_sample: (s, ref[5], p, plant, noise[2][, dist[3]]) -> (s_next, log)`` with
    ``s = [x(4), z(nz), zf(4), c_prev, ...]`` and ``log = [x(4), y(4), u, diag(nd)]``; ``noise`` is
    the position noise of this sample in metres (already scaled by ``noise_std``); ``u`` in the
    log is the voltage applied to the plant at this sample; ``dist`` (scenarios with a
    disturbance) the cart force, joint-cart force and voltage offset. ``plant`` is
    :func:`lfjc.sim.loop.plant_parameters` of ``theta_twin``: the coefficient vector of
    :class:`ContinuousPlant` when the twin has friction, otherwise ``[vec(Ad), Bd]`` (20) of
    :func:`linear_step_matrices`; :meth:`TwinLoop.plant_inputs` converts ``theta_twin`` to either.
    """
    return loop_sample(cfg, law, twin_options(cfg, scenario, plant))


def has_friction(cfg, scenario=None) -> bool:
    """Whether the twin's plant carries friction terms (a Coulomb force > 0)."""
    return _scenario(cfg, scenario).friction


def twin_tag(cfg, law: ControllerLaw, scenario=None) -> str:
    """A name fragment for the compiled structure (quantization, delay, friction, disturbance)."""
    sc = _scenario(cfg, scenario)
    d = f"{int(sc.delay)}" if sc.delay == int(sc.delay) else "".join(
        ch if ch.isalnum() else "p" for ch in repr(sc.delay))
    tag = f"{law.name}_q{int(sc.quantization)}_d{d}_f{int(sc.friction)}_{law.nz}"
    if sc.sensor != "rig":
        tag += f"_{sc.sensor}"
    return tag + ("_w" if sc.has_disturbance else "")


class TwinLoop:
    """A compiled twin closed loop for one controller structure, config and scenario
    (default: the config's ``[twin]``).

    ``batch`` independent plants are simulated per compiled call (Monte Carlo); the
    reference, the gains and the disturbance are shared by the batch, ``theta`` and the noise
    are per plant.
    """

    def __init__(self, cfg, law: ControllerLaw, batch: int = 1, backend: str | None = None, scenario=None):
        if batch < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.cfg, self.law, self.batch = cfg, law, batch
        self.scenario = _scenario(cfg, scenario)
        self.opts = twin_options(cfg, self.scenario)
        self.T_s = cfg.sampling.T_s
        self._vf_init, _ = velocity_filter(cfg.velocity_filter, self.T_s)
        sample = loop_sample(cfg, law, self.opts)
        self.sample = sample
        self.ns = sample.size1_in(0)
        self.nlog = sample.size1_out(1)
        self._dist = self.opts.disturbance
        acc = sample.mapaccum("twin_chunk_acc", CHUNK, [0], [0])
        S0 = ca.MX.sym("s0", self.ns)
        R = ca.MX.sym("ref", 5, CHUNK)
        P = ca.MX.sym("p", law.n_p)
        self.n_plant = sample.size1_in(3)
        self._friction = self.scenario.friction
        self._coef = plant_parameters(cfg, self.opts)
        TH = ca.MX.sym("theta", self.n_plant)
        W = ca.MX.sym("noise", 2, CHUNK)
        ins = [S0, R, P, TH, W]
        if self._dist:
            ins.append(ca.MX.sym("dist", 3, CHUNK))
        S, L = acc(*ins)
        chunk = ca.Function("twin_chunk", ins, [ca.densify(S[:, -1]), ca.densify(L)])
        tag = twin_tag(cfg, law, self.scenario)
        if batch > 1:
            mapped = chunk.map("twin_chunk_map", "serial", batch, [1, 2] + ([5] if self._dist else []), [])
            insb = [ca.MX.sym("s0", self.ns, batch), R, P, ca.MX.sym("theta", self.n_plant, batch),
                    ca.MX.sym("noise", 2, CHUNK * batch)] + ins[5:]
            chunk = ca.Function(f"twin_batch{batch}_{tag}", insb, list(mapped(*insb)))
        else:
            chunk = ca.Function(f"twin_chunk_{tag}", ins, [ca.densify(S[:, -1]), ca.densify(L)])
        self.chunk_function = chunk
        self._backend = backend
        self._native = native(chunk, backend)

    def plant_inputs(self, thetas: np.ndarray) -> np.ndarray:
        """The compiled loop's plant input per ``theta_twin`` row (:func:`lfjc.sim.loop.plant_parameters`):
        the coefficient vector with friction, else ``[vec(Ad), Bd]`` of the sampled plant."""
        thetas = np.atleast_2d(thetas)
        out = np.empty((thetas.shape[0], self.n_plant))
        for i, th in enumerate(thetas):
            out[i] = np.array(self._coef(th)).ravel()
        return out

    def native_copy(self):
        """Another handle on the same compiled chunk (own work arrays: one per thread)."""
        if isinstance(self._native, NativeFunction):  # reuse the library, skip code generation
            return NativeFunction(self.chunk_function, Path(self._native._lib._name))
        return native(self.chunk_function, self._backend)

    def initial_state(self, x0, ref0, p, noise0=(0.0, 0.0)) -> np.ndarray:
        """Loop state at rest at ``x0``: filter at rest at the first measured positions."""
        return initial_state(self.cfg, self.law, self.opts, x0, ref0, p, noise0, vf_init=self._vf_init)

    def noise(self, n: int, runs: int = 1, seed: int | None = None) -> np.ndarray:
        """Position noise, shape (runs, n, 2), in metres, from the scenario's ``noise_std`` and seed."""
        std = self.scenario.noise_std
        if std == 0:
            return np.zeros((runs, n, 2))
        rng = np.random.default_rng(self.scenario.noise_seed if seed is None else seed)
        return std * rng.standard_normal((runs, n, 2))

    def run_batch(self, refs: np.ndarray, thetas: np.ndarray, p=None, noise=None, handle=None,
                  x0=None, disturbance=None) -> np.ndarray:
        """Simulate ``len(thetas)`` plants (at most ``batch``) over ``refs`` (N, 5).

        Returns the logs, shape (runs, N, nlog) with rows ``[x(4), y(4), u, diag]``.
        ``noise``: (runs, N, 2) metres or None (from the scenario). ``disturbance``: (N, 3)
        or None (the scenario's, sampled at ``t_k = k T_s``).
        """
        thetas = np.atleast_2d(np.asarray(thetas, float))
        runs = thetas.shape[0]
        if runs > self.batch or thetas.shape[1] != N_THETA:
            raise ValueError(f"expected at most {self.batch} theta vectors of {N_THETA}, got {thetas.shape}")
        n = refs.shape[0]
        p = np.ascontiguousarray(self.law.p if p is None else p, float)
        noise = self.noise(n, runs) if noise is None else np.asarray(noise, float)
        x0 = np.zeros(4) if x0 is None else np.asarray(x0, float)
        B = self.batch
        n_chunks = -(-n // CHUNK)
        padded = np.empty((n_chunks * CHUNK, 5))
        padded[:n] = refs
        padded[n:] = refs[-1]
        W = np.zeros((B, n_chunks * CHUNK, 2))
        W[:runs, :n] = noise
        if self._dist:
            if disturbance is None:
                disturbance = self.scenario.disturbance_samples(np.arange(n) * self.T_s)
            D = np.zeros((n_chunks * CHUNK, 3))
            D[:n] = disturbance
            D[n:] = D[n - 1]
        TH = np.empty((B, self.n_plant))
        TH[:runs] = self.plant_inputs(thetas)
        TH[runs:] = TH[0]  # idle slots of the batch repeat a valid plant
        s = np.empty((B, self.ns))
        for b in range(B):
            s[b] = self.initial_state(x0, refs[0], p, W[b, 0])
        log = np.empty((n_chunks, B, CHUNK, self.nlog))
        s_next = np.empty_like(s)
        handle = handle or self._native
        for c in range(n_chunks):
            rows = slice(c * CHUNK, (c + 1) * CHUNK)
            Wc = np.ascontiguousarray(W[:, rows])
            ins = [s, padded[rows], p, TH, Wc]
            if self._dist:
                ins.append(np.ascontiguousarray(D[rows]))
            handle.call(ins, [s_next, log[c]])
            s, s_next = s_next, s
        out = log.transpose(1, 0, 2, 3).reshape(B, n_chunks * CHUNK, self.nlog)
        return out[:runs, :n]

    def run_refs(self, refs: np.ndarray, theta=None, p=None, noise=None, x0=None, disturbance=None) -> SimResult:
        """One twin run over reference samples (N, 5); ``theta`` defaults to the scenario's plant
        (:meth:`lfjc.sim.scenario.Scenario.plant_theta`, for ``[twin]`` :func:`twin_theta`)."""
        theta = self.scenario.plant_theta(self.cfg) if theta is None else np.asarray(theta, float)
        nz = None if noise is None else np.asarray(noise, float)[None]
        log = self.run_batch(refs, theta[None], p=p, noise=nz, x0=x0, disturbance=disturbance)[0]
        t = np.arange(refs.shape[0]) * self.T_s
        return SimResult(t, refs, log[:, :4], log[:, 4:8], log[:, 8], log[:, 9:], self.law.diag_names,
                         self.law.name, "twin", self.T_s, scenario=self.scenario.metadata())

    def run(self, reference: str, duration: float | None = None, theta=None, p=None, frequency=None,
            amplitude=None) -> SimResult:
        return self.run_refs(run_references(self.cfg, reference, duration, frequency, amplitude), theta=theta, p=p)


def default_twin_overlay():
    """``configs/twin_rig.toml`` of the project (else the packaged one): a rig-like set of twin options."""
    from lfjc.core.project import config_file
    return config_file("twin_rig.toml")


def apply_twin_overlay(cfg, path):
    """``cfg`` with its ``[twin]`` section updated from a TOML file holding only a ``[twin]``
    table (keys left out keep ``cfg``'s values), validated like the config itself.

    Raises :class:`lfjc.core.config.ConfigError` with a one-line message.
    """
    import dataclasses
    from pathlib import Path

    from lfjc.core.config import ConfigError, TwinParams, build_section, read_toml

    p = Path(path)
    data = read_toml(p)
    extra = [k for k in data if k != "twin"]
    if extra:
        raise ConfigError(f"{p}: [{extra[0]}]: a twin overlay holds only a [twin] table")
    if "twin" not in data:
        raise ConfigError(f"{p}: [twin]: missing section")
    merged = dataclasses.asdict(cfg.twin)
    merged.update(data["twin"])
    sec = build_section("twin", TwinParams, merged, str(p))
    return cfg.replace("twin", **dataclasses.asdict(sec))
