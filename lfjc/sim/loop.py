"""One sample of the closed loop, the single definition every simulator wraps.

``loop_sample(cfg, law, opts)`` returns one CasADi Function for one sample ``k`` of the
loop (formulation note, "discrete time"; generated-c-api.md, sampling)::

    pos_k  = x_k[:2] (+ n_k)                  rig path: noise input, then encoder counts if
    y_k    = [quant(pos_k), vfilter(pos_k)]     quantization; ideal path: y_k = x_k
    c_k, z_{k+1}, diag_k = controller(y_k, ref_k, z_k, p)
    c_k   <- DAC(sat(c_k))                    the clamp always, the DAC step if quantization
    u     = c_{k-m} from t_k + f T_s          computation delay d = m + f samples (0 <= d <= 2);
            c_{k-m-1} before (f > 0 only)      the RK4 step is split at f T_s
    x_{k+1} = plant(x_k, u + V_d, F_d, theta) plant: nominal, or with smooth Coulomb friction;
                                              disturbance input d_k = [F_cart, F_joint, V_offset]

    loop_sample: (s, ref[5], p, theta[, noise[2]][, dist[3]]) -> (s_next, log)
    s   = [x(4), z(nz), zf(4), c_{k-1}, ..., c_{k-n_hold}]
    log = [x(4), y(4), u, diag(nd)]           u: the command that takes effect in this sample

Every option is an argument (:class:`LoopOptions`); inputs that an option leaves out are not
in the Function's signature, and options left off add no operation, so the simulator
(:mod:`lfjc.sim.simulate`), the twin (:mod:`lfjc.sim.twin`), the differentiable simulation
(:mod:`lfjc.sim.diffsim`) and Monte Carlo (:mod:`lfjc.studies.montecarlo`) run the same expression.

The ``plant`` argument is the simulated plant in one of three forms (:func:`plant_parameters`
maps ``theta_twin = [theta(13), F_C cart, F_C joint cart]`` to it):

* ``"rk4"``: ``theta`` itself (13, or 15 with friction); RK4 of :func:`lfjc.model.plant_rhs`
  with symbolic parameters (differentiable in them; the slowest form);
* ``"affine"``: the RK4 step's exact affine map ``[vec(Phi), Gamma(, vec(Gamma_F))]`` per
  segment (:func:`lfjc.model.plant_step_affine`); no friction;
* ``"coef"``: the continuous ``A, B`` entries that depend on the parameters and the Coulomb
  accelerations (:class:`ContinuousPlant`); RK4 of the same equations with friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lfjc.model import PARAM_NAMES, force_accelerations, plant_rhs, plant_step_affine, plant_step_parametric, rk4
from lfjc.model import smooth_sign
from lfjc.model.delay import MAX_DELAY, delay_inputs, delay_split, segment_durations
from lfjc.model.sensor import NZ as VF_NZ
from lfjc.model.sensor import quantize_positions, quantize_voltage, saturate, velocity_filter

PLANT_FORMS = ("rk4", "affine", "coef")
SENSORS = ("ideal", "rig")
N_DIST = 3
TWIN_PARAM_NAMES = PARAM_NAMES + ("coulomb_c", "coulomb_jc")
N_THETA = len(TWIN_PARAM_NAMES)


@dataclass(frozen=True)
class LoopOptions:
    """The structure of one sample (each option changes the expression, hence the compiled code)."""

    sensor: str = "ideal"          # "ideal": y = x; "rig": encoder positions, filtered velocities
    quantization: bool = False     # encoder counts and DAC step ([hardware]); rig only
    noise: bool = False            # a position-noise input (m, 2 per sample); rig only
    delay: float = 0.0             # computation delay in samples, 0 <= delay <= 2
    n_hold: int | None = None      # held commands in the state (default ceil(delay))
    plant: str = "affine"          # PLANT_FORMS
    friction: bool = False         # smooth Coulomb friction (plant "rk4" or "coef")
    coulomb_velocity: float = 0.002
    disturbance: bool = False      # a disturbance input [F_cart N, F_joint N, V_offset V]
    name: str = "lfjc_loop_sample"

    def __post_init__(self):
        if self.sensor not in SENSORS:
            raise ValueError(f"unknown sensor path {self.sensor!r}; expected one of {', '.join(SENSORS)}")
        if self.plant not in PLANT_FORMS:
            raise ValueError(f"plant must be one of {', '.join(PLANT_FORMS)}, got {self.plant!r}")
        if not 0 <= self.delay <= MAX_DELAY:
            raise ValueError(f"delay must be in [0, {MAX_DELAY:g}] samples, got {self.delay!r}")
        if self.friction and self.plant == "affine":
            raise ValueError("the affine plant form has no friction: use plant 'coef' or 'rk4'")
        if self.n_hold is not None and self.n_hold < math.ceil(self.delay):
            raise ValueError(f"n_hold {self.n_hold} is too small for a delay of {self.delay} samples")

    @property
    def delay_split(self):
        """``(m, f)`` with ``delay = m + f``, m integer, 0 <= f < 1 (:func:`lfjc.model.delay.delay_split`)."""
        return delay_split(self.delay)

    @property
    def holds(self) -> int:
        return math.ceil(self.delay) if self.n_hold is None else self.n_hold

    def segments(self, T_s: float):
        """Durations of the plant's sub-intervals in one sample: ``(T_s,)`` or ``(f T_s, (1-f) T_s)``."""
        return segment_durations(self.delay, T_s)


