"""The loop of :mod:`lfjc.analysis.loop` simulated sample by sample (the margins' time-domain
checks: limit cycles, the loop at a gain or delay), with the clamp."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from lfjc.derive import ControllerLaw
from lfjc.model import plant_step
from lfjc.model.sensor import saturate as clamp
from lfjc.model.sensor import velocity_filter
from lfjc.analysis.loop import SENSORS

# ---------------------------------------------------------------- the same loop, simulated

def closed_loop_sample(cfg, law: ControllerLaw, sensor: str = "ideal", delay: float = 0.0,
                       gain: float = 1.0, saturate: bool = True) -> ca.Function:
    """One sample of the closed loop with ``delay`` samples of computation delay, built from the
    simulator's Functions (``plant_step`` RK4, the velocity filter, ``law.step``), nonlinear:
    the controller's own nonlinearities and the voltage limit (``saturate``) are kept, the
    encoder is ideal (quantization is the unity gain of the linear analysis).

    ``cl_sample: (s, ref[5], p) -> s_next`` with ``s = [x(4), zf(4 rig / 0), z(nz), c_{k-1..k-m}]``;
    the command is ``gain`` times the controller's. :func:`closed_loop_state0` is a rest state.
    """
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor path {sensor!r}; expected one of {', '.join(SENSORS)}")
    T, sub = cfg.sampling.T_s, cfg.sampling.rk4_substeps
    n = int(math.floor(delay + 1e-12))
    f = delay - n
    f = 0.0 if f < 1e-12 else f
    m = n + (1 if f > 0 else 0)
    nf = 4 if sensor == "rig" else 0
    s = ca.SX.sym("s", 4 + nf + law.nz + m)
    ref = ca.SX.sym("ref", 5)
    p = ca.SX.sym("p", law.n_p)
    x, zf, z, buf = s[:4], s[4:4 + nf], s[4 + nf:4 + nf + law.nz], s[4 + nf + law.nz:]
    if sensor == "rig":
        vf = cfg.velocity_filter
        _, vf_step = velocity_filter(vf, T)
        vel, zf_next = vf_step(x[:2], zf)
        y = ca.vertcat(x[:2], vel)
    else:
        y, zf_next = x, zf
    c, z_next, _ = law.step(y, ref, z, p)
    c = gain * c
    if saturate:
        lim = cfg.limits.voltage_limit
        c = clamp(c, lim)
    hist = [c] + [buf[j] for j in range(m)]  # hist[j] = c_{k-j}
    if f == 0:
        x_next = plant_step(cfg, T, sub)(x, hist[n])
    else:
        x_mid = plant_step(cfg, f * T, sub)(x, hist[n + 1])
        x_next = plant_step(cfg, (1 - f) * T, sub)(x_mid, hist[n])
    buf_next = ca.vertcat(*hist[:m]) if m else ca.SX(0, 1)
    return ca.Function("cl_sample", [s, ref, p], [ca.vertcat(x_next, zf_next, z_next, buf_next)],
                       ["s", "ref", "p"], ["s_next"])


def closed_loop_state0(cfg, law: ControllerLaw, sensor: str, delay: float, x0=None, p=None) -> np.ndarray:
    """Rest state of :func:`closed_loop_sample` with the plant at ``x0`` (filter at rest there)."""
    x0 = np.zeros(4) if x0 is None else np.asarray(x0, float)
    p = law.p if p is None else np.asarray(p, float)
    n = int(math.floor(delay + 1e-12))
    m = n + (1 if delay - n > 1e-12 else 0)
    parts = [x0]
    if sensor == "rig":
        vf = cfg.velocity_filter
        vf_init, _ = velocity_filter(vf, cfg.sampling.T_s)
        parts.append(np.array(vf_init(x0[:2])).ravel())
    y0 = np.concatenate([x0[:2], [0.0, 0.0]]) if sensor == "rig" else x0
    parts.append(np.array(law.init(y0, np.zeros(5), p)).ravel())
    parts.append(np.zeros(m))
    return np.concatenate(parts)


def closed_loop_jacobian(cfg, law: ControllerLaw, sensor: str, delay: float, gain: float = 1.0, p=None):
    """``ds_next/ds`` of :func:`closed_loop_sample` at rest (CasADi Jacobian), and the indices
    of the states on a cycle with the plant (:func:`lfjc.sim.diffsim.feedback_states`)."""
    from lfjc.sim.diffsim import feedback_states
    fn = closed_loop_sample(cfg, law, sensor, delay, gain)
    p = law.p if p is None else np.asarray(p, float)
    s = ca.SX.sym("s", fn.size1_in(0))
    J = ca.Function("cl_jac", [s], [ca.densify(ca.jacobian(fn(s, ca.DM.zeros(5), ca.DM(p)), s))])
    A = np.array(J(closed_loop_state0(cfg, law, sensor, delay, p=p)))
    return A, feedback_states(A)


def simulate_closed_loop(cfg, law: ControllerLaw, sensor: str, delay: float, n: int, x0,
                         gain: float = 1.0, p=None) -> np.ndarray:
    """``n`` samples of :func:`closed_loop_sample` from rest at ``x0`` with a zero reference
    (CasADi's virtual machine, no compilation); returns the plant states, shape (n + 1, 4)."""
    fn = closed_loop_sample(cfg, law, sensor, delay, gain)
    p = law.p if p is None else np.asarray(p, float)
    acc = fn.mapaccum("cl_acc", n, [0], [0])
    s0 = closed_loop_state0(cfg, law, sensor, delay, x0, p)
    S = np.array(acc(s0, ca.DM.zeros(5, n), ca.DM(p)))
    return np.vstack([s0[:4], S[:4].T])


