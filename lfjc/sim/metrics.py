"""Tracking metrics: ITAE, IAE, voltage effort, and step-response figures for square waves.

ITAE = integral_0^T t |e(t)| dt by the trapezoid rule over the logged samples, in m s^2
when e is in metres and t in seconds (the paper states neither T nor units, so compare
ratios).
"""

from __future__ import annotations

import math

import numpy as np

ITAE_UNITS = "m s^2"


def _trapz(y, t):
    return float(np.trapezoid(y, t))


def itae(t, e) -> float:
    """ITAE with time measured from the first sample (a log that starts at t = 1e9 s has the
    ITAE of the same run started at 0)."""
    t = np.asarray(t, float)
    tau = t - t[0]
    return _trapz(tau * np.abs(np.asarray(e, float)), tau)


def iae(t, e) -> float:
    return _trapz(np.abs(np.asarray(e, float)), np.asarray(t, float))


def step_figures(t, r, y, band: float = 0.02):
    """Mean overshoot (%) and mean 2 % settling time (s) over the jumps of a square reference.

    For each jump of ``r`` the step height is ``h = r_after - r_before``; overshoot is the
    largest excursion of ``y`` past the new level before the next jump, in % of ``|h|``;
    settling time is the time after the jump from which ``|y - r|`` stays within ``band |h|``
    until the next jump (NaN if it never does).
    """
    t, r, y = (np.asarray(a, float) for a in (t, r, y))
    jumps = np.flatnonzero(np.abs(np.diff(r)) > 0) + 1
    if jumps.size == 0:
        return float("nan"), float("nan")
    ends = np.append(jumps[1:], t.size)
    overs, settles = [], []
    for j, end in zip(jumps, ends):
        h = r[j] - r[j - 1]
        seg = (y[j:end] - r[j]) * np.sign(h)
        overs.append(max(0.0, float(seg.max())) / abs(h) * 100.0)
        outside = np.flatnonzero(np.abs(y[j:end] - r[j]) > band * abs(h))
        if outside.size == 0:
            settles.append(0.0)
        elif outside[-1] == end - j - 1:
            settles.append(float("nan"))
        else:
            settles.append(float(t[j + outside[-1] + 1] - t[j]))
    return float(np.mean(overs)), float(np.nanmean(settles)) if not all(np.isnan(settles)) else float("nan")


def compute_metrics(t, r, x_c, x_jc, u, square: bool = False) -> dict:
    """All metrics of one run as a flat dict (keys used by the CLI's ``--json``)."""
    t = np.asarray(t, float)
    m = {
        "itae_xc": itae(t, x_c - r),
        "itae_xjc": itae(t, x_jc - r),
        "iae_xc": iae(t, x_c - r),
        "iae_xjc": iae(t, x_jc - r),
        "peak_u": float(np.max(np.abs(u))),
        "rms_u": float(np.sqrt(np.mean(np.square(u)))),
        "T": float(t[-1] - t[0]),
        "units": {"itae": ITAE_UNITS, "iae": "m s", "u": "V", "T": "s"},
    }
    if square:
        m["overshoot_xc_pct"], m["settling_xc_s"] = step_figures(t, r, x_c)
        m["overshoot_xjc_pct"], m["settling_xjc_s"] = step_figures(t, r, x_jc)
    return m


# Step figures are NaN by definition when there is no jump or the response never settles;
# every other metric must be finite.
MAY_BE_NAN = ("overshoot_xc_pct", "settling_xc_s", "overshoot_xjc_pct", "settling_xjc_s")


def nonfinite_metric(m: dict):
    """The name of the first metric of ``m`` that is not finite (``NaN`` allowed only for the
    step figures, meaning no jump or never settled), or ``None``."""
    for k, v in m.items():
        if isinstance(v, float) and not math.isfinite(v) and not (k in MAY_BE_NAN and math.isnan(v)):
            return k
    return None


def json_ready(m: dict) -> dict:
    """``m`` with the step figures' NaN as ``None`` (JSON null): valid JSON, no ``NaN``."""
    return {k: (None if isinstance(v, float) and math.isnan(v) and k in MAY_BE_NAN else v)
            for k, v in m.items()}
