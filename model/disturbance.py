"""The disturbance shapes of the scenario suite: a step, a ramp or a pulse at a chosen time.

``step``: ``amplitude`` from ``time`` on; ``ramp``: 0 until ``time``, ``amplitude`` at
``time + duration``, linear between and held after; ``pulse``: ``amplitude`` for
``time <= t < time + duration``. One CasADi expression per shape (:func:`shape_value`),
evaluated by the simulators (``lfjc.sim.scenario.Disturbance.samples``) and emitted as C for the
virtual cart (``lfjc_disturbance_shape``, ``lfjc.codegen.functions.disturbance_functions``).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

SHAPES = ("step", "ramp", "pulse")


def shape_value(shape: str, t, amplitude, time, duration):
    """The disturbance of ``shape`` at time ``t`` (CasADi expressions)."""
    if shape == "step":
        return ca.if_else(t >= time, amplitude, 0)
    if shape == "pulse":
        return ca.if_else(ca.logic_and(t >= time, t < time + duration), amplitude, 0)
    if shape == "ramp":
        return amplitude * ca.fmin(ca.fmax((t - time) / duration, 0), 1)
    raise ValueError(f"unknown disturbance shape {shape!r}; expected one of {', '.join(SHAPES)}")


@lru_cache(maxsize=None)
def shape_function(shape: str, name: str | None = None) -> ca.Function:
    """``disturbance_<shape>: (t, amplitude, time, duration) -> d``."""
    t, a, t0, dur = (ca.SX.sym(n) for n in ("t", "amplitude", "time", "duration"))
    return ca.Function(name or f"disturbance_{shape}", [t, a, t0, dur], [shape_value(shape, t, a, t0, dur)],
                       ["t", "amplitude", "time", "duration"], ["d"])


def shape_samples(shape: str, t, amplitude: float, time: float, duration: float) -> np.ndarray:
    """The disturbance at the sample instants ``t`` (an array), from :func:`shape_function`."""
    t = np.atleast_1d(np.asarray(t, float))
    if t.size == 0:
        return np.zeros(0)
    out = shape_function(shape)(ca.DM(t.reshape(1, -1)), amplitude, time, duration)
    return np.asarray(out, float).reshape(-1)
