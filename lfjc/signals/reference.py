"""Reference signals of the paper's scenarios with their analytic time derivatives.

Each sample is ``[r, r', r'', r''', r'''']``. Square: ``offset + A`` for ``frac(f t) < 1/2``,
``offset - A`` otherwise, derivatives zero between jumps (the paper's literal choice; any
smoothing prefilter lives inside the controller). Sine: ``offset + A sin(2 pi f t)``.

Both are CasADi Functions (:func:`reference_function`), the one definition: the simulators
evaluate them here, and ``lfjc codegen`` emits them as ``lfjc_reference_{square,sine}`` in
``generated_c/lfjc_reference.h`` for the harness.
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


def reference_samples(kind: str, t, frequency: float, amplitude: float, offset: float = 0.0):
    """Reference and its first four time derivatives at times ``t`` (s): shape (len(t), 5)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros((t.size, NREF))
    if kind in KINDS:
        if t.size:
            # a row of times: CasADi maps the scalar Function over the columns
            fn = reference_function(kind)
            out[:] = np.asarray(fn(t.reshape(1, -1), frequency, amplitude, offset)).reshape(NREF, -1).T
    elif kind == "chirp":  # identification excitation, lfjc/signals/excitation.py
        from lfjc.signals.excitation import chirp_samples
        out[:] = chirp_samples(t, frequency, amplitude, offset)
    else:
        raise ValueError(f"unknown reference kind {kind!r}; expected one of "
                         f"{', '.join(KINDS + EXCITATION_KINDS)}")
    return out
