"""Figures of simulated or logged runs (matplotlib, written atomically).

No backend is chosen here, so a notebook keeps its inline figures; the ``lfjc`` command selects
Agg for itself (:func:`lfjc.cli.console_main`). Every figure function takes the output path
(its suffix, ``.png``, ``.pdf`` or ``.svg``, is the format) and writes at the resolution of
:func:`figure_settings` (default ``DEFAULT_DPI``).

Conventions: SI units with their symbols (mm, µm, V, N, s); controllers told apart by colour,
line style and marker (:data:`STYLES`), so overlapping curves stay distinguishable in print
and in grey scale; no figure numbers or run labels in the titles (they belong in captions).
"""

from __future__ import annotations

from contextlib import contextmanager

import matplotlib.pyplot as plt
import numpy as np

from lfjc.core.atomic import atomic_path

DEFAULT_DPI = 150
FORMATS = ("png", "pdf", "svg")
_SETTINGS = {"dpi": DEFAULT_DPI}

# colour, line style, marker per controller (markers every ~1/12 of the trace)
STYLES = {"lqr": dict(color="tab:blue", ls="-", marker="o"),
          "gdi": dict(color="tab:orange", ls="--", marker="s"),
          "agdi": dict(color="tab:green", ls="-.", marker="^"),
          "lqi": dict(color="tab:purple", ls=":", marker="D")}
LABELS = {"lqr": "LQR", "gdi": "GDI", "agdi": "AGDI", "lqi": "LQI"}
MICRO = "\u00b5m"


@contextmanager
def figure_settings(dpi: int | None = None):
    """Within the block, :func:`save_figure` writes at ``dpi`` (dots per inch; PNG only,
    PDF and SVG are vector)."""
    old = dict(_SETTINGS)
    if dpi is not None:
        _SETTINGS["dpi"] = int(dpi)
    try:
        yield
    finally:
        _SETTINGS.clear()
        _SETTINGS.update(old)


