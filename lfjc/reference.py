"""Reference signals of the paper's scenarios with their analytic time derivatives.

Each sample is ``[r, r', r'', r''', r'''']``. Square: ``offset + A`` for ``frac(f t) < 1/2``,
``offset - A`` otherwise, derivatives zero between jumps (the paper's literal choice; any
smoothing prefilter lives inside the controller). Sine: ``offset + A sin(2 pi f t)``.
"""

from __future__ import annotations

import numpy as np

KINDS = ("square", "sine")
EXCITATION_KINDS = ("chirp",)  # identification only, not a paper scenario (lfjc/excitation.py)
NREF = 5


def reference_samples(kind: str, t, frequency: float, amplitude: float, offset: float = 0.0):
    """Reference and its first four time derivatives at times ``t`` (s): shape (len(t), 5)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros((t.size, NREF))
    if kind == "square":
        phase = np.mod(frequency * t, 1.0)
        out[:, 0] = offset + np.where(phase < 0.5, amplitude, -amplitude)
    elif kind == "sine":
        w = 2 * np.pi * frequency
        s, c = np.sin(w * t), np.cos(w * t)
        out[:, 0] = offset + amplitude * s
        out[:, 1] = amplitude * w * c
        out[:, 2] = -amplitude * w**2 * s
        out[:, 3] = -amplitude * w**3 * c
        out[:, 4] = amplitude * w**4 * s
    elif kind == "chirp":  # identification excitation, lfjc/excitation.py
        from lfjc.excitation import chirp_samples
        out[:] = chirp_samples(t, frequency, amplitude, offset)
    else:
        raise ValueError(f"unknown reference kind {kind!r}; expected one of "
                         f"{', '.join(KINDS + EXCITATION_KINDS)}")
    return out