class ContinuousPlant:
    """``plant_rhs = A x + B u`` with the structure of A, B taken from CasADi Jacobians of
    :func:`lfjc.model.plant_rhs` (independent of ``(x, u)``: checked).

    Entries that are constant (the kinematic ones) are kept as constants; the others, and the
    Coulomb accelerations ``a_f = force_accelerations([F_C, F_C,jc])`` (with ``forces=True``
    also the accelerations per newton ``force_accelerations([1, 1])``), form the per-run
    coefficient vector ``coef = coefficients(theta_twin)``: the parameter algebra once per run.
    """

    def __init__(self, forces: bool = False):
        x = ca.SX.sym("x", 4)
        u = ca.SX.sym("u")
        th = ca.SX.sym("theta", N_THETA)
        p = _Params(th)
        f = plant_rhs(x, u, p)
        A, B = ca.jacobian(f, x), ca.jacobian(f, u)
        xu = ca.vertcat(x, u)
        if ca.depends_on(A, xu) or ca.depends_on(B, xu):
            raise AssertionError("the plant is not linear in (x, u)")
        a_f = force_accelerations(ca.vertcat(p.coulomb_c, p.coulomb_jc), p)[2:]
        extra = [a_f]
        if forces:
            extra.append(force_accelerations(ca.DM.ones(2), p)[2:])
        self.forces = forces
        self.A_sp, self.B_sp = A.sparsity(), B.sparsity()
        entries = ca.vertcat(A.nz[:], B.nz[:])
        self.constant = [bool(entries[i].is_constant()) for i in range(entries.numel())]
        self.values = [float(entries[i]) if c else None for i, c in enumerate(self.constant)]
        free = [entries[i] for i, c in enumerate(self.constant) if not c]
        self.n_free = len(free)
        self.n_coef = len(free) + 2 + (2 if forces else 0)
        self.coefficients = ca.Function("twin_continuous", [th], [ca.vertcat(*free, *extra)], ["theta"], ["coef"])

    def matrices(self, coef):
        """Symbolic ``(A, B, a_f, b_f)`` from a coefficient vector (``b_f`` None without forces)."""
        k, nz = 0, []
        for c, v in zip(self.constant, self.values):
            if c:
                nz.append(v)
            else:
                nz.append(coef[k])
                k += 1
        nA = self.A_sp.nnz()
        A = ca.SX(self.A_sp, ca.vertcat(*nz[:nA]))
        B = ca.SX(self.B_sp, ca.vertcat(*nz[nA:]))
        return A, B, coef[k:k + 2], (coef[k + 2:k + 4] if self.forces else None)


class _Params:
    def __init__(self, theta):
        for i, n in enumerate(TWIN_PARAM_NAMES[:theta.numel()]):
            setattr(self, n, theta[i])


def friction_forces(x, p, coulomb_velocity: float):
    """Coulomb friction as generalized forces on the two carts (N): ``-F_C sgn(v)`` with the
    smooth sign of :func:`lfjc.model.smooth_sign`."""
    return -ca.vertcat(p.coulomb_c * smooth_sign(x[2], coulomb_velocity),
                       p.coulomb_jc * smooth_sign(x[3], coulomb_velocity))


