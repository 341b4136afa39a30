"""The measurement and actuation path as on the rig: encoder quantization, the filtered
derivative, the voltage clamp and the DAC.

Quanser's IP02 labs estimate velocities with ``wc^2 s / (s^2 + 2 zeta wc s + wc^2)``
(zeta = 0.9, wc = 2 pi 50 rad/s). It is discretized by Tustin at T_s and wrapped as the
CasADi Function ``vfilter_step`` for both carts, so the simulator and the generated C run
the same filter. Its matrices and rest state are computed in extended precision and rounded
once to double (:mod:`lfjc.model.extended`), so the generated C is the same on every CPU.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from lfjc.model import extended

NZ = 4  # two filter states per cart


def _filter_matrices_ext(cutoff_hz: float, zeta: float, T_s: float):
    """:func:`filter_matrices` and the rest state per unit position, not rounded (in the
    precision of the enclosing ``extended.precision`` block)."""
    wc = 2 * extended.pi() * extended.num(cutoff_hz)
    z = extended.num(zeta)
    zero, one = extended.num(0), extended.num(1)
    A = [[zero, one], [-wc**2, -2 * z * wc]]
    B = [[zero], [one]]
    C = [[zero, wc**2]]
    D = [[zero]]
    Ad, Bd, Cd, Dd = extended.tustin(A, B, C, D, extended.num(T_s))
    # At rest the continuous states are xi = (p / wc^2, 0). Tustin keeps the DC gain, and the
    # discrete steady state for a constant input solves z = Ad z + Bd p.
    ss = extended.solve(extended.sub(extended.eye(2), Ad), Bd)
    return (Ad, Bd, Cd, Dd), ss


def filter_matrices(cutoff_hz: float, zeta: float, T_s: float):
    """Discrete ``(Ad, Bd, Cd, Dd)`` of one cart's filtered derivative (Tustin), numpy arrays.

    Continuous realisation: xi1' = xi2, xi2' = -wc^2 xi1 - 2 zeta wc xi2 + p, v = wc^2 xi2.
    """
    with extended.precision():
        mats, _ = _filter_matrices_ext(cutoff_hz, zeta, T_s)
        return tuple(extended.to_double(M) for M in mats)


def velocity_filter(vf, T_s: float):
    """:func:`vfilter_functions` of a ``[velocity_filter]`` section (``vf.cutoff_hz``,
    ``vf.zeta``: :class:`lfjc.core.config.VelocityFilterParams`) at the sample time ``T_s``."""
    return vfilter_functions(vf.cutoff_hz, vf.zeta, T_s)


def vfilter_functions(cutoff_hz: float, zeta: float, T_s: float):
    """``(vfilter_init, vfilter_step)`` CasADi Functions for both carts.

    ``vfilter_init: pos[2] -> z[4]`` is the filter at rest at ``pos`` (estimate 0);
    ``vfilter_step: (pos[2], z[4]) -> (vel[2], z_next[4])``.
    """
    with extended.precision():
        mats, ss = _filter_matrices_ext(cutoff_hz, zeta, T_s)
        Ad, Bd, Cd, Dd = (extended.to_double(M) for M in mats)
        ss = extended.to_double(ss).ravel()
    pos = ca.SX.sym("pos", 2)
    z = ca.SX.sym("z", NZ)
    vel, zn = [], []
    for k in range(2):
        zk = z[2 * k: 2 * k + 2]
        vel.append(ca.mtimes(ca.DM(Cd), zk) + float(Dd[0, 0]) * pos[k])
        zn.append(ca.mtimes(ca.DM(Ad), zk) + ca.DM(Bd) * pos[k])
    step = ca.Function("vfilter_step", [pos, z], [ca.vertcat(*vel), ca.vertcat(*zn)],
                       ["pos", "z"], ["vel", "z_next"])
    z0 = ca.vertcat(ss[0] * pos[0], ss[1] * pos[0], ss[0] * pos[1], ss[1] * pos[1])
    init = ca.Function("vfilter_init", [pos], [z0], ["pos"], ["z"])
    return init, step


def _floor(v):
    return np.floor(v) if isinstance(v, (np.ndarray, float, int, np.floating)) else ca.floor(v)


def encoder_counts(x_pos, m_per_count: float):
    """The encoder's count for a position: ``round(x / m_per_count)`` as ``floor(. + 0.5)``
    (numpy arrays or CasADi expressions; emitted as ``lfjc_encoder_counts`` for the
    virtual cart)."""
    return _floor(x_pos / m_per_count + 0.5)


def quantize_positions(x_pos, m_per_count: float):
    """Positions seen through an encoder: ``m_per_count * round(x / m_per_count)``
    (numpy arrays or CasADi expressions)."""
    return m_per_count * encoder_counts(x_pos, m_per_count)


def saturate(u, limit: float):
    """The voltage clamp ``min(max(u, -limit), limit)`` of the loop (CasADi expressions)."""
    return ca.fmin(ca.fmax(u, -limit), limit)


def quantize_voltage(u, dac_bits: int, dac_range: float):
    """The DAC's output for a command ``u`` already inside ``+/- dac_range``."""
    lsb = 2 * dac_range / 2**dac_bits
    return lsb * _floor(u / lsb + 0.5)
