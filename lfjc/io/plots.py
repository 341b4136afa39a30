"""Figures of simulated or logged runs (matplotlib, written atomically).

No backend is chosen here, so a notebook keeps its inline figures; the ``lfjc`` command selects
Agg for itself (:func:`lfjc.cli.console_main`). Every figure function takes the output path
(its suffix, ``.png``, ``.pdf`` or ``.svg``, is the format) and writes at the resolution,
size and style of :func:`figure_settings` (default ``DEFAULT_DPI``, style ``screen``).

Conventions: SI units with their symbols (mm, µm, V, N, s); controllers told apart by colour,
line style and marker (:data:`STYLES`), so overlapping curves stay distinguishable in print
and in grey scale; no figure numbers or run labels in the titles (they belong in captions).
Every figure is made by :func:`new_figure` inside :func:`styled` (fonts and sizes of the
style), with constrained layout; legends sit outside the data (:func:`legend_outside`,
:func:`figure_legend`); zooms are insets in the corner that covers the fewest points, with
their own limits (:func:`zoom_inset`), so the main axes keep the range of their data;
samples with ``|u|`` at the voltage limit are shaded in voltage panels and marked by a strip
in the others (:func:`mark_saturation`).
"""

from __future__ import annotations

import functools
from contextlib import contextmanager

import matplotlib.pyplot as plt
import numpy as np

from lfjc.core.atomic import atomic_path
from lfjc.derive.cards import CARDS

DEFAULT_DPI = 150
FORMATS = ("png", "pdf", "svg")
FIGURE_STYLES = ("screen", "paper")
PAPER_WIDTH = {1: 3.5, 2: 7.0}  # in: one column, two columns of a printed page
_SETTINGS = {"dpi": DEFAULT_DPI, "figsize": None, "style": "screen"}

# rcParams of each style: "paper" sets text at print sizes for a 3.5 in (or 7 in) figure
STYLE_RC = {
    "screen": {"font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 9,
               "ytick.labelsize": 9, "legend.fontsize": 8, "figure.titlesize": 11},
    "paper": {"font.size": 7, "axes.titlesize": 7, "axes.labelsize": 7, "xtick.labelsize": 6,
              "ytick.labelsize": 6, "legend.fontsize": 6, "figure.titlesize": 8, "lines.linewidth": 0.9,
              "lines.markersize": 3, "axes.linewidth": 0.6, "grid.linewidth": 0.4,
              "xtick.major.width": 0.6, "ytick.major.width": 0.6, "xtick.major.size": 2.5,
              "ytick.major.size": 2.5, "legend.handlelength": 2.2, "legend.borderpad": 0.3,
              "legend.columnspacing": 1.0, "pdf.fonttype": 42, "ps.fonttype": 42},
}
SATURATION_LABEL = "$|u|$ at the voltage limit"

# colour, line style, marker per controller (markers every ~1/12 of the trace)
STYLES = {c.name: dict(c.style) for c in CARDS}   # lfjc.derive.cards
LABELS = {c.name: c.label for c in CARDS}
MICRO = "\u00b5m"


@contextmanager
def figure_settings(dpi: int | None = None, figsize=None, style: str | None = None):
    """Within the block, figures are drawn at ``figsize`` ``(W, H)`` in inches (default: each
    figure's size in ``style``), in ``style`` (``"screen"`` or ``"paper"``: 3.5 in or 7 in
    wide, print font sizes) and :func:`save_figure` writes at ``dpi`` (dots per inch; PNG
    only, PDF and SVG are vector). ``None`` keeps the enclosing setting."""
    if style is not None and style not in FIGURE_STYLES:
        raise ValueError(f"style must be one of {FIGURE_STYLES}, got {style!r}")
    old = dict(_SETTINGS)
    if dpi is not None:
        _SETTINGS["dpi"] = int(dpi)
    if figsize is not None:
        w, h = (float(v) for v in figsize)
        _SETTINGS["figsize"] = (w, h)
    if style is not None:
        _SETTINGS["style"] = style
    try:
        yield
    finally:
        _SETTINGS.clear()
        _SETTINGS.update(old)


def style_context():
    """``matplotlib.rc_context`` of the current style (:data:`STYLE_RC`)."""
    return plt.rc_context(STYLE_RC[_SETTINGS["style"]])


