"""The paper's ordering under the paper's apparent conditions (``lfjc paper-conditions``).

The paper reports AGDI lowest in all 8 cells of Tables 1-2 but states neither its horizon T,
nor its sample rate, nor whether the reference was shaped, nor how its LQR was weighted.
This study searches that family instead of choosing one point of it: every combination of

    prefilter     the config's, or "none" (the paper's raw reference)
    deviation     linear, quadratic (the paper's n e^2)
    LQR           Bryson's rule with R scaled by 1, 10, 100 (ever weaker baselines)
    T             10 s, 20 s
    sample rate   the config's and 500 Hz (Quanser's IP02 courseware)

runs LQR, GDI and AGDI on the square and the sine (ideal sensing, the config's plant and
limits) and counts the cells where AGDI is lowest. ``report.md`` names every condition
under which AGDI wins all 4 cells (the paper's claim per table pair), or states that none
does, with the best condition found; ``results.json`` holds every cell.

A second part draws the Pareto front of ITAE x_c against ITAE x_jc over the outer loop's
compromise weight ``w`` (GDI and AGDI) beside the LQR's R sweep, with the spring-deflection
bound ``ITAE x_c + ITAE x_jc >= ITAE(deflection)`` (:func:`lfjc.studies.compare.deflection_itae`) and the
point the paper's AGDI/LQR ratios give against this project's LQR (``pareto_sine.png``,
``pareto_square.png``).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np

from lfjc.derive.cards import PAPER_LAWS
from lfjc.core.atomic import write_text_atomic
from lfjc.studies.compare import PAPER_ITAE, SCENARIOS, deflection_itae
from lfjc.derive import LABELS
from lfjc.sim.metrics import ITAE_UNITS, itae

STUDY = PAPER_LAWS
CELLS = tuple((sc, key) for sc in SCENARIOS for key in ("itae_xc", "itae_xjc"))
LQR_R_SCALES = (1.0, 10.0, 100.0)
HORIZONS = (10.0, 20.0)
W_SWEEP = (0.0, 0.25, 0.5, 1.0, 1.9229, 4.0, 8.0, 16.0)
PARETO_R_SCALES = (0.1, 0.3, 1.0, 3.0, 10.0, 100.0)


def _itae_pair(res) -> dict:
    r = res.ref[:, 0]
    return {"itae_xc": itae(res.t, res.x[:, 0] - r), "itae_xjc": itae(res.t, res.x[:, 1] - r)}


def conditions(cfg, quick: bool = False):
    """The structural part of the family: ``[(label dict, config)]``."""
    prefilters = (cfg.two_loop.prefilter,) + (() if cfg.two_loop.prefilter == "none" else ("none",))
    rates = (cfg.sampling.sample_rate,) + (() if cfg.sampling.sample_rate == 500.0 else (500.0,))
    if quick:
        prefilters, rates = prefilters[:1] + prefilters[-1:], rates[:1]
    out = []
    for pre, dev, rate in itertools.product(prefilters, ("linear", "quadratic"), rates):
        c = cfg.replace("two_loop", prefilter=pre, deviation=dev).replace("sampling", sample_rate=rate)
        out.append(({"prefilter": pre, "deviation": dev, "sample_rate_hz": rate}, c))
    return out


def run_conditions(cfg, quick: bool = False) -> list[dict]:
    """Every condition of the family with its 4 cells per controller and AGDI's wins."""
    from lfjc.derive import build_controller
    from lfjc.derive.lqr import lqr_gain
    from lfjc.sim.simulate import ClosedLoop

    horizons = HORIZONS[:1] if quick else HORIZONS
    r_scales = LQR_R_SCALES[::2] if quick else LQR_R_SCALES
    rows = []
    for label, c in conditions(cfg, quick):
        loops = {n: ClosedLoop(c, build_controller(n, c), "ideal") for n in STUDY}
        for T in horizons:
            two_loop = {n: {sc: _itae_pair(loops[n].run(sc, T)) for sc in SCENARIOS} for n in ("gdi", "agdi")}
            for rs in r_scales:
                K = lqr_gain(c, rs).ravel()
                cells = {"LQR": {sc: _itae_pair(loops["lqr"].run(sc, T, p=K)) for sc in SCENARIOS},
                         "GDI": two_loop["gdi"], "AGDI": two_loop["agdi"]}
                best = {f"{sc} {k}": min(cells, key=lambda lab: cells[lab][sc][k]) for sc, k in CELLS}
                rows.append({**label, "lqr_r_scale": rs, "T": T, "itae": cells, "lowest": best,
                             "agdi_wins": sum(v == "AGDI" for v in best.values()),
                             "agdi_ratio_to_lqr": {f"{sc} {k}": cells["AGDI"][sc][k] / cells["LQR"][sc][k]
                                                   for sc, k in CELLS}})
    return rows


