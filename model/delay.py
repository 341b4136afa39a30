"""The computation delay: which held command the plant sees over which part of a sample.

With a delay of ``d = m + f`` samples (``m`` whole, ``0 <= f < 1``, ``0 <= d <= 2``) the
command computed at sample ``k`` takes effect at ``t_k + d T_s``, so over sample ``k`` the
plant sees ``c_{k-m-1}`` for ``f T_s`` and then ``c_{k-m}`` for ``(1 - f) T_s``; with
``f = 0``, ``c_{k-m}`` for the whole period. ``history[j] = c_{k-j}`` is the command of
sample ``k`` followed by the held ones.

:func:`delay_inputs` is the one definition: the simulated loop (``lfjc.sim.loop.loop_sample``)
calls it with the delay as a number (the structure of the compiled loop), and the virtual
cart's generated ``lfjc_delay_line`` (``lfjc.codegen.functions.delay_functions``) with the
delay as a CasADi symbol (read from a scenario file at run time).
"""

from __future__ import annotations

import math

import casadi as ca

MAX_DELAY = 2.0   # samples
MAX_HOLD = 2      # held commands a delay of at most MAX_DELAY needs


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def delay_split(delay):
    """``(m, f)`` with ``delay = m + f``, ``m`` whole and ``0 <= f < 1`` (``m`` an int for a
    number, a CasADi expression for a symbol)."""
    if _numeric(delay):
        m = int(math.floor(delay))
        return m, delay - m
    m = ca.floor(delay)
    return m, delay - m


def segment_durations(delay, T_s: float):
    """Durations of the plant's sub-intervals in one sample: ``(f T_s, (1 - f) T_s)``; for a
    number with ``f = 0`` the one interval ``(T_s,)``."""
    _, f = delay_split(delay)
    if _numeric(delay) and f == 0:
        return (T_s,)
    return (f * T_s, (1 - f) * T_s)


def _pick(history, j):
    """``history[j]`` for a whole number or a CasADi expression ``j`` (0 past the end)."""
    if not isinstance(j, ca.SX):
        return history[j] if j < len(history) else 0.0
    out = ca.SX(0)
    for i in reversed(range(len(history))):
        out = ca.if_else(j == i, history[i], out)
    return out


def delay_inputs(history, delay, T_s: float):
    """The plant's inputs over one sample, ``[(u, duration), ...]`` in time order (see the
    module doc): ``[(c_{k-m}, T_s)]`` for a whole number of samples given as a number, else
    ``[(c_{k-m-1}, f T_s), (c_{k-m}, (1 - f) T_s)]``."""
    m, _ = delay_split(delay)
    durations = segment_durations(delay, T_s)
    if len(durations) == 1:
        return [(_pick(history, m), durations[0])]
    return [(_pick(history, m + 1), durations[0]), (_pick(history, m), durations[1])]


def delay_line_function(T_s: float, name: str = "delay_line") -> ca.Function:
    """``delay_line: (c, held[MAX_HOLD], delay) -> (held_next[MAX_HOLD], u[2], h[2])``: one
    sample of the delay line with the delay as an input: ``held = [c_{k-1}, c_{k-2}]`` is
    shifted to ``[c_k, c_{k-1}]``, and the plant sees ``u[0]`` for ``h[0]`` s, then ``u[1]``
    for ``h[1]`` s (:func:`delay_inputs`; ``h[0] = 0`` for a whole number of samples)."""
    c, held, delay = ca.SX.sym("c"), ca.SX.sym("held", MAX_HOLD), ca.SX.sym("delay")
    history = [c] + [held[i] for i in range(MAX_HOLD)]
    (u0, h0), (u1, h1) = delay_inputs(history, delay, T_s)
    return ca.Function(name, [c, held, delay],
                       [ca.vertcat(*history[:MAX_HOLD]), ca.vertcat(u0, u1), ca.vertcat(h0, h1)],
                       ["c", "held", "delay"], ["held_next", "u", "h"])
