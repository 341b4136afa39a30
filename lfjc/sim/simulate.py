"""Fixed-step closed-loop simulation built from CasADi Functions and run compiled.

One sample of the nominal loop is :func:`lfjc.sim.loop.loop_sample` (formulation note,
"discrete time"; generated-c-api.md, sampling) without delay, noise, friction or disturbance:

    y_k  = sensor(x_k)                         ideal: x_k; rig: encoder-quantized positions,
                                               velocities from the filtered derivative
    u_k, z_{k+1}, diag_k = controller(y_k, ref_k, z_k, p)
    u_k <- sat(u_k) (and DAC-quantized on the rig)
    x_{k+1} = plant_step(x_k, u_k, theta)      ZOH over T_s, RK4 substeps

The sample Function is accumulated with ``mapaccum`` over a chunk of samples, code-generated
and compiled once per structure (cached on disk by the hash of its C source), and called
chunk by chunk: no Python loop per step. Gains ``p`` and plant parameters ``theta`` are
inputs, so sweeps and Monte Carlo reuse one compiled library. Scenarios (delay, friction,
disturbances, ...) run through :class:`lfjc.sim.twin.TwinLoop`, which wraps the same sample.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lfjc.core import log_schema
from lfjc.derive import ControllerLaw
from lfjc.sim.loop import LoopOptions, apply_position_limit, initial_state, loop_sample
from lfjc.model import param_vector, plant_step_affine
from lfjc.model.sensor import velocity_filter
from lfjc.core.native import NativeFunction, _compiler, compile_function
from lfjc.signals.reference import reference_samples

SENSORS = ("ideal", "rig")
CHUNK = 1000
LOG_STATE = log_schema.TRUE_STATE   # true state (lfjc.core.log_schema)
LOG_MEAS = log_schema.MEASURED      # what the controller measured


class _VMFunction:
    """Same call convention as :class:`NativeFunction`, evaluated by CasADi's virtual machine."""

    def __init__(self, fn: ca.Function):
        self.fn = fn

    def call(self, inputs, outputs) -> None:
        args = [ca.DM(a.reshape(self.fn.size_in(i)[::-1]).T) for i, a in enumerate(inputs)]
        res = self.fn.call(args)
        for i, a in enumerate(outputs):
            a[...] = res[i].full().T.reshape(a.shape)


def native(fn: ca.Function, backend: str | None = None):
    """``fn`` compiled (``backend='compiled'``, the default, or ``$LFJC_SIM_BACKEND``), or run
    by CasADi's virtual machine (``'vm'``, or when no C compiler is found)."""
    backend = backend or os.environ.get("LFJC_SIM_BACKEND", "compiled")
    if backend not in ("compiled", "vm"):
        raise ValueError(f"LFJC_SIM_BACKEND must be 'compiled' or 'vm', got {backend!r}")
    if backend == "vm" or _compiler() is None:
        return _VMFunction(fn)
    return NativeFunction(fn, compile_function(fn))


@dataclass
class SimResult:
    t: np.ndarray          # (N,) s
    ref: np.ndarray        # (N, 5) r and derivatives
    x: np.ndarray          # (N, 4) true state at t
    y: np.ndarray          # (N, 4) what the controller saw
    u: np.ndarray          # (N,) V applied
    diag: np.ndarray       # (N, nd)
    diag_names: tuple
    controller: str
    sensor: str
    T_s: float
    exit_reason: str = "completed"   # or "position_limit" (see lfjc.sim.loop.apply_position_limit)
    stop_step: int | None = None     # the sample at which the run was stopped
    scenario: dict | None = None     # lfjc.sim.scenario.Scenario.metadata() of the run

    def stopped_at_limit(self, limit: float) -> "SimResult":
        """This run ended as the harness ends it at the position limit."""
        return apply_position_limit(self, limit)

    def columns(self):
        """Named columns in the simulated layout of :mod:`lfjc.core.log_schema`
        (``t,r,x_c,x_jc,v_c,v_jc,u,y_x_c,y_x_jc,y_v_c,y_v_jc,diag...``)."""
        cols = {"t": self.t, "r": self.ref[:, 0]}
        for i, n in enumerate(LOG_STATE):
            cols[n] = self.x[:, i]
        cols["u"] = self.u
        for i, n in enumerate(LOG_MEAS):
            cols[n] = self.y[:, i]
        for i, n in enumerate(self.diag_names):
            cols[n] = self.diag[:, i]
        return cols


