"""The paper's simulation study (Section 5.1, Tables 1-2, Figs. 4-6) and the equal-effort sweep.

:func:`run_compare` simulates LQR, GDI and AGDI on the square and sine scenarios of the
config under one protocol (same T_s, voltage limit and sensor path for all three), sweeps
each controller's aggressiveness (LQR: R scaled; GDI/AGDI: every loop and prefilter time
constant scaled, :func:`lfjc.derive.agdi.scale_bandwidth`) and writes, atomically,
``results.json``, ``report.md`` and the figures ``fig4_square.png``, ``fig5_sine.png``,
``fig6_voltage.png``, ``fig_tradeoff.png`` into the output directory.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from lfjc.derive.cards import PAPER_LAWS, TWO_LOOP_LAWS
from lfjc.core.atomic import write_text_atomic
from lfjc.derive import LABELS
from lfjc.sim.metrics import ITAE_UNITS, compute_metrics, itae

SCENARIOS = ("square", "sine")
# Paper's Tables 1-2 (simulation; ITAE, units and T not stated by the paper).
PAPER_ITAE = {
    "xjc": {"LQR": {"square": 6.0151, "sine": 5.8577}, "GDI": {"square": 6.8580, "sine": 5.3998},
            "AGDI": {"square": 5.9822, "sine": 1.2352}},
    "xc": {"LQR": {"square": 4.6260, "sine": 5.2164}, "GDI": {"square": 3.7727, "sine": 4.7601},
           "AGDI": {"square": 3.3902, "sine": 0.4368}},
}
# Aggressiveness sweeps: LQR's R multiplied by these (smaller = more aggressive); the two-loop
# laws' time scale divided by these bandwidth factors (larger = more aggressive).
LQR_R_SCALES = (0.1, 0.3, 1.0, 3.0, 10.0, 100.0)
BANDWIDTH_SCALES = (0.5, 0.7, 1.0, 1.4, 2.0)


def _metrics(res, square: bool) -> dict:
    return compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u, square)


def deflection_itae(cfg, res) -> float:
    """ITAE of the spring deflection ``(m_jc r'' + B_eqjc r') / K_s`` that eq. 2 demands when
    the joint cart follows r exactly (m s^2). For any run ``ITAE_xc + ITAE_xjc >=
    ITAE(x_c - x_jc)`` (triangle inequality), and ``x_c - x_jc`` is this deflection whenever
    the joint cart tracks: both carts cannot be ahead of it at once."""
    pl = cfg.plant
    d = (pl.m_jc * res.ref[:, 2] + pl.B_eqjc * res.ref[:, 1]) / pl.K_s
    return itae(res.t, d)


def _finite(v) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None


def run_compare(cfg, out_dir, duration: float | None = None, sensor: str = "ideal",
                sweep: bool = True, figures: bool = True, fmt: str = "png") -> dict:
    """Run the study and write its files into ``out_dir`` (created if missing).

    Parameters
    ----------
    cfg : lfjc.core.config.Config
        Validated configuration (plant, limits, sampling, reference, gains).
    out_dir : path
        Output directory.
    duration : float, optional
        Simulated time T in s (default ``cfg.reference.duration``).
    sensor : {"ideal", "rig"}
        Measurement path shared by all three controllers.
    sweep, figures : bool
        Run the equal-effort sweep / draw the figures (both on for the CLI).

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    from lfjc.derive import build_controller
    from lfjc.derive.agdi import scale_bandwidth
    from lfjc.derive.lqr import lqr_gain
    from lfjc.sim.simulate import ClosedLoop

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    T = cfg.reference.duration if duration is None else float(duration)

    loops, runs, sim = {}, {}, {s: {} for s in SCENARIOS}
    for name in PAPER_LAWS:
        law = build_controller(name, cfg)
        loops[name] = ClosedLoop(cfg, law, sensor)
        for sc in SCENARIOS:
            res = loops[name].run(sc, T)
            runs[(name, sc)] = res
            m = _metrics(res, sc == "square")
            sim[sc][LABELS[name]] = {k: _finite(m[k]) for k in
                                     ("itae_xc", "itae_xjc", "peak_u", "rms_u", "iae_xc", "iae_xjc")}
            sim[sc][LABELS[name]]["itae_deflection"] = itae(res.t, res.x[:, 0] - res.x[:, 1])
    t_main = time.perf_counter()
    bound = {sc: deflection_itae(cfg, runs[("lqr", sc)]) for sc in SCENARIOS}

    # Figs. 4-6 are drawn in a forked child while this process runs the other deviation and
    # the sweep (two cores; matplotlib is the slowest part of the study).
    child = _start_child(_time_figures, runs, out, sensor, fmt, cfg.limits.voltage_limit) if figures else None
    # The other deviation function, reported beside the configured one (formulation note 1.7).
    other = "quadratic" if cfg.two_loop.deviation == "linear" else "linear"
    cfg_o = cfg.replace("two_loop", deviation=other)
    deviation = {cfg.two_loop.deviation: {sc: {LABELS[n]: sim[sc][LABELS[n]] for n in TWO_LOOP_LAWS}
                                          for sc in SCENARIOS}, other: {sc: {} for sc in SCENARIOS}}
    for name in TWO_LOOP_LAWS:
        cl = ClosedLoop(cfg_o, build_controller(name, cfg_o), sensor)
        for sc in SCENARIOS:
            m = _metrics(cl.run(sc, T), sc == "square")
            deviation[other][sc][LABELS[name]] = {k: _finite(m[k]) for k in
                                                  ("itae_xc", "itae_xjc", "peak_u", "rms_u")}
    t_dev = time.perf_counter()

    tradeoff = {sc: {} for sc in SCENARIOS}
    if sweep:
        for sc in SCENARIOS:
            pts = []
            for r_scale in LQR_R_SCALES:
                m = _metrics(loops["lqr"].run(sc, T, p=lqr_gain(cfg, r_scale).ravel()), False)
                pts.append([m["rms_u"], m["itae_xc"], m["itae_xjc"]])
            tradeoff[sc]["LQR"] = pts
            for name in TWO_LOOP_LAWS:
                pts = []
                for s in BANDWIDTH_SCALES:
                    p = scale_bandwidth(loops[name].law, s)
                    m = _metrics(loops[name].run(sc, T, p=p), False)
                    pts.append([m["rms_u"], m["itae_xc"], m["itae_xjc"]])
                tradeoff[sc][LABELS[name]] = pts
    t_sweep = time.perf_counter()

    rc = cfg.reference
    results = {
        "scenario": {"square": {"frequency_hz": rc.frequency, "amplitude_m": rc.amplitude,
                                "offset_m": rc.offset},
                     "sine": {"frequency_hz": rc.frequency, "amplitude_m": rc.amplitude,
                              "offset_m": rc.offset},
                     "sensor": sensor, "T_s": cfg.sampling.T_s,
                     "voltage_limit_V": cfg.limits.voltage_limit,
                     "deviation": cfg.two_loop.deviation, "prefilter": cfg.two_loop.prefilter,
                     "config": str(cfg.path), "config_sha256": cfg.sha256},
        "units": f"ITAE in {ITAE_UNITS} (integral of t |e| dt, trapezoid over the samples), "
                 "IAE in m s, voltages in V, T in s",
        "T": T,
        "sim": sim,
        "ratio_to_lqr": {sc: {lab: {"itae_xc": sim[sc][lab]["itae_xc"] / sim[sc]["LQR"]["itae_xc"],
                                    "itae_xjc": sim[sc][lab]["itae_xjc"] / sim[sc]["LQR"]["itae_xjc"]}
                              for lab in ("GDI", "AGDI")} for sc in SCENARIOS},
        "paper_ratio_to_lqr": {sc: {lab: {"itae_xc": PAPER_ITAE["xc"][lab][sc] / PAPER_ITAE["xc"]["LQR"][sc],
                                          "itae_xjc": PAPER_ITAE["xjc"][lab][sc] / PAPER_ITAE["xjc"]["LQR"][sc]}
                                    for lab in ("GDI", "AGDI")} for sc in SCENARIOS},
        "deviation_study": deviation,
        "deflection_bound": bound,
        "tradeoff": tradeoff,
        "tradeoff_axes": {"point": ["rms_u [V]", f"itae_xc [{ITAE_UNITS}]", f"itae_xjc [{ITAE_UNITS}]"],
                          "LQR_R_scales": list(LQR_R_SCALES),
                          "two_loop_bandwidth_scales": list(BANDWIDTH_SCALES)},
    }
    if figures:
        _tradeoff_figure(tradeoff, out, T, sensor, fmt)
        _join_child(child)
    t_fig = time.perf_counter()
    results["figure_format"] = fmt
    results["timing_s"] = {"main_runs": t_main - t_start, "deviation_runs": t_dev - t_main,
                           "sweep": t_sweep - t_dev, "figures": t_fig - t_sweep}
    write_text_atomic(out / "report.md", render_report(results))
    write_text_atomic(out / "results.json", json.dumps(results, indent=2, sort_keys=False) + "\n")
    return results


def _start_child(fn, *args):
    """``fn(*args)`` in a forked process (falls back to running it here)."""
    import multiprocessing as mp
    try:
        ctx = mp.get_context("fork")
    except ValueError:
        fn(*args)
        return None
    proc = ctx.Process(target=fn, args=args, daemon=True)
    proc.start()
    return proc


def _join_child(proc) -> None:
    if proc is None:
        return
    proc.join()
    if proc.exitcode != 0:
        raise RuntimeError(f"drawing figures 4-6 failed (exit code {proc.exitcode})")


# --- report ------------------------------------------------------------------------------

def _ratio(a, b):
    return a / b if (a is not None and b) else float("nan")


def render_report(res: dict) -> str:
    """The study as Markdown: tables laid out like the paper's Tables 1-2 plus ratios."""
    sim, T = res["sim"], res["T"]
    sc = res["scenario"]
    fx = res.get("figure_format", "png")
    lines = [
        "# LQR, GDI and AGDI on the paper's scenarios (Tables 1-2 layout)",
        "",
        f"Sensor path: `{sc['sensor']}`; T = {T:g} s; T_s = {sc['T_s']:g} s; voltage limit "
        f"{sc['voltage_limit_V']:g} V; deviation `{sc['deviation']}`; prefilter `{sc['prefilter']}`; "
        f"config `{sc['config']}` (sha256 {sc['config_sha256'][:12]}).",
        f"Units: {res['units']}. The paper states neither T nor units: compare ratios.",
        "",
        f"Every table and figure below: `{compare_command(res)}` (add `--style paper` for print figures "
        "3.5 in or 7 in wide, `--figsize W,H` in inches, `--dpi N`).",
        "",
    ]
    for key, title, table in (("itae_xjc", "x_jc", "Table 1"), ("itae_xc", "x_c", "Table 2")):
        pk = "xjc" if key == "itae_xjc" else "xc"
        lines += [f"## ITAE of {title} ({table} layout)", "",
                  "| Controller | Square | ratio to LQR | paper ratio | Sine | ratio to LQR | paper ratio |",
                  "|---|---|---|---|---|---|---|"]
        for lab in ("LQR", "GDI", "AGDI"):
            row = [lab]
            for s in SCENARIOS:
                v = sim[s][lab][key]
                row += [f"{v:.4g}", f"{_ratio(v, sim[s]['LQR'][key]):.3f}",
                        f"{PAPER_ITAE[pk][lab][s] / PAPER_ITAE[pk]['LQR'][s]:.3f}"]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    lines += [_figure(f"fig4_square.{fx}", "Fig. 4 analogue, square reference: positions, tracking error, "
                      "difference to AGDI (a zoom on the first step)"), "",
              _figure(f"fig5_sine.{fx}", "Fig. 5 analogue, sine reference: positions, tracking error, "
                      "difference to AGDI"), ""]
    lines += ["## Voltage", "", "| Controller | peak abs(u) square (V) | RMS u square (V) | peak abs(u) sine (V) | RMS u sine (V) |",
              "|---|---|---|---|---|"]
    for lab in ("LQR", "GDI", "AGDI"):
        lines.append(f"| {lab} | {sim['square'][lab]['peak_u']:.3g} | {sim['square'][lab]['rms_u']:.3g} | "
                     f"{sim['sine'][lab]['peak_u']:.3g} | {sim['sine'][lab]['rms_u']:.3g} |")
    lines += ["", _figure(f"fig6_voltage.{fx}", "Fig. 6 analogue: motor voltage of both references (shaded: "
                          "|u| at the voltage limit)"), ""]
    best = {f"{s} {k}": min(("LQR", "GDI", "AGDI"), key=lambda lab: sim[s][lab][k])
            for s in SCENARIOS for k in ("itae_xc", "itae_xjc")}
    won = sum(v == "AGDI" for v in best.values())
    lines += ["## Ordering", "",
              f"AGDI has the lowest ITAE in {won} of 4 cells of this sensor path "
              f"(the paper claims 4 of 4 per table pair):", ""]
    lines += [f"- {k}: lowest is {v}" for k, v in best.items()]
    lines.append("")
    b = res.get("deflection_bound", {}).get("sine")
    if b is not None:
        L = sim["sine"]["LQR"]
        need = PAPER_ITAE["xc"]["AGDI"]["sine"] / PAPER_ITAE["xc"]["LQR"]["sine"] * L["itae_xc"] + \
            PAPER_ITAE["xjc"]["AGDI"]["sine"] / PAPER_ITAE["xjc"]["LQR"]["sine"] * L["itae_xjc"]
        lines += ["## Why the paper's two sine ratios cannot both be met", "",
                  "For any run ITAE(x_c) + ITAE(x_jc) >= ITAE(x_c - x_jc), and while the joint cart "
                  "follows the sine the spring deflection x_c - x_jc is (m_jc r'' + B_eqjc r')/K_s "
                  f"(eq. 2), whose ITAE over T is {b:.4g} m s^2. The paper's AGDI ratios "
                  f"(0.084, 0.211) applied to this LQR give ITAE(x_c) + ITAE(x_jc) = {need:.4g} m s^2"
                  + (" < the deflection's: infeasible for any controller whose joint cart tracks." if need < b
                     else "."),
                  "", "| controller | ITAE x_c + ITAE x_jc | ITAE(x_c - x_jc) |", "|---|---|---|"]
        for lab in ("LQR", "GDI", "AGDI"):
            c = sim["sine"][lab]
            lines.append(f"| {lab} | {c['itae_xc'] + c['itae_xjc']:.4g} | {c['itae_deflection']:.4g} |")
        lines.append("")
    lines += ["## Both deviation functions (GDI, AGDI)", "",
              "| deviation | controller | ITAE x_c square | ITAE x_jc square | ITAE x_c sine | ITAE x_jc sine | peak abs(u) square (V) |",
              "|---|---|---|---|---|---|---|"]
    for dev, d in res["deviation_study"].items():
        for lab in ("GDI", "AGDI"):
            q, s = d["square"][lab], d["sine"][lab]
            lines.append(f"| {dev} | {lab} | {_fmt(q['itae_xc'])} | {_fmt(q['itae_xjc'])} | "
                         f"{_fmt(s['itae_xc'])} | {_fmt(s['itae_xjc'])} | {_fmt(q['peak_u'])} |")
    lines.append("")
    if any(res["tradeoff"][s] for s in SCENARIOS):
        lines += [f"## Equal-effort sweep (fig_tradeoff.{fx})", "",
                  "Each point: RMS voltage (V), ITAE x_c, ITAE x_jc. LQR: R scaled by "
                  f"{res['tradeoff_axes']['LQR_R_scales']}; GDI/AGDI: bandwidths scaled by "
                  f"{res['tradeoff_axes']['two_loop_bandwidth_scales']}.", ""]
        for s in SCENARIOS:
            lines += [f"### {s}", "", "| controller | RMS u (V) | ITAE x_c | ITAE x_jc |", "|---|---|---|---|"]
            for lab, pts in res["tradeoff"][s].items():
                for p in pts:
                    lines.append(f"| {lab} | {p[0]:.3g} | {_fmt(p[1])} | {_fmt(p[2])} |")
            lines.append("")
        lines += [_figure(f"fig_tradeoff.{fx}", "ITAE against RMS voltage along the sweeps; GDI relative to AGDI"), ""]
    lines += [f"Figures (sensor path '{res['scenario']['sensor']}'): fig4_square.{fx} (Fig. 4 analogue), "
              f"fig5_sine.{fx} (Fig. 5), fig6_voltage.{fx} (Fig. 6), fig_tradeoff.{fx}.", ""]
    return "\n".join(lines)


def compare_command(res: dict) -> str:
    """The ``lfjc compare`` command line that writes this study (``--out DIR`` left to the reader)."""
    sc = res["scenario"]
    cmd = f"lfjc compare --out DIR --sensor {sc['sensor']} --duration {res['T']:g}"
    if sc.get("config") and not str(sc["config"]).endswith("configs/lfjc_default.toml"):
        cmd += f" --config {sc['config']}"
    fx = res.get("figure_format", "png")
    return cmd + (f" --format {fx}" if fx != "png" else "")


def _figure(name: str, caption: str) -> str:
    """A figure of the report: embedded (PNG, SVG) or linked (PDF), with its caption."""
    link = f"![{caption}]({name})" if not name.endswith(".pdf") else f"[{caption}]({name})"
    return f"{link}\n\nFigure `{name}`: {caption}."


def _fmt(v):
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.4g}"


