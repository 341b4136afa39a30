"""The margins study: the report and figure of :mod:`lfjc.analysis` (the loop model, its margins
and the time-domain checks live there; their names are re-exported here for the studies and
scripts that import them from this module)."""

from __future__ import annotations

import math

import numpy as np

from lfjc.analysis.loop import (  # noqa: F401 (re-exported)
                                ControllerModel, LoopModel, MAX_DELAY, PLANT_MODELS, SENSORS, build_loop,
                                controller_linearization, delayed_plant_matrices, frequency_response,
                                plant_matrices, plant_sensor_series, plant_statespace, sensor_matrices,
                                series_loop)
from lfjc.analysis.margins import (  # noqa: F401 (re-exported)
                                   N_GRID, TARGET_DELAY_MARGIN, TARGET_GAIN_MARGIN_DB, TARGET_MODULUS_MARGIN,
                                   analyze, control_margins, critical_delay, margins, target_check, _grid)
from lfjc.analysis.timedomain import (  # noqa: F401 (re-exported)
                                      closed_loop_jacobian, closed_loop_sample, closed_loop_state0,
                                      simulate_closed_loop)


def format_report(m: dict) -> str:
    """The margins as lines of text (what ``lfjc margins`` prints)."""
    def f(v, spec=".4g", unit=""):
        return "n/a" if v is None else f"{v:{spec}}{unit}"
    lines = [f"{m['controller']}, sensor {m['sensor']}, delay {m['delay_samples']:g} samples "
             f"(T_s = {m['T_s'] * 1e3:g} ms), loop broken at the plant input, {len(m['loop_states'])} states"]
    lines.append(f"closed loop: {'stable' if m['stable'] else 'UNSTABLE'}, spectral radius "
                 f"{m['spectral_radius']:.6f}")
    if m["stable"]:
        up = "inf" if m["gain_margin_up_db"] is None else f"{m['gain_margin_up_db']:.3f} dB"
        dn = "inf" if m["gain_margin_down_db"] is None else f"{m['gain_margin_down_db']:.3f} dB"
        lines.append(f"gain margin up: {up}" + (f" (phase crossover {m['phase_crossover_up_hz']:.4g} Hz)"
                                                 if m["phase_crossover_up_hz"] is not None else ""))
        lines.append(f"gain margin down: {dn}" + (f" (phase crossover {m['phase_crossover_down_hz']:.4g} Hz)"
                                                   if m["phase_crossover_down_hz"] is not None else ""))
        lines.append(f"phase margin: {f(m['phase_margin_deg'], '.3f', ' deg')} at gain crossover "
                     f"{f(m['gain_crossover_hz'], '.4g', ' Hz')}")
        ex = m.get("delay_margin_exact_samples")
        lines.append(f"delay margin: {f(m['delay_margin_samples'], '.4f', ' samples')} = "
                     f"{f(m['delay_margin_ms'], '.4f', ' ms')} (phase margin / crossover)"
                     + (f"; split-sample model: {ex:.4f} samples" if ex is not None else ""))
    else:
        lines.append(f"margins: not defined for an unstable loop (phase at the gain crossover: "
                     f"{f(m['phase_margin_deg'], '.3f', ' deg')} from -180)")
    lines.append(f"modulus margin min|1+L|: {m['modulus_margin']:.4f} at {m['modulus_margin_hz']:.4g} Hz "
                 f"(peak sensitivity {1 / m['modulus_margin']:.3g})")
    lines.append("gain crossovers: " + (", ".join(f"{x:.4g} Hz (PM {p:.2f} deg)" for x, p in
                                                 zip(m["gain_crossovers_hz"], m["phase_margins_deg"])) or "none"))
    poles = m["closed_loop_poles"]
    lines.append("closed-loop poles (largest |z| first): " + ", ".join(
        f"{re:.6f}{im:+.6f}j" if im else f"{re:.6f}" for re, im in poles))
    if m.get("warning"):
        lines.append(f"warning: {m['warning']}")
    if m["dropped_controller_states"]:
        lines.append("controller states outside the loop (do not change L): "
                     + ", ".join(m["dropped_controller_states"]))
    t = m["targets"]
    mark = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    lines.append(f"targets: delay margin >= 1 sample {mark(t['delay_margin_ge_1_sample'])}; "
                 f"GM up >= 6 dB {mark(t['gain_margin_up_ge_6_db'])}; "
                 f"GM down >= 6 dB {mark(t['gain_margin_down_ge_6_db'])}; "
                 f"modulus margin >= 0.5 {mark(t['modulus_margin_ge_0_5'])}")
    return "\n".join(lines)