def sample_function(cfg, law: ControllerLaw, sensor: str = "ideal", plant: str = "rk4") -> ca.Function:
    """One sample of the nominal closed loop: :func:`lfjc.sim.loop.loop_sample` without delay,
    noise, friction or disturbance (differentiable, code-generatable).

    ``lfjc_sample: (s, ref[5], p, theta) -> (s_next, log)`` with the loop state
    ``s = [x(4), z(nz), zf(4)]`` (plant, controller, velocity filter) and
    ``log = [x(4), y(4), u, diag(nd)]``; the ``rig`` path quantizes positions and voltage.

    ``plant="rk4"``: ``theta`` is the 13 plant parameters and the plant advances by
    ``plant_step_p``. ``plant="affine"``: ``theta`` is ``[vec(Phi); Gamma]`` (20 numbers) of
    :func:`lfjc.model.plant_step_affine`, the same RK4 step written as its exact affine map.
    """
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor path {sensor!r}; expected one of {', '.join(SENSORS)}")
    if plant not in ("rk4", "affine"):
        raise ValueError(f"plant must be 'rk4' or 'affine', got {plant!r}")
    return loop_sample(cfg, law, nominal_options(sensor, plant))


def nominal_options(sensor: str = "ideal", plant: str = "rk4") -> LoopOptions:
    """The :class:`lfjc.sim.loop.LoopOptions` of the simulator's nominal loop."""
    return LoopOptions(sensor=sensor, quantization=sensor == "rig", plant=plant, name="lfjc_sample")


class ClosedLoop:
    """A compiled closed loop for one controller structure, sensor path and config.

    ``run(reference, duration, p=None, theta=None)`` simulates; ``p`` overrides the
    controller's parameters and ``theta`` the plant's (default: those of the config).
    """

    def __init__(self, cfg, law: ControllerLaw, sensor: str = "ideal", backend: str | None = None):
        self.cfg, self.law, self.sensor = cfg, law, sensor
        self.T_s = cfg.sampling.T_s
        self._vf_init, _ = velocity_filter(cfg.velocity_filter, self.T_s)
        self.theta = param_vector(cfg)
        nz, nd = law.nz, law.step.size1_out(2)
        self.nd = nd
        sample = sample_function(cfg, law, sensor, plant="affine")
        self.sample = sample
        acc = sample.mapaccum("lfjc_chunk_acc", CHUNK, [0], [0])
        S0 = ca.MX.sym("s0", sample.size1_in(0))
        R = ca.MX.sym("ref", 5, CHUNK)
        P = ca.MX.sym("p", law.n_p)
        TH = ca.MX.sym("theta", self.theta.size)
        Phi, Gamma = plant_step_affine(self.T_s, cfg.sampling.rk4_substeps)(TH)
        S, L = acc(S0, R, P, ca.vertcat(ca.vec(Phi), Gamma))
        tag = f"{law.name}_{sensor}_{nz}_{nd}"
        chunk = ca.Function(f"lfjc_chunk_{tag}", [S0, R, P, TH], [ca.densify(S[:, -1]), ca.densify(L)])
        self.chunk_function = chunk
        self._chunk = native(chunk, backend)
        self._nlog = sample.size1_out(1)
        self.nz = nz

    def initial_state(self, x0, ref0, p):
        return initial_state(self.cfg, self.law, nominal_options(self.sensor), x0, ref0, p,
                             vf_init=self._vf_init)

    def run_refs(self, refs: np.ndarray, p=None, theta=None, x0=None) -> SimResult:
        """Simulate over the given reference samples, shape (N, 5)."""
        n = refs.shape[0]
        p = self.law.p if p is None else np.asarray(p, float)
        theta = self.theta if theta is None else np.asarray(theta, float)
        x0 = np.zeros(4) if x0 is None else x0
        s = self.initial_state(x0, refs[0], p)
        n_chunks = -(-n // CHUNK)
        padded = np.empty((n_chunks * CHUNK, 5))
        padded[:n] = refs
        padded[n:] = refs[-1]
        log = np.empty((n_chunks * CHUNK, self._nlog))
        p = np.ascontiguousarray(p, float)
        theta = np.ascontiguousarray(theta, float)
        s_next = np.empty_like(s)
        for c in range(n_chunks):
            rows = slice(c * CHUNK, (c + 1) * CHUNK)
            self._chunk.call([s, padded[rows], p, theta], [s_next, log[rows]])
            s, s_next = s_next, s
        log = log[:n]
        t = np.arange(n) * self.T_s
        return SimResult(t, refs, log[:, :4], log[:, 4:8], log[:, 8], log[:, 9:], self.law.diag_names,
                         self.law.name, self.sensor, self.T_s)

    def run(self, reference: str, duration: float | None = None, frequency=None, amplitude=None,
            p=None, theta=None) -> SimResult:
        return self.run_refs(run_references(self.cfg, reference, duration, frequency, amplitude), p=p, theta=theta)


def run_references(cfg, reference: str, duration: float | None = None, frequency=None, amplitude=None) -> np.ndarray:
    """The reference samples of a run of ``duration`` (default: the config's) at the config's
    T_s, frequency, amplitude and offset unless given: what every simulator's ``run`` feeds
    its loop."""
    rc = cfg.reference
    duration = rc.duration if duration is None else duration
    t = np.arange(int(round(duration / cfg.sampling.T_s))) * cfg.sampling.T_s
    return reference_samples(reference, t, rc.frequency if frequency is None else frequency,
                             rc.amplitude if amplitude is None else amplitude, rc.offset)