# --- figures -----------------------------------------------------------------------------

DECIMATE = 4  # plotted samples: every 4th (4 ms at 1 kHz), finer than the figure resolves
BASELINE = "agdi"  # the difference columns show each other controller minus this one


def _time_figures(runs, out: Path, sensor: str, fmt: str = "png", voltage_limit: float | None = None) -> None:
    """Figs. 4-6 analogues: per reference, positions against the reference (a zoom on the
    first step), the tracking error and the difference of each controller to AGDI (the
    curves coincide at the scale of the first column); the voltages of both references.
    Samples with ``|u|`` at ``voltage_limit`` (None: the clamp's plateau) are shaded in the
    voltage panels and marked by a strip per controller in the others."""
    from lfjc.io.plots import styled
    styled(_draw_time_figures)(runs, out, sensor, fmt, voltage_limit)


def _draw_time_figures(runs, out, sensor, fmt, voltage_limit) -> None:
    from lfjc.io.plots import (PAPER_WIDTH, SATURATION_LABEL, _clip_start_spike, figure_legend, first_transition,
                               fit_ylim, legend_outside, length_scale, mark_saturation, new_figure,
                               saturation_handle, saturation_intervals, save_figure, style, zoom_inset)

    names = PAPER_LAWS
    sat = {key: saturation_intervals(r.t, r.u, voltage_limit) for key, r in runs.items()}
    for sc, fname in (("square", f"fig4_square.{fmt}"), ("sine", f"fig5_sine.{fmt}")):
        fig, axes = new_figure((15, 7.0), (PAPER_WIDTH[2], 4.4), 2, 3, sharex=True)
        r0 = runs[("lqr", sc)]
        t = r0.t[::DECIMATE]
        ref = r0.ref[::DECIMATE, 0]
        window = first_transition(t, ref) if sc == "square" else None
        marks = [(sat[(n, sc)], style(n)["color"]) for n in names]
        for row, (idx, lab) in enumerate(((0, "cart $x_c$"), (1, "joint cart $x_{jc}$"))):
            ax, ax_e, ax_d = axes[row]
            lines = [(t, ref * 1e3, dict(color="k", ls=":", lw=1, label="reference $r$"))]
            err, diff = {}, {}
            base = runs[(BASELINE, sc)].x[::DECIMATE, idx]
            for name in names:
                x = runs[(name, sc)].x[::DECIMATE, idx]
                lines.append((t, x * 1e3, style(name, t.size)))
                err[name] = x - ref
                if name != BASELINE:
                    diff[name] = x - base
            for x, y, kw in lines:
                ax.plot(x, y, **kw)
            # the sine's start transient would hide the steady error: scale to the rest
            k0 = t.size // 5 if sc == "sine" else 0
            fe, ue = length_scale(np.concatenate([e[k0:] for e in err.values()]))
            fd, ud = length_scale(np.concatenate([d[k0:] for d in diff.values()]))
            for name in names:
                ax_e.plot(t, err[name] * fe, **style(name, t.size, lw=1.0))
                if name in diff:
                    ax_d.plot(t, diff[name] * fd, **{**style(name, t.size, lw=1.0),
                                                       "label": f"{style(name)['label']} - AGDI"})
            if k0:
                fit_ylim(ax_e, [v[k0:] * fe for v in err.values()], pad=0.08)
                fit_ylim(ax_d, [v[k0:] * fd for v in diff.values()], pad=0.08)
            for a in (ax, ax_e, ax_d):
                for k, (iv, color) in enumerate(marks):
                    mark_saturation(a, iv, color, strip=k)
            zoom_inset(ax, lines, window)
            ax.set_ylabel(f"{lab} (mm)")
            ax_e.set_ylabel(f"{lab} $- r$ ({ue})")
            ax_d.set_ylabel(f"{lab} difference ({ud})")
            for a in (ax, ax_e, ax_d):
                a.grid(True, alpha=0.3)
        axes[0, 0].set_title(f"{sc} reference: position")
        axes[0, 1].set_title("tracking error")
        legend_outside(axes[0, 2], "above", ncol=2)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        if any(iv for iv, _ in marks):
            handles.append(saturation_handle("0.4", f"{SATURATION_LABEL} (strip per controller)"))
            labels.append(handles[-1].get_label())
        figure_legend(fig, handles, labels)
        for a in axes[1]:
            a.set_xlabel("time $t$ (s)")
        save_figure(fig, out / fname)

    fig, axes = new_figure((9, 7.0), (PAPER_WIDTH[1], 4.2), 2, 1, sharex=True)
    for ax, sc in zip(axes, SCENARIOS):
        lines = []
        t = runs[("lqr", sc)].t[::DECIMATE]
        for name in names:
            r = runs[(name, sc)]
            lines.append((t, r.u[::DECIMATE], style(name, t.size, lw=1.0)))
            ax.plot(*lines[-1][:2], **lines[-1][2])
        marks = [(sat[(n, sc)], style(n)["color"]) for n in names]
        for iv, color in marks:
            mark_saturation(ax, iv, color)
        ax.set_ylabel("motor voltage $V_m$ (V)")
        ax.set_title(f"{sc} reference")
        ax.grid(True, alpha=0.3)
        if sc == "sine":
            _clip_start_spike(ax, t, np.max(np.abs(np.vstack([ln[1] for ln in lines])), axis=0),
                              series=[ln[1] for ln in lines])
        else:
            zoom_inset(ax, lines, first_transition(t, runs[("lqr", sc)].ref[::DECIMATE, 0]), saturation=marks)
    handles, labels = axes[0].get_legend_handles_labels()
    if any(sat.values()):
        handles.append(saturation_handle("0.4"))
        labels.append(SATURATION_LABEL)
    figure_legend(fig, handles, labels)
    axes[1].set_xlabel("time $t$ (s)")
    save_figure(fig, out / f"fig6_voltage.{fmt}")