def plant_size(opts: LoopOptions) -> int:
    """Length of the ``plant`` argument of :func:`loop_sample`."""
    n_seg = len(opts.segments(1.0))
    if opts.plant == "rk4":
        return N_THETA if opts.friction else len(PARAM_NAMES)
    if opts.plant == "affine":
        return n_seg * (20 + (8 if opts.disturbance else 0))
    return ContinuousPlant(opts.disturbance).n_coef


def plant_parameters(cfg, opts: LoopOptions) -> ca.Function:
    """``loop_plant: theta_twin[15] -> plant[plant_size(opts)]``: the ``plant`` argument of
    :func:`loop_sample` for a simulated plant (parameters, Coulomb forces). SX, so it can be
    evaluated numerically once per run or composed symbolically (differentiable simulation)."""
    th = ca.SX.sym("theta", N_THETA)
    T_s, n_sub = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    if opts.plant == "rk4":
        out = th if opts.friction else th[:len(PARAM_NAMES)]
    elif opts.plant == "coef":
        out = ContinuousPlant(opts.disturbance).coefficients(th)
    else:
        parts = []
        for h in opts.segments(T_s):
            mats = plant_step_affine(h, n_sub, forces=opts.disturbance)(th[:len(PARAM_NAMES)])
            parts += [ca.vec(m) for m in mats]
        out = ca.vertcat(*parts)
    return ca.Function("loop_plant", [th], [out], ["theta"], ["plant"])


def _advance(cfg, opts: LoopOptions, x, inputs, theta, dist):
    """The plant over one sample: ``inputs = [(u, duration), ...]`` per segment."""
    n_sub = cfg.sampling.rk4_substeps
    v_off = dist[2] if dist is not None else None
    F = dist[:2] if dist is not None else None
    if opts.plant == "affine":
        k = 0
        for u, _ in inputs:
            Phi, Gamma = ca.reshape(theta[k:k + 16], 4, 4), theta[k + 16:k + 20]
            k += 20
            if dist is None:
                x = ca.mtimes(Phi, x) + Gamma * u
            else:
                G_F = ca.reshape(theta[k:k + 8], 4, 2)
                k += 8
                x = ca.mtimes(Phi, x) + Gamma * (u + v_off) + ca.mtimes(G_F, F)
        return x
    if opts.plant == "rk4":
        if not opts.friction and dist is None and len(inputs) == 1:
            # the model's sampled plant itself (with its common-subexpression elimination)
            return plant_step_parametric(inputs[0][1], n_sub)(x, inputs[0][0], theta)
        p = _Params(theta)
        for u, h in inputs:
            def f(xx, uu):
                forces = friction_forces(xx, p, opts.coulomb_velocity) if opts.friction else None
                if F is not None:
                    forces = F if forces is None else forces + F
                return plant_rhs(xx, uu, p, forces)
            x = rk4(f, x, u if v_off is None else u + v_off, h / n_sub, n_sub)
        return x
    cont = ContinuousPlant(opts.disturbance)
    A, B, a_f, b_f = cont.matrices(theta)
    v_s = opts.coulomb_velocity
    for u, h in inputs:
        Bu = ca.mtimes(B, u if v_off is None else u + v_off)
        if b_f is not None:
            Bu = Bu + ca.vertcat(0, 0, b_f[0] * F[0], b_f[1] * F[1])

        def f(xx, _uu, A=A, Bu=Bu):
            if not opts.friction:
                return ca.mtimes(A, xx) + Bu
            fr = ca.vertcat(0, 0, a_f[0] * smooth_sign(xx[2], v_s), a_f[1] * smooth_sign(xx[3], v_s))
            return ca.mtimes(A, xx) + Bu - fr
        x = rk4(f, x, None, h / n_sub, n_sub)
    return x