def run_pareto(cfg, T: float | None = None) -> dict:
    """ITAE x_c and x_jc over ``w`` (GDI, AGDI) and over LQR's R (ideal sensing)."""
    from lfjc.derive import build_controller
    from lfjc.derive.lqr import lqr_gain
    from lfjc.sim.simulate import ClosedLoop

    T = cfg.reference.duration if T is None else T
    out = {}
    lqr = ClosedLoop(cfg, build_controller("lqr", cfg), "ideal")
    for sc in SCENARIOS:
        base = lqr.run(sc, T)
        pts = {"LQR": [[rs, *_itae_pair(lqr.run(sc, T, p=lqr_gain(cfg, rs).ravel())).values()]
                       for rs in PARETO_R_SCALES]}
        for n in ("gdi", "agdi"):
            loop = ClosedLoop(cfg, build_controller(n, cfg), "ideal")
            i_w = loop.law.param_names.index("w")
            series = []
            for w in W_SWEEP:
                p = loop.law.p.copy()
                p[i_w] = w
                series.append([w, *_itae_pair(loop.run(sc, T, p=p)).values()])
            pts[LABELS[n]] = series
        lq = _itae_pair(base)
        paper = [PAPER_ITAE["xc"]["AGDI"][sc] / PAPER_ITAE["xc"]["LQR"][sc] * lq["itae_xc"],
                 PAPER_ITAE["xjc"]["AGDI"][sc] / PAPER_ITAE["xjc"]["LQR"][sc] * lq["itae_xjc"]]
        out[sc] = {"points": pts, "deflection_bound": deflection_itae(cfg, base), "paper_point": paper,
                   "default_w": float(cfg.two_loop.w)}
    return out


