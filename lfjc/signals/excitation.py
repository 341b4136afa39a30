"""Excitation references for identification runs, with analytic time derivatives.

Chirp (linear frequency sweep) over the samples ``t``:

    r(t) = offset + A sin(phi(t)),   phi(t) = 2 pi (f0 t + k t^2 / 2),   k = (f1 - f0) / t_end

with ``f0 = frequency``, ``f1 = CHIRP_FREQUENCY_RATIO * f0`` reached at the last sample
``t_end``. Instantaneous angular frequency ``w = phi' = 2 pi (f0 + k t)``, ``a = phi'' = 2 pi k``,
``phi''' = 0``, hence

    r'    = A w cos(phi)
    r''   = A (a cos(phi) - w^2 sin(phi))
    r'''  = -A (3 a w sin(phi) + w^3 cos(phi))
    r'''' = A ((w^4 - 3 a^2) sin(phi) - 6 a w^2 cos(phi))

The amplitude never exceeds ``A`` (|r - offset| <= A), so a chirp inside the travel limits is
one with ``|offset| + A`` below the position limit. With the paper's 0.2 Hz and 0.02 m the
sweep ends at 2 Hz, where the reference acceleration is 3.2 m/s^2, within the 10 V authority
(about 17 N on 1.1 kg).
"""

from __future__ import annotations

import numpy as np

CHIRP_FREQUENCY_RATIO = 10.0  # f1 / f0: one decade, starting at the configured frequency


def chirp_samples(t, frequency: float, amplitude: float, offset: float = 0.0) -> np.ndarray:
    """Linear chirp and its first four time derivatives at times ``t`` (s): shape (len(t), 5)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros((t.size, 5))
    if t.size == 0:
        return out
    t_end = float(t[-1])
    f0 = float(frequency)
    k = (CHIRP_FREQUENCY_RATIO - 1.0) * f0 / t_end if t_end > 0 else 0.0
    phi = 2 * np.pi * (f0 * t + 0.5 * k * t**2)
    w = 2 * np.pi * (f0 + k * t)
    a = 2 * np.pi * k
    s, c = np.sin(phi), np.cos(phi)
    A = float(amplitude)
    out[:, 0] = offset + A * s
    out[:, 1] = A * w * c
    out[:, 2] = A * (a * c - w**2 * s)
    out[:, 3] = -A * (3 * a * w * s + w**3 * c)
    out[:, 4] = A * ((w**4 - 3 * a**2) * s - 6 * a * w**2 * c)
    return out