def loop_sample(cfg, law, opts: LoopOptions) -> ca.Function:
    """One sample of the closed loop as a CasADi Function (see the module doc)."""
    if opts.sensor == "ideal" and opts.quantization:
        raise ValueError("quantization needs the rig sensor path")
    T_s = cfg.sampling.T_s
    _, vf_step = velocity_filter(cfg.velocity_filter, T_s)
    nz, nh = law.nz, opts.holds
    s = ca.SX.sym("s", 4 + nz + VF_NZ + nh)
    ref = ca.SX.sym("ref", 5)
    p = ca.SX.sym("p", law.n_p)
    theta = ca.SX.sym("theta" if opts.plant == "rk4" else "plant", plant_size(opts))
    noise = ca.SX.sym("noise", 2) if opts.noise else None
    dist = ca.SX.sym("dist", N_DIST) if opts.disturbance else None
    x, z, zf, held = s[:4], s[4:4 + nz], s[4 + nz:4 + nz + VF_NZ], s[4 + nz + VF_NZ:]
    hw = cfg.hardware
    if opts.sensor == "ideal":
        y, zf_next = x, zf
    else:
        pos = x[:2] + noise if noise is not None else x[:2]
        if opts.quantization:
            pos = quantize_positions(pos, hw.encoder_m_per_count)
        vel, zf_next = vf_step(pos, zf)
        y = ca.vertcat(pos, vel)
    c, z_next, diag = law.step(y, ref, z, p)
    c = saturate(c, cfg.limits.voltage_limit)
    if opts.quantization:
        c = quantize_voltage(c, hw.dac_bits, hw.dac_range)
    history = [c] + [held[i] for i in range(nh)]      # history[j] = c_{k-j}
    inputs = delay_inputs(history, opts.delay, T_s)  # [(u, duration), ...]; the last is c_{k-m}
    x_next = _advance(cfg, opts, x, inputs, theta, dist)
    log = ca.vertcat(x, y, inputs[-1][0], diag)
    args, names = [s, ref, p, theta], ["s", "ref", "p", "theta"]
    if noise is not None:
        args.append(noise)
        names.append("noise")
    if dist is not None:
        args.append(dist)
        names.append("dist")
    s_next = ca.vertcat(x_next, z_next, zf_next, *history[:nh])
    return ca.Function(opts.name, args, [s_next, log], names, ["s_next", "log"])


def initial_state(cfg, law, opts: LoopOptions, x0, ref0, p, noise0=(0.0, 0.0), vf_init=None) -> np.ndarray:
    """Loop state at rest at ``x0``: on the rig path the velocity filter at rest at the first
    measured positions and the controller started from them with zero velocity; no command held."""
    x0 = np.asarray(x0, float)
    if opts.sensor == "ideal":
        y0 = x0
        zf0 = np.zeros(VF_NZ)
    else:
        pos = x0[:2] + np.asarray(noise0, float) if opts.noise else x0[:2]
        if opts.quantization:
            pos = quantize_positions(pos, cfg.hardware.encoder_m_per_count)
        y0 = np.concatenate([pos, [0.0, 0.0]])
        if vf_init is None:
            vf_init, _ = velocity_filter(cfg.velocity_filter, cfg.sampling.T_s)
        zf0 = np.array(vf_init(pos)).ravel()
    z0 = np.array(law.init(y0, ref0, p)).ravel()
    return np.concatenate([x0, z0, zf0, np.zeros(opts.holds)])


def options_for(scenario, plant: str | None = None, n_hold: int | None = None, name: str = "twin_sample",
                noise: bool = True) -> LoopOptions:
    """The loop structure of a :class:`lfjc.sim.scenario.Scenario` (``plant`` default: ``"coef"``
    with friction, else ``"affine"``)."""
    if plant is None:
        plant = "coef" if scenario.friction else "affine"
    return LoopOptions(sensor=scenario.sensor, quantization=scenario.quantization, noise=noise,
                       delay=scenario.delay, n_hold=n_hold, plant=plant, friction=scenario.friction,
                       coulomb_velocity=scenario.coulomb_velocity, disturbance=scenario.has_disturbance,
                       name=name)


def apply_position_limit(result, limit: float):
    """The run as the firmware harness ends it: at the first sample whose measured position
    (``y``) exceeds ``limit`` in magnitude the supervisor writes 0 V and stops (exit reason
    ``position_limit``). Returns ``result`` truncated after that sample with ``u = 0`` there
    and ``stop_step`` / ``exit_reason`` set; unchanged (``exit_reason = "completed"``) if the
    limit is never exceeded."""
    import dataclasses
    over = np.flatnonzero(np.any(np.abs(result.y[:, :2]) > limit, axis=1))
    if over.size == 0:
        return dataclasses.replace(result, exit_reason="completed", stop_step=None)
    k = int(over[0])
    u = result.u[:k + 1].copy()
    u[k] = 0.0
    return dataclasses.replace(result, t=result.t[:k + 1], ref=result.ref[:k + 1], x=result.x[:k + 1],
                               y=result.y[:k + 1], u=u, diag=result.diag[:k + 1],
                               exit_reason="position_limit", stop_step=k)