def styled(fn):
    """Decorator of a figure function: it runs within :func:`style_context` (tick labels are
    made when the figure is drawn, so saving must happen inside too)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with style_context():
            return fn(*args, **kwargs)
    return wrapper


def figure_size(screen, paper) -> tuple[float, float]:
    """``--figsize`` if given, else ``screen`` or ``paper`` ``(W, H)`` by the style."""
    if _SETTINGS["figsize"] is not None:
        return _SETTINGS["figsize"]
    return tuple(paper if _SETTINGS["style"] == "paper" else screen)


def new_figure(screen, paper, nrows: int | None = 1, ncols: int = 1, **kw):
    """A figure of :func:`figure_size` with constrained layout: ``(fig, axes)`` from
    ``plt.subplots(nrows, ncols, **kw)``, or ``fig`` alone when ``nrows`` is None."""
    size = figure_size(screen, paper)
    if nrows is None:
        return plt.figure(figsize=size, layout="constrained")
    return plt.subplots(nrows, ncols, figsize=size, layout="constrained", **kw)


def legend_outside(ax, where: str = "above", ncol: int | None = None, handles=None, labels=None, **kw):
    """The legend of ``ax`` outside its data: ``above`` the axes (in one row unless ``ncol``)
    or to its ``right``, or ``below`` it (under the x label)."""
    if handles is None:
        handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    n = len(handles)
    if where == "right":
        return ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                         ncol=ncol or 1, **kw)
    if where == "below":
        return ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.18), borderaxespad=0.0,
                         ncol=ncol or min(n, 3), **kw)
    return ax.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 1.02), borderaxespad=0.0,
                     ncol=ncol or n, **kw)


def figure_legend(fig, handles, labels, ncol: int | None = None, where: str = "upper"):
    """One legend for all panels, outside them (above, or ``where="lower"`` below); duplicate
    labels are shown once."""
    seen = {}
    for h, lab in zip(handles, labels):
        if lab and not lab.startswith("_") and lab not in seen:
            seen[lab] = h
    return fig.legend(list(seen.values()), list(seen), loc=f"outside {where} center",
                      ncol=ncol or len(seen))


def save_figure(fig, path, dpi: int | None = None) -> None:
    """Save ``fig`` to ``path`` (format from its suffix) via a temporary file and a rename,
    then close it."""
    try:
        with atomic_path(path) as tmp, style_context():
            fig.savefig(tmp, dpi=dpi or _SETTINGS["dpi"])
    finally:
        plt.close(fig)


def style(name: str, n: int | None = None, lw: float = 1.1) -> dict:
    """matplotlib keyword arguments of controller ``name`` for a line of ``n`` points (line
    width and marker size scaled to the current style)."""
    s = dict(STYLES.get(name, dict(color="tab:gray", ls="-", marker="x")))
    s["lw"] = lw * plt.rcParams["lines.linewidth"] / 1.5
    s["ms"] = plt.rcParams["lines.markersize"] * 2 / 3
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


def fit_ylim(ax, arrays, pad: float = 0.05) -> None:
    """y-limits of ``ax``: the range of ``arrays`` (finite values) and ``pad`` of it each side."""
    v = np.concatenate([np.ravel(np.asarray(a, float)) for a in arrays]) if len(arrays) else np.zeros(0)
    v = v[np.isfinite(v)]
    if not v.size:
        return
    lo, hi = float(v.min()), float(v.max())
    span = (hi - lo) or max(abs(hi), 1e-12)
    ax.set_ylim(lo - pad * span, hi + pad * span)


def _corner(ax, size) -> list[float]:
    """``[x0, y0, w, h]`` (axes fraction) of the corner of ``ax`` holding the fewest points of
    its lines (bottom right first on a tie)."""
    w, h = size
    cands = [(1 - w - 0.02, 0.1), (0.1, 0.1), (1 - w - 0.02, 1 - h - 0.04), (0.1, 1 - h - 0.04)]
    ax.get_xlim(), ax.get_ylim()  # autoscale now: the fractions below depend on the limits
    to_frac = ax.transData + ax.transAxes.inverted()
    pts = [to_frac.transform(ln.get_xydata()) for ln in ax.get_lines()
           if ln.get_transform() == ax.transData and len(ln.get_xydata())]
    pts = np.vstack(pts) if pts else np.zeros((0, 2))

    def covered(c):
        x0, y0 = c
        inside = (pts[:, 0] >= x0 - 0.05) & (pts[:, 0] <= x0 + w) & (pts[:, 1] >= y0 - 0.08) & (pts[:, 1] <= y0 + h)
        return int(inside.sum())
    x0, y0 = min(cands, key=covered)
    return [x0, y0, w, h]


def zoom_inset(ax, lines, window, size=(0.36, 0.42), voltage_limit=None, saturation=None):
    """An inset of ``ax`` repeating ``lines`` ``[(x, y, kwargs), ...]`` over ``window`` with its
    own limits, in the corner that covers the fewest points (:func:`_corner`); the limits of
    ``ax`` are not changed. ``saturation``: ``[(intervals, color), ...]`` shaded in it too."""
    if window is None:
        return None
    t0, t1 = window
    sel_lines = []
    for x, y, kw in lines:
        sel = (x >= t0) & (x <= t1)
        if np.any(sel):
            kw = {k: v for k, v in kw.items() if k not in ("label", "markevery")}
            sel_lines.append((x[sel], y[sel], {**kw, "markevery": max(int(sel.sum()) // 6, 1)}))
    if not sel_lines:
        return None
    ins = ax.inset_axes(_corner(ax, size))
    for x, y, kw in sel_lines:
        ins.plot(x, y, **kw)
    for intervals, color in saturation or ():
        mark_saturation(ins, intervals, color)
    ins.set_xlim(t0, t1)
    fit_ylim(ins, [y for _, y, _ in sel_lines])
    ins.tick_params(labelsize="x-small", pad=1.5)
    ins.grid(True, alpha=0.3)
    ax.indicate_inset_zoom(ins, edgecolor="0.4")
    return ins


# --- saturation ----------------------------------------------------------------------------

def saturation_mask(u, limit: float | None = None) -> np.ndarray:
    """Samples with ``|u|`` at the voltage ``limit``. Without a limit, the clamp is recognised
    by its plateau: ``|u|`` at its peak for 3 or more consecutive samples (an unsaturated
    peak is one sample)."""
    a = np.abs(np.asarray(u, float))
    if not a.size or not np.any(np.isfinite(a)):
        return np.zeros(a.shape, bool)
    if limit is not None:
        return a >= float(limit) * (1 - 1e-6)
    peak = float(np.nanmax(a))
    m = a >= peak * (1 - 1e-6) if peak > 0 else np.zeros(a.shape, bool)
    runs = _runs(m)
    return m if runs and max(j - i for i, j in runs) >= 3 else np.zeros(a.shape, bool)


def _runs(mask) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the runs of True in ``mask`` (stop exclusive)."""
    d = np.diff(np.concatenate([[0], np.asarray(mask, np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def saturation_intervals(t, u, limit: float | None = None) -> list[tuple[float, float]]:
    """Time intervals ``[(t0, t1), ...]`` of :func:`saturation_mask`, each run of samples
    held one sample period; intervals closer than 0.2 % of the run are merged."""
    t = np.asarray(t, float)
    mask = saturation_mask(u, limit)
    if t.size < 2 or not mask.any():
        return []
    dt = float(np.median(np.diff(t)))
    gap = 0.002 * float(t[-1] - t[0])
    out = []
    for i, j in _runs(mask):
        a, b = float(t[i]), float(t[j - 1]) + dt
        if out and a - out[-1][1] <= gap:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def mark_saturation(ax, intervals, color="tab:red", strip: int | None = None):
    """Shade ``intervals`` over the height of ``ax`` (a voltage panel), or, with ``strip`` k,
    in the k-th thin band along its bottom edge (the other panels). Limits are not changed."""
    from matplotlib.collections import PolyCollection
    if not intervals:
        return None
    y0, y1 = (0.0, 1.0) if strip is None else (0.035 * strip, 0.035 * (strip + 1))
    verts = [[(a, y0), (b, y0), (b, y1), (a, y1)] for a, b in intervals]
    pc = PolyCollection(verts, transform=ax.get_xaxis_transform(), facecolor=color, edgecolor="none",
                        alpha=0.18 if strip is None else 0.6, zorder=0.5)
    ax.add_collection(pc, autolim=False)
    return pc


def saturation_handle(color="tab:red", label: str = SATURATION_LABEL):
    """A legend entry of :func:`mark_saturation`."""
    from matplotlib.patches import Patch
    return Patch(facecolor=color, alpha=0.3, edgecolor="none", label=label)


# --- one run -------------------------------------------------------------------------------

@styled
def plot_traces(t, r, x_c, x_jc, u, title, path, extra=None, voltage_limit: float | None = None) -> None:
    """Positions against the reference, and the voltage, of one run; a zoom on the first
    transition of a square reference; samples with ``|u|`` at ``voltage_limit`` (None: found
    from the clamp's plateau, :func:`saturation_mask`) shaded. ``extra``: further panels
    ``[(ylabel, [(label, values), ...]), ...]`` on the same time axis (disturbances, adaptive
    terms)."""
    extra = list(extra or [])
    n = 2 + len(extra)
    fig, axes = new_figure((9, 3.4 + 1.9 * (n - 1)), (PAPER_WIDTH[1], 2.1 + 1.2 * (n - 1)), n, 1,
                           sharex=True, squeeze=False)
    axes = axes[:, 0]
    a1, a2 = axes[0], axes[1]
    lines = [(t, r * 1e3, dict(color="k", ls="--", lw=1, label="reference $r$")),
             (t, x_c * 1e3, dict(color="tab:blue", lw=1.1, label="cart $x_c$")),
             (t, x_jc * 1e3, dict(color="tab:orange", ls="-.", lw=1.1, label="joint cart $x_{jc}$"))]
    for x, y, kw in lines:
        a1.plot(x, y, **kw)
    a1.set_ylabel("position (mm)")
    sat = saturation_intervals(t, u, voltage_limit)
    a2.plot(t, u, color="tab:red", lw=1)
    a2.set_ylabel("motor voltage $V_m$ (V)")
    _clip_start_spike(a2, t, u)
    for ax, (ylabel, series) in zip(axes[2:], extra):
        for k, (label, values) in enumerate(series):
            ax.plot(t, values, lw=1, ls=("-", "--", "-.", ":")[k % 4], label=label)
        ax.set_ylabel(ylabel)
        if len(series) > 1:
            legend_outside(ax, "above")
    mark_saturation(a2, sat, "tab:red")
    for ax in (a1, *axes[2:]):
        mark_saturation(ax, sat, "tab:red", strip=0)
    zoom_inset(a1, lines, first_transition(t, r), saturation=[(sat, "tab:red")])
    handles, labels = a1.get_legend_handles_labels()
    if sat:
        handles.append(saturation_handle("tab:red"))
        labels.append(SATURATION_LABEL)
    figure_legend(fig, handles, labels, ncol=2 if _SETTINGS["style"] == "paper" else len(handles))
    if title:
        a1.set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time $t$ (s)")
    save_figure(fig, path)


def _clip_start_spike(ax, t, u, frac: float = 0.05, series=None) -> None:
    """Scale a voltage axis to the run after its first ``frac`` of time when a start spike
    would flatten the rest (the spike stays visible, clipped, with a note). ``u``: the voltage,
    or the largest ``|u|`` of the curves ``series`` drawn (then fitted to those)."""
    k = max(int(frac * t.size), 1)
    if t.size < 20:
        return
    rest = float(np.max(np.abs(u[k:]))) if u[k:].size else 0.0
    peak = float(np.max(np.abs(u)))
    if rest > 0 and peak > 3 * rest:
        fit_ylim(ax, [v[k:] for v in series] if series is not None else [u[k:]], pad=0.15)
        ax.annotate(f"start: peak {peak:.2g} V (clipped)", xy=(0.01, 0.03), xycoords="axes fraction",
                    fontsize="x-small", color="0.3")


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


def plot_run(res, path, disturbance=None, reference: str | None = None, voltage_limit: float | None = None) -> None:
    """:func:`plot_traces` of a :class:`lfjc.sim.simulate.SimResult`, with the disturbance of its
    scenario (``disturbance``: ``(N, 3)`` samples) and, for AGDI, ``C_hat(t)`` and ``S(t)``.
    ``reference``: its kind, for the title; ``voltage_limit``: V, the saturation shaded."""
    title = LABELS.get(res.controller, res.controller.upper()) + (f", {reference} reference" if reference else "")
    plot_traces(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u, title, path,
                extra=disturbance_panels(disturbance) + adaptive_panels(res), voltage_limit=voltage_limit)


def plot_log(cols, title, path) -> None:
    """:func:`plot_traces` of a log read by :func:`lfjc.io.logs.read_log` or
    :func:`lfjc.io.logs.load_log`."""
    from lfjc.core.log_schema import positions
    xc, xjc = positions(cols)  # true positions of a simulation, else the measured ones
    plot_traces(cols["t"], cols["r"], cols[xc], cols[xjc], cols["u"], title, path)