def save_figure(fig, path, dpi: int | None = None) -> None:
    """Save ``fig`` to ``path`` (format from its suffix) via a temporary file and a rename,
    then close it."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi or _SETTINGS["dpi"])
    finally:
        plt.close(fig)


def style(name: str, n: int | None = None, lw: float = 1.1) -> dict:
    """matplotlib keyword arguments of controller ``name`` for a line of ``n`` points."""
    s = dict(STYLES.get(name, dict(color="tab:gray", ls="-", marker="x")))
    s["lw"] = lw
    s["ms"] = 4
    if n:
        step = max(n // 12, 1)  # markers of the controllers staggered along the curve
        s["markevery"] = (list(STYLES).index(name) * step // 3 if name in STYLES else 0, step)
    s["label"] = LABELS.get(name, name.upper())
    return s


def length_scale(values) -> tuple[float, str]:
    """Factor and unit symbol (m -> mm or µm) so that ``values`` read as plain numbers."""
    peak = float(np.nanmax(np.abs(values))) if np.size(values) else 0.0
    return (1e6, MICRO) if peak < 1e-3 else (1e3, "mm")


def first_transition(t, r):
    """``(t0, t1)``: a window around the first jump of a square reference (None if none)."""
    d = np.flatnonzero(np.abs(np.diff(r)) > 0)
    if d.size == 0 or d.size > 0.01 * r.size:
        return None
    k = int(d[0])
    half = (t[d[1]] - t[k]) if d.size > 1 else (t[-1] - t[k])
    span = max(0.4 * half, 10 * (t[1] - t[0]))
    return float(t[k] - 0.05 * span), float(t[k] + span)


def zoom_inset(ax, lines, window, loc=(0.55, 0.1, 0.43, 0.3)):
    """An inset in ``ax`` repeating ``lines`` ``[(x, y, kwargs), ...]`` over ``window``; the
    axis is extended downwards so that the inset covers no curve."""
    if window is None:
        return None
    t0, t1 = window
    y0, y1 = ax.get_ylim()
    ax.set_ylim(y0 - 0.75 * (y1 - y0), y1)
    ins = ax.inset_axes(loc)
    lo, hi = np.inf, -np.inf
    for x, y, kw in lines:
        sel = (x >= t0) & (x <= t1)
        if not np.any(sel):
            continue
        kw = {k: v for k, v in kw.items() if k not in ("label", "markevery")}
        ins.plot(x[sel], y[sel], **{**kw, "markevery": max(int(sel.sum()) // 6, 1)})
        lo, hi = min(lo, float(np.min(y[sel]))), max(hi, float(np.max(y[sel])))
    if not np.isfinite(lo):
        ins.remove()
        return None
    pad = 0.05 * (hi - lo or 1.0)
    ins.set_xlim(t0, t1)
    ins.set_ylim(lo - pad, hi + pad)
    ins.tick_params(labelsize=7)
    ins.grid(True, alpha=0.3)
    ax.indicate_inset_zoom(ins, edgecolor="0.4")
    return ins


def plot_traces(t, r, x_c, x_jc, u, title, path, extra=None) -> None:
    """Positions against the reference, and the voltage, of one run; a zoom on the first
    transition of a square reference. ``extra``: further panels ``[(ylabel, [(label,
    values), ...]), ...]`` on the same time axis (disturbances, adaptive terms)."""
    extra = list(extra or [])
    n = 2 + len(extra)
    fig, axes = plt.subplots(n, 1, figsize=(9, 3.0 + 1.9 * (n - 1)), sharex=True, squeeze=False)
    axes = axes[:, 0]
    a1, a2 = axes[0], axes[1]
    lines = [(t, r * 1e3, dict(color="k", ls="--", lw=1, label="reference $r$")),
             (t, x_c * 1e3, dict(color="tab:blue", lw=1.1, label="cart $x_c$")),
             (t, x_jc * 1e3, dict(color="tab:orange", ls="-.", lw=1.1, label="joint cart $x_{jc}$"))]
    for x, y, kw in lines:
        a1.plot(x, y, **kw)
    a1.set_ylabel("position (mm)")
    a1.legend(loc="upper left", fontsize=8)
    zoom_inset(a1, lines, first_transition(t, r))
    if title:
        a1.set_title(title)
    a2.plot(t, u, color="tab:red", lw=1)
    a2.set_ylabel("motor voltage $V_m$ (V)")
    _clip_start_spike(a2, t, u)
    for ax, (ylabel, series) in zip(axes[2:], extra):
        for k, (label, values) in enumerate(series):
            ax.plot(t, values, lw=1, ls=("-", "--", "-.", ":")[k % 4], label=label)
        ax.set_ylabel(ylabel)
        if len(series) > 1:
            ax.legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time $t$ (s)")
    fig.tight_layout()
    save_figure(fig, path)


def _clip_start_spike(ax, t, u, frac: float = 0.05) -> None:
    """Scale a voltage axis to the run after its first ``frac`` of time when a start spike
    would flatten the rest (the spike stays visible, clipped, with a note)."""
    k = max(int(frac * t.size), 1)
    if t.size < 20:
        return
    rest = float(np.max(np.abs(u[k:]))) if u[k:].size else 0.0
    peak = float(np.max(np.abs(u)))
    if rest > 0 and peak > 3 * rest:
        ax.set_ylim(-1.3 * rest, 1.3 * rest)
        ax.annotate(f"start: peak {peak:.2g} V (clipped)", xy=(0.01, 0.03), xycoords="axes fraction",
                    fontsize=7, color="0.3")


def adaptive_panels(res) -> list:
    """Panels of the adaptive terms of an AGDI run (``C_hat`` and ``S`` of the outer and
    inner loops, from its diagnostic columns); empty for a law that has none."""
    names = list(res.diag_names)
    if res.controller != "agdi" or not {"C_hat_o", "S_o"} <= set(names):
        return []
    col = {n: res.diag[:, names.index(n)] for n in ("C_hat_o", "C_hat_i", "S_o", "S_i") if n in names}
    panels = [("$\\hat C(t)$", [(f"$\\hat C_{s}$", col[f"C_hat_{s}"]) for s in "oi" if f"C_hat_{s}" in col])]
    panels.append(("$S(t)$", [(f"$S_{s}$", col[f"S_{s}"]) for s in "oi" if f"S_{s}" in col]))
    return panels


DISTURBANCE_LABELS = (("cart force $F_c$", "N"), ("joint-cart force $F_{jc}$", "N"), ("voltage offset", "V"))


def disturbance_panels(d) -> list:
    """Panels of a scenario's disturbance samples ``(N, 3)`` (cart force N, joint-cart force N,
    voltage V; :meth:`lfjc.sim.scenario.Scenario.disturbance_samples`): the nonzero ones."""
    if d is None:
        return []
    panels = []
    for k, (label, unit) in enumerate(DISTURBANCE_LABELS):
        if np.any(d[:, k] != 0):
            panels.append((f"{label} ({unit})", [(label, d[:, k])]))
    return panels


def plot_run(res, path, disturbance=None, reference: str | None = None) -> None:
    """:func:`plot_traces` of a :class:`lfjc.sim.simulate.SimResult`, with the disturbance of its
    scenario (``disturbance``: ``(N, 3)`` samples) and, for AGDI, ``C_hat(t)`` and ``S(t)``.
    ``reference``: its kind, for the title."""
    title = LABELS.get(res.controller, res.controller.upper()) + (f", {reference} reference" if reference else "")
    plot_traces(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u, title, path,
                extra=disturbance_panels(disturbance) + adaptive_panels(res))


def plot_log(cols, title, path) -> None:
    """:func:`plot_traces` of a log read by :func:`lfjc.io.logs.read_log` or
    :func:`lfjc.io.logs.load_log`."""
    from lfjc.core.log_schema import positions
    xc, xjc = positions(cols)  # true positions of a simulation, else the measured ones
    plot_traces(cols["t"], cols["r"], cols[xc], cols[xjc], cols["u"], title, path)
