"""Reference signals of the paper's scenarios with their analytic time derivatives.

Each sample is ``[r, r', r'', r''', r'''']``. Square: ``offset + A`` for ``frac(f t) < 1/2``,
``offset - A`` otherwise, derivatives zero between jumps (the paper's literal choice; any
smoothing prefilter lives inside the controller). Sine: ``offset + A sin(2 pi f t)``.

Both are CasADi Functions (:func:`reference_function`), the one definition: the simulators
evaluate them here, and ``lfjc codegen`` emits them as ``lfjc_reference_{square,sine}`` in
``generated_c/lfjc_reference.h`` for the harness.

:func:`reference_samples` evaluates a Function's own instruction list (its SX algorithm, in
CasADi's order) once over the whole array of times with numpy instead of sample by sample on
CasADi's virtual machine: the same operations on the same doubles, about ten times faster
for a 10 s run. Additions, products, ``floor`` and comparisons are exact in IEEE arithmetic,
so those results are bit for bit the virtual machine's; ``sin`` and ``cos`` are numpy's, which
on some CPUs are not the C library's and may differ from it in the last bits (within
rounding; tests/test_sim.py compares the two paths).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

KINDS = ("square", "sine")
EXCITATION_KINDS = ("chirp",)  # identification only, not a paper scenario (lfjc/signals/excitation.py)
NREF = 5


@lru_cache(maxsize=None)
def reference_function(kind: str) -> ca.Function:
    """``reference_<kind>: (t, frequency, amplitude, offset) -> ref[5]`` for ``kind`` square or
    sine: the reference at time ``t`` (s) and its first four time derivatives.

    Square: ``offset + A`` while ``frac(f t) < 1/2`` (``frac(v) = v - floor(v)``, exact for
    ``v >= 0``), ``offset - A`` after, derivatives zero. Sine: ``offset + A sin(w t)`` with
    ``w = 2 pi f`` and the analytic derivatives, powers of ``w`` as products."""
    t, f, a, off = (ca.SX.sym(n) for n in ("t", "frequency", "amplitude", "offset"))
    if kind == "square":
        ft = f * t
        r = off + ca.if_else(ft - ca.floor(ft) < 0.5, a, -a)
        out = ca.vertcat(r, 0, 0, 0, 0)
    elif kind == "sine":
        w = 2 * np.pi * f
        wt = w * t
        s, c = ca.sin(wt), ca.cos(wt)
        w2 = w * w
        out = ca.vertcat(off + a * s, a * w * c, -a * w2 * s, -a * (w2 * w) * c, a * (w2 * w2) * s)
    else:
        raise ValueError(f"no reference Function for {kind!r}; expected one of {', '.join(KINDS)}")
    return ca.Function(f"reference_{kind}", [t, f, a, off], [out],
                       ["t", "frequency", "amplitude", "offset"], ["ref"])


# The SX operations :func:`vectorised` knows, as numpy functions of the work-vector operands.
_UNARY = {ca.OP_NEG: np.negative, ca.OP_SIN: np.sin, ca.OP_COS: np.cos, ca.OP_FLOOR: np.floor,
          ca.OP_CEIL: np.ceil, ca.OP_SQ: np.square, ca.OP_SQRT: np.sqrt, ca.OP_FABS: np.fabs,
          ca.OP_EXP: np.exp, ca.OP_LOG: np.log, ca.OP_TAN: np.tan,
          ca.OP_NOT: lambda x: np.equal(x, 0.0).astype(float), ca.OP_ASSIGN: lambda x: x}
_BINARY = {ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
           ca.OP_LT: lambda x, y: np.less(x, y).astype(float),
           ca.OP_LE: lambda x, y: np.less_equal(x, y).astype(float),
           ca.OP_EQ: lambda x, y: np.equal(x, y).astype(float),
           ca.OP_NE: lambda x, y: np.not_equal(x, y).astype(float),
           ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax,
           ca.OP_IF_ELSE_ZERO: lambda c, x: np.where(np.not_equal(c, 0.0), x, 0.0)}


@lru_cache(maxsize=None)
def vectorised(kind: str):
    """:func:`reference_function` as a numpy function ``(t, frequency, amplitude, offset) ->
    (len(t), 5)``: the Function's SX instructions run in its order on whole arrays (scalars
    broadcast). An instruction it does not know raises ``NotImplementedError``."""
    fn = reference_function(kind)
    program = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        i, o = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            if i[1] != 0:
                raise NotImplementedError(f"{fn.name()}: input {i[0]} is not scalar")
            program.append(("in", o[0], i[0]))
        elif op == ca.OP_OUTPUT:
            program.append(("out", o[1], i[0]))
        elif op == ca.OP_CONST:
            program.append(("const", o[0], float(fn.instruction_constant(k))))
        elif op in _UNARY:
            program.append(("op", o[0], _UNARY[op], (i[0],)))
        elif op in _BINARY:
            program.append(("op", o[0], _BINARY[op], (i[0], i[1])))
        else:
            raise NotImplementedError(f"{fn.name()}: SX operation {op} has no numpy counterpart here")
    n_work = fn.sz_w()

    def evaluate(t, *args):
        inputs = (t, *(float(a) for a in args))
        w = [0.0] * n_work
        out = np.zeros((t.size, NREF))
        for step in program:
            if step[0] == "op":
                w[step[1]] = step[2](*(w[j] for j in step[3]))
            elif step[0] == "in":
                w[step[1]] = inputs[step[2]]
            elif step[0] == "const":
                w[step[1]] = step[2]
            else:
                out[:, step[1]] = w[step[2]]
        return out
    return evaluate


def reference_samples(kind: str, t, frequency: float, amplitude: float, offset: float = 0.0):
    """Reference and its first four time derivatives at times ``t`` (s): shape (len(t), 5)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros((t.size, NREF))
    if kind in KINDS:
        if t.size:
            out[:] = vectorised(kind)(t.reshape(-1), frequency, amplitude, offset)
    elif kind == "chirp":  # identification excitation, lfjc/signals/excitation.py
        from lfjc.signals.excitation import chirp_samples
        out[:] = chirp_samples(t, frequency, amplitude, offset)
    else:
        raise ValueError(f"unknown reference kind {kind!r}; expected one of "
                         f"{', '.join(KINDS + EXCITATION_KINDS)}")
    return out