# ---------------------------------------------------------------- figure

def plot_margins(loop: LoopModel, m: dict, path) -> None:
    """Bode (magnitude, phase) and Nyquist plots of ``L`` in one figure, written atomically."""
    from lfjc.io.plots import styled
    styled(_draw_margins)(loop, m, path)


def _draw_margins(loop: LoopModel, m: dict, path) -> None:
    from lfjc.io.plots import PAPER_WIDTH, figure_legend, new_figure, save_figure
    T = loop.T_s
    w = _grid(T)
    Lw = loop.response(w)
    f = w / (2 * math.pi)
    fig = new_figure((12, 7.0), (PAPER_WIDTH[2], 4.2), None)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1])
    am, ap, an = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[:, 1])
    am.semilogx(f, 20 * np.log10(np.abs(Lw)), color="tab:blue")
    am.axhline(0, color="k", lw=0.8)
    am.set_ylabel("|L| (dB)")
    ph = np.degrees(np.unwrap(np.angle(Lw)))
    ph -= 360.0 * round((ph[np.argmin(np.abs(np.abs(Lw) - 1))] - (-180.0 + (m["phase_margin_deg"] or 0))) / 360.0) \
        if m["phase_margin_deg"] is not None else 0.0
    ap.semilogx(f, ph, color="tab:blue")
    for k in range(-5, 3):
        ap.axhline(-180 + 360 * k, color="k", lw=0.6, ls=":")
    ap.set_ylim(ph.min() - 20, ph.max() + 20)
    ap.set_ylabel("phase of L (deg)")
    ap.set_xlabel("frequency (Hz)")
    for x in m["gain_crossovers_hz"]:
        am.axvline(x, color="tab:red", lw=0.8, ls="--")
        ap.axvline(x, color="tab:red", lw=0.8, ls="--")
    for a in (am, ap):
        a.grid(True, which="both", alpha=0.3)
        a.set_xlim(f[0], f[-1])

    an.plot(Lw.real, Lw.imag, color="tab:blue", label="L, 0 to Nyquist")
    an.plot(Lw.real, -Lw.imag, color="tab:blue", ls="--", lw=0.8, label="mirror")
    an.plot([-1], [0], "r+", ms=12)
    th = np.linspace(0, 2 * np.pi, 200)
    an.plot(np.cos(th), np.sin(th), color="k", lw=0.6, ls=":", label="unit circle")
    mm = m["modulus_margin"]
    an.plot(-1 + mm * np.cos(th), mm * np.sin(th), color="tab:red", lw=0.8, label=f"|1+L| = {mm:.3g}")
    an.plot(-1 + 0.5 * np.cos(th), 0.5 * np.sin(th), color="tab:green", lw=0.8, ls="--",
            label="target 0.5")
    an.set_xlim(-3, 1.5)
    an.set_ylim(-2.5, 2.5)
    an.set_aspect("equal")
    an.grid(True, alpha=0.3)
    an.set_xlabel("Re L")
    an.set_ylabel("Im L")
    figure_legend(fig, *an.get_legend_handles_labels(), where="lower")
    fmt = lambda v, s="": "n/a" if v is None else f"{v:.3g}{s}"  # noqa: E731
    gm = lambda v: "inf" if v is None else f"{v:.3g} dB"  # noqa: E731  (stable loop: None = unbounded)
    if m["stable"]:
        title = (f"GM +{gm(m['gain_margin_up_db'])} / -{gm(m['gain_margin_down_db'])}, "
                 f"PM {fmt(m['phase_margin_deg'], ' deg')}, DM {fmt(m['delay_margin_samples'])} samples, "
                 f"min|1+L| {m['modulus_margin']:.3g}")
    else:
        title = f"closed loop UNSTABLE (spectral radius {m['spectral_radius']:.4f})"
    am.set_title(f"{loop.controller.upper()}, sensor {loop.sensor}, delay {loop.delay:g} samples:\n{title}")
    an.set_title("Nyquist (zoom at -1)")
    save_figure(fig, path)