def render_report(rows: list[dict], pareto: dict, cfg) -> str:
    n = len(rows)
    full = [r for r in rows if r["agdi_wins"] == 4]
    best = max(rows, key=lambda r: (r["agdi_wins"], -max(r["agdi_ratio_to_lqr"].values())))
    hist = {k: sum(r["agdi_wins"] == k for r in rows) for k in range(5)}
    lines = ["# The paper's ordering under the paper's apparent conditions", "",
             f"Config `{cfg.path}` (sha256 {cfg.sha256[:12]}), ideal sensing, voltage limit "
             f"{cfg.limits.voltage_limit:g} V, ITAE in {ITAE_UNITS}. {n} conditions: prefilter x deviation x "
             f"LQR R scale x T x sample rate (module docstring of `lfjc.studies.paper_conditions`).", "",
             "## Cells where AGDI is lowest (of 4)", "",
             "| AGDI lowest in | conditions |", "|---|---|"]
    lines += [f"| {k} of 4 | {hist[k]} |" for k in range(5)]
    lines.append("")
    if full:
        lines += ["AGDI is lowest in every cell under these conditions:", "",
                  "| prefilter | deviation | sample rate (Hz) | LQR R scale | T (s) |", "|---|---|---|---|---|"]
        lines += [f"| {r['prefilter']} | {r['deviation']} | {r['sample_rate_hz']:g} | {r['lqr_r_scale']:g} | "
                  f"{r['T']:g} |" for r in full]
    else:
        lines += ["No condition of this family gives AGDI the lowest ITAE in all 4 cells. The best "
                  f"({best['agdi_wins']} of 4): prefilter `{best['prefilter']}`, deviation `{best['deviation']}`, "
                  f"{best['sample_rate_hz']:g} Hz, LQR R x{best['lqr_r_scale']:g}, T = {best['T']:g} s; lowest per "
                  "cell: " + ", ".join(f"{k}: {v}" for k, v in best["lowest"].items()) + "."]
    lines += ["", "## Every condition", "",
              "| prefilter | deviation | rate (Hz) | LQR R x | T (s) | AGDI wins | AGDI/LQR x_c sq | x_jc sq | "
              "x_c sine | x_jc sine |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        q = r["agdi_ratio_to_lqr"]
        lines.append(f"| {r['prefilter']} | {r['deviation']} | {r['sample_rate_hz']:g} | {r['lqr_r_scale']:g} | "
                     f"{r['T']:g} | {r['agdi_wins']} | {q['square itae_xc']:.3f} | {q['square itae_xjc']:.3f} | "
                     f"{q['sine itae_xc']:.3f} | {q['sine itae_xjc']:.3f} |")
    lines += ["", "Paper (Tables 1-2), AGDI/LQR: x_c square 0.733, x_jc square 0.995, x_c sine 0.084, "
              "x_jc sine 0.211.", "", "## Pareto fronts over w (pareto_square.png, pareto_sine.png)", ""]
    for sc, p in pareto.items():
        b, pp = p["deflection_bound"], p["paper_point"]
        ask = f"The paper's AGDI ratios against this LQR ask for ({pp[0]:.4g}, {pp[1]:.4g}), sum {pp[0] + pp[1]:.4g}"
        if b > 0:
            bound = (f"Spring-deflection bound: ITAE x_c + ITAE x_jc >= {b:.4g}. {ask}"
                     + (": below the bound, so no controller whose joint cart tracks reaches it against this LQR."
                        if pp[0] + pp[1] < b else ": above the bound."))
        else:
            bound = f"No deflection bound here (r' = r'' = 0 between the steps). {ask}."
        lines += [f"### {sc}", "", bound, "",
                  "| controller | swept value | ITAE x_c | ITAE x_jc |", "|---|---|---|---|"]
        for lab, pts in p["points"].items():
            for v, a, j in pts:
                lines.append(f"| {lab} | {'R x' if lab == 'LQR' else 'w = '}{v:g} | {a:.4g} | {j:.4g} |")
        lines.append("")
    return "\n".join(lines)


def plot_pareto(pareto: dict, out_dir, fmt: str = "png", dpi: int | None = None) -> list[Path]:
    """``pareto_<reference>.<fmt>``: ITAE x_jc against ITAE x_c over the sweeps of
    :func:`run_pareto`, with the deflection bound and the paper's point. ``dpi``: None keeps
    the resolution of :func:`lfjc.io.plots.figure_settings`."""
    from lfjc.io.plots import styled
    return styled(_draw_pareto)(pareto, out_dir, fmt, dpi)


def _draw_pareto(pareto, out_dir, fmt, dpi) -> list[Path]:
    from lfjc.io.plots import PAPER_WIDTH, figure_legend, new_figure, save_figure

    paths = []
    style = {"LQR": ("tab:blue", "s", "-"), "GDI": ("tab:orange", "o", "--"), "AGDI": ("tab:green", "^", "-")}
    for sc, p in pareto.items():
        fig, ax = new_figure((6.0, 5.6), (PAPER_WIDTH[1], 3.9))
        for lab, pts in p["points"].items():
            a = np.array(pts)
            color, marker, ls = style[lab]
            what = "R scale" if lab == "LQR" else "w"
            ax.plot(a[:, 1], a[:, 2], ls, color=color, marker=marker, lw=1.2,
                    label=f"{lab} (swept: {what})")
            if lab != "LQR":
                i = int(np.argmin(np.abs(a[:, 0] - p["default_w"])))
                ax.plot(a[i, 1], a[i, 2], marker, color=color, ms=11, mfc="none", mew=1.5, label="_default")
        b = p["deflection_bound"]
        if b > 0:
            xs = np.linspace(0, b, 200)
            ax.fill_between(xs, 0, b - xs, color="0.85", label="unreachable: ITAE x_c + ITAE x_jc < deflection")
        ax.plot(*p["paper_point"], "*", color="tab:red", ms=14, label="paper's AGDI ratios x this LQR")
        ax.set_xlabel("ITAE of x_c (m s²)")
        ax.set_ylabel("ITAE of x_jc (m s²)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        # limits from the points (the shaded region reaches down to 0, i.e. -inf on log axes)
        xy = np.vstack([ln.get_xydata() for ln in ax.get_lines()])
        for lim, v in ((ax.set_xlim, xy[:, 0]), (ax.set_ylim, xy[:, 1])):
            lo, hi = np.log10(v[v > 0].min()), np.log10(v[v > 0].max())
            pad = 0.06 * ((hi - lo) or 1.0)
            lim(10 ** (lo - pad), 10 ** (hi + pad))
        ax.set_title(f"{sc}: trade-off between the carts (circled: shipped w)")
        figure_legend(fig, *ax.get_legend_handles_labels(), ncol=2)
        ax.grid(True, which="both", lw=0.3)
        path = Path(out_dir) / f"pareto_{sc}.{fmt}"
        save_figure(fig, path, dpi)
        paths.append(path)
    return paths


def write_study(cfg, out_dir, quick: bool = False, fmt: str = "png", dpi: int | None = None) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = run_conditions(cfg, quick)
    pareto = run_pareto(cfg, 10.0 if quick else None)
    plot_pareto(pareto, out, fmt, dpi)
    res = {"config": str(cfg.path), "config_sha256": cfg.sha256, "units": ITAE_UNITS,
           "conditions": rows, "pareto": pareto}
    write_text_atomic(out / "results.json", json.dumps(res, indent=2) + "\n")
    write_text_atomic(out / "report.md", render_report(rows, pareto, cfg))
    return res