def _tradeoff_figure(tradeoff, out: Path, T: float, sensor: str, fmt: str = "png") -> None:
    """ITAE against RMS voltage along each controller's aggressiveness sweep (LQR: R scaled by
    ``LQR_R_SCALES``; GDI/AGDI: bandwidth scaled by ``BANDWIDTH_SCALES``); the default gains
    (scale 1) are the filled large markers."""
    from lfjc.io.plots import styled
    styled(_draw_tradeoff_figure)(tradeoff, out, T, sensor, fmt)


def _draw_tradeoff_figure(tradeoff, out, T, sensor, fmt) -> None:
    from lfjc.io.plots import PAPER_WIDTH, figure_legend, legend_outside, new_figure, save_figure, style

    defaults = {"lqr": LQR_R_SCALES.index(1.0), "gdi": BANDWIDTH_SCALES.index(1.0),
                "agdi": BANDWIDTH_SCALES.index(1.0)}
    fig, axes = new_figure((15, 8.0), (PAPER_WIDTH[2], 5.0), 2, 3, gridspec_kw={"width_ratios": (1, 1, 0.8)})
    for i, sc in enumerate(SCENARIOS):
        for j, (col, lab) in enumerate(((1, "$x_c$"), (2, "$x_{jc}$"))):
            ax = axes[i, j]
            for name in PAPER_LAWS:
                pts = np.array(tradeoff[sc].get(LABELS[name], []), float)
                if not pts.size:
                    continue
                st = style(name)
                st.pop("markevery", None)
                st["mfc"] = "none"
                ax.plot(pts[:, 0], pts[:, col], **st)
                d = defaults[name]
                ax.plot(pts[d, 0], pts[d, col], st["marker"], color=st["color"], ms=2.2 * st["ms"], mec="k",
                        label="_default")
            ax.set_yscale("log")
            ax.set_xlabel("RMS voltage (V)")
            ax.set_ylabel(f"ITAE {lab} ({ITAE_UNITS.replace('^2', '$^2$')})")
            ax.set_title(f"{sc} reference, {lab}")
            ax.grid(True, which="both", alpha=0.3)
        # GDI and AGDI nearly coincide on the left: their ratio along the same bandwidth sweep
        ax = axes[i, 2]
        g = np.array(tradeoff[sc].get("GDI", []), float)
        a = np.array(tradeoff[sc].get("AGDI", []), float)
        if g.size and a.size:
            for col, lab, ls, mk in ((1, "$x_c$", "-", "o"), (2, "$x_{jc}$", "--", "s")):
                ax.plot(BANDWIDTH_SCALES, g[:, col] / a[:, col], ls=ls, marker=mk, color="0.25", mfc="none",
                        label=f"ITAE {lab}")
            ax.plot(BANDWIDTH_SCALES, g[:, 0] / a[:, 0], ls=":", marker="^", color="tab:red", mfc="none",
                    label="RMS voltage")
            ax.axhline(1.0, color="k", lw=0.8)
            ax.set_xscale("log")
            ax.set_xticks(BANDWIDTH_SCALES, [f"{v:g}" for v in BANDWIDTH_SCALES])
            ax.minorticks_off()
        ax.set_xlabel("bandwidth scale (1 = default gains)")
        ax.set_ylabel("GDI / AGDI")
        ax.set_title(f"{sc}: GDI relative to AGDI")
        ax.grid(True, alpha=0.3)
    legend_outside(axes[0, 2], "right")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    figure_legend(fig, handles, labels)
    sweep = (f"swept: LQR R x {', '.join(f'{v:g}' for v in LQR_R_SCALES)}; GDI/AGDI bandwidth x "
             f"{', '.join(f'{v:g}' for v in BANDWIDTH_SCALES)}; large filled marker: default gains")
    fig.supxlabel(sweep, fontsize="small")
    save_figure(fig, out / f"fig_tradeoff.{fmt}")
