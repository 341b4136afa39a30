"""A plain Python/numpy closed loop, one step at a time: an independent check of
:mod:`lfjc.sim.simulate` for linear state feedback, and the baseline its benchmark is measured against.
"""

from __future__ import annotations

import numpy as np

from lfjc.model import linearize


def simulate_state_feedback_numpy(cfg, K, refs, x0=None):
    """Ideal-sensor LQR loop ``u = sat(-K (x - [r, r, r', r']))`` with RK4 substeps.

    Uses the model's linearization, which is exact for this linear plant. Returns
    ``(x_log, u_log)`` with shapes (N, 4) and (N,).
    """
    A, B = linearize(cfg)
    b = B.ravel()
    K = np.asarray(K, float).ravel()
    n_sub = cfg.sampling.rk4_substeps
    h = cfg.sampling.T_s / n_sub
    lim = cfg.limits.voltage_limit
    x = np.zeros(4) if x0 is None else np.array(x0, float)
    xs = np.empty((refs.shape[0], 4))
    us = np.empty(refs.shape[0])
    for k in range(refs.shape[0]):
        r = refs[k]
        u = -K @ (x - np.array([r[0], r[0], r[1], r[1]]))
        u = min(max(u, -lim), lim)
        xs[k], us[k] = x, u
        for _ in range(n_sub):
            k1 = A @ x + b * u
            k2 = A @ (x + h / 2 * k1) + b * u
            k3 = A @ (x + h / 2 * k2) + b * u
            k4 = A @ (x + h * k3) + b * u
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xs, us
