"""The paper's Tables 3-4 (experiment) analogue: LQR, GDI and AGDI on the rig-like twin.

For each reference (square, sine) and controller the same run is simulated twice: on the
nominal plant with ideal sensing (the simulation study's setting) and on the twin (the config's
``[twin]`` options, by default with ``configs/twin_rig.toml`` applied). The tables give ITAE of
x_jc (Table 3) and x_c (Table 4) in m s^2 over T, the ratio to LQR, the best controller per
cell, and the paper's experimental values and ordering beside them. The paper states neither T
nor units, so only the orderings and ratios are comparable.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from lfjc.core.atomic import write_text_atomic
from lfjc.sim.metrics import compute_metrics
from lfjc.derive.cards import PAPER_LAWS

CONTROLLERS = PAPER_LAWS   # the paper's three laws (lfjc.derive.cards)
REFERENCES = ("square", "sine")

# Paper, Tables 3-4 (experiment), ITAE, units and T not stated.
PAPER_TABLE3_XJC = {"lqr": (7.2477, 7.1762), "gdi": (4.7188, 4.4185), "agdi": (4.8643, 4.3898)}
PAPER_TABLE4_XC = {"lqr": (12.0810, 15.5544), "gdi": (9.7485, 15.1153), "agdi": (8.1561, 13.3835)}


def run_twin_compare(cfg, duration: float | None = None, controllers=CONTROLLERS, backend=None,
                     scenario=None) -> dict:
    """All runs: ``{(controller, reference): {"ideal": (SimResult, metrics), "twin": (...)}}``.
    ``scenario``: a :class:`lfjc.sim.scenario.Scenario` for the twin runs instead of ``[twin]``."""
    from lfjc.derive import build_controller
    from lfjc.sim.simulate import ClosedLoop
    from lfjc.sim.twin import TwinLoop

    out = {}
    for name in controllers:
        law = build_controller(name, cfg)
        ideal = ClosedLoop(cfg, law, "ideal", backend=backend)
        twin = TwinLoop(cfg, law, backend=backend, scenario=scenario)
        for ref in REFERENCES:
            cell = {}
            for kind, loop in (("ideal", ideal), ("twin", twin)):
                res = loop.run(ref, duration)
                m = compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u, ref == "square")
                cell[kind] = (res, m)
            out[(name, ref)] = cell
    return out


def _best(values: dict) -> str:
    finite = {k: v for k, v in values.items() if math.isfinite(v)}
    return min(finite, key=finite.get) if finite else "-"


def _twin_description(cfg, scenario) -> str:
    if scenario is not None:
        return (f"'twin': scenario {scenario.name} ({scenario.summary()}; sha256 {scenario.sha256[:12]}). "
                "Paper values: units and T not stated.")
    tw = cfg.twin
    return ("'twin': "
            f"Coulomb {tw.coulomb_c:g} N / {tw.coulomb_jc:g} N, delay {'on' if tw.computation_delay else 'off'}, "
            f"noise {tw.noise_std:g} m, quantization {'on' if tw.quantization else 'off'}, "
            f"mismatch K_s x{tw.mismatch_K_s:g}, "
            f"m_jc x{tw.mismatch_m_jc:g}, B_eq x{tw.mismatch_B_eq:g}, B_eqjc x{tw.mismatch_B_eqjc:g}; filtered "
            "velocities in both. Paper values: units and T not stated.")


def tables_markdown(runs: dict, cfg, controllers=CONTROLLERS, scenario=None) -> str:
    T = cfg.reference.duration
    lines = [
        "# Twin study: analogue of the paper's Tables 3-4 (experiment)",
        "",
        f"ITAE in m s^2 over T = {T:g} s (ratio to LQR in brackets). 'ideal': nominal plant, ideal sensing. "
        + _twin_description(cfg, scenario),
        "",
    ]
    best_twin, best_paper = {}, {}
    for title, key, paper in (("Table 3 analogue: ITAE of x_jc", "itae_xjc", PAPER_TABLE3_XJC),
                              ("Table 4 analogue: ITAE of x_c", "itae_xc", PAPER_TABLE4_XC)):
        lines += [f"## {title}", "",
                  "| controller | square ideal | square twin | square paper exp. | sine ideal | sine twin | "
                  "sine paper exp. |", "|---|---|---|---|---|---|---|"]
        for name in controllers:
            cells = []
            for j, ref in enumerate(REFERENCES):
                for kind in ("ideal", "twin"):
                    v = runs[(name, ref)][kind][1][key]
                    base = runs[("lqr", ref)][kind][1][key] if ("lqr", ref) in runs else float("nan")
                    cells.append(f"{v:.4g} ({v / base:.2f})")
                pv = paper.get(name, (float("nan"),) * 2)[j]
                pb = paper["lqr"][j]
                cells.append(f"{pv:.4f} ({pv / pb:.2f})")
            lines.append(f"| {name.upper()} | " + " | ".join(cells) + " |")
        lines.append("")
        for ref_i, ref in enumerate(REFERENCES):
            best_twin[(key, ref)] = _best({n: runs[(n, ref)]["twin"][1][key] for n in controllers})
            best_paper[(key, ref)] = _best({n: paper[n][ref_i] for n in controllers if n in paper})
    lines += ["## Ordering", "", "| cell | best on the twin | best in the paper's experiment |", "|---|---|---|"]
    agdi_twin = agdi_paper = 0
    for (key, ref), b in best_twin.items():
        lines.append(f"| {key} {ref} | {b.upper()} | {best_paper[(key, ref)].upper()} |")
        agdi_twin += b == "agdi"
        agdi_paper += best_paper[(key, ref)] == "agdi"
    worst_xc = {ref: max(controllers, key=lambda n: runs[(n, ref)]["twin"][1]["itae_xc"]) for ref in REFERENCES}
    lines += ["", f"AGDI best in {agdi_twin} of 4 twin cells (paper's experiment: {agdi_paper} of 4). "
              f"Worst on x_c on the twin: square {worst_xc['square'].upper()}, sine {worst_xc['sine'].upper()} "
              "(paper: LQR in both).", ""]
    lines += ["## Effort on the twin", "", "| controller | reference | peak V | RMS V |", "|---|---|---|---|"]
    for name in controllers:
        for ref in REFERENCES:
            m = runs[(name, ref)]["twin"][1]
            lines.append(f"| {name.upper()} | {ref} | {m['peak_u']:.3g} | {m['rms_u']:.3g} |")
    return "\n".join(lines) + "\n"


def plot_twin_compare(runs: dict, ref: str, path, controllers=CONTROLLERS, voltage_limit: float | None = None) -> None:
    """Positions (a zoom on the first step of a square reference), the voltage (its first
    transition zoomed: the saturated switching is a solid block at full scale) and each
    controller's tracking error of the joint cart, on the twin. Samples with ``|u|`` at
    ``voltage_limit`` (None: the clamp's plateau) are shaded in the voltage panel and marked by
    a strip per controller in the others."""
    from lfjc.io.plots import styled
    styled(_draw_twin_compare)(runs, ref, path, controllers, voltage_limit)


def _draw_twin_compare(runs, ref, path, controllers, voltage_limit) -> None:
    from lfjc.io.plots import (PAPER_WIDTH, SATURATION_LABEL, figure_legend, first_transition, fit_ylim,
                               length_scale, mark_saturation, new_figure, saturation_handle, saturation_intervals,
                               save_figure, style, zoom_inset)

    fig, axes = new_figure((10, 11), (PAPER_WIDTH[1], 5.6), 4, 1, sharex=True)
    first = runs[(controllers[0], ref)]["twin"][0]
    t, r = first.t, first.ref[:, 0]
    window = first_transition(t, r) if ref == "square" else None
    lines = {0: [(t, r * 1e3, dict(color="k", ls=":", lw=1, label="reference $r$"))],
             1: [(t, r * 1e3, dict(color="k", ls=":", lw=1, label="reference $r$"))], 2: []}
    errs, marks = {}, []
    for name in controllers:
        res = runs[(name, ref)]["twin"][0]
        lines[0].append((res.t, res.x[:, 0] * 1e3, style(name, res.t.size, lw=1)))
        lines[1].append((res.t, res.x[:, 1] * 1e3, style(name, res.t.size, lw=1)))
        lines[2].append((res.t, res.u, style(name, res.t.size, lw=0.7)))
        errs[name] = (res.t, res.x[:, 1] - res.ref[:, 0])
        marks.append((saturation_intervals(res.t, res.u, voltage_limit), style(name)["color"]))
    for k in (0, 1, 2):
        for x, y, kw in lines[k]:
            axes[k].plot(x, y, **kw)
    k0 = t.size // 5 if ref == "sine" else 0
    f, unit = length_scale(np.concatenate([e[k0:] for _, e in errs.values()]))
    for name, (x, e) in errs.items():
        axes[3].plot(x, e * f, **style(name, x.size, lw=0.8))
    if k0:
        fit_ylim(axes[3], [e[k0:] * f for _, e in errs.values()], pad=0.08)
    for iv, color in marks:
        mark_saturation(axes[2], iv, color)
    for a in (axes[0], axes[1], axes[3]):
        for k, (iv, color) in enumerate(marks):
            mark_saturation(a, iv, color, strip=k)
    zoom_inset(axes[0], lines[0], window)
    # the voltage switches every few samples (quantization, friction): at full scale a solid
    # block, so zoom on 60 ms of a hold (square: before the first step; sine: mid-run)
    tu = 0.6 * window[0] + 0.4 * float(t[0]) if window is not None else float(t[t.size // 2])
    zoom_inset(axes[2], lines[2], (tu, tu + 0.06), saturation=marks)
    axes[0].set_ylabel("cart $x_c$ (mm)")
    axes[1].set_ylabel("joint cart $x_{jc}$ (mm)")
    axes[2].set_ylabel("motor voltage $V_m$ (V)")
    axes[3].set_ylabel(f"$x_{{jc}} - r$ ({unit})")
    axes[3].set_xlabel("time $t$ (s)")
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].set_title(f"digital twin, {ref} reference")
    handles, labels = axes[0].get_legend_handles_labels()
    if any(iv for iv, _ in marks):
        handles.append(saturation_handle("0.4"))
        labels.append(SATURATION_LABEL)
    figure_legend(fig, handles, labels, ncol=3 if len(handles) > 4 else None)
    save_figure(fig, path)


def write_twin_compare(runs: dict, cfg, out_dir, controllers=CONTROLLERS, scenario=None, fmt: str = "png") -> list:
    """``twin_tables.md``, ``twin_metrics.json``, ``twin_<reference>.png`` and one CSV log per
    twin run in ``out_dir`` (atomically); with a ``scenario`` each log gets a ``.json`` sidecar
    naming it and the metrics file records it."""
    from lfjc.io.logs import write_csv

    out_dir = Path(out_dir)
    written = []
    md = out_dir / "twin_tables.md"
    write_text_atomic(md, tables_markdown(runs, cfg, controllers, scenario))
    written.append(md)
    metrics = {f"{n}/{r}/{k}": cell[k][1] for (n, r), cell in runs.items() for k in ("ideal", "twin")}
    js = out_dir / "twin_metrics.json"
    doc = {"twin": {k: getattr(cfg.twin, k) for k in cfg.twin.__dataclass_fields__}, "metrics": metrics}
    if scenario is not None:
        doc["scenario"] = scenario.metadata()
    write_text_atomic(js, json.dumps(doc, indent=2, sort_keys=True, default=float) + "\n")
    written.append(js)
    for ref in REFERENCES:
        png = out_dir / f"twin_{ref}.{fmt}"
        plot_twin_compare(runs, ref, png, controllers, cfg.limits.voltage_limit)
        written.append(png)
        for n in controllers:
            csv = out_dir / f"twin_{n}_{ref}.csv"
            write_csv(runs[(n, ref)]["twin"][0], csv,
                      sidecar={"reference": ref} if scenario is not None else None)
            written.append(csv)
    return written


def summary_numbers(runs: dict) -> dict:
    """ITAE of every twin cell, for printing."""
    return {f"{n} {r}": (cell["twin"][1]["itae_xc"], cell["twin"][1]["itae_xjc"]) for (n, r), cell in runs.items()}


# --- one effect at a time ------------------------------------------------------------------

EFFECTS = ("friction", "delay", "noise", "quantization", "mismatch")


def effect_config(cfg, effect: str):
    """``cfg`` with only one of the twin's effects kept (``"none"``: all off, ``"all"``: as is)."""
    tw = cfg.twin
    off = dict(coulomb_c=0.0, coulomb_jc=0.0, computation_delay=False, noise_std=0.0, quantization=False,
               mismatch_K_s=1.0, mismatch_m_jc=1.0, mismatch_B_eq=1.0, mismatch_B_eqjc=1.0)
    keep = {
        "friction": ("coulomb_c", "coulomb_jc"), "delay": ("computation_delay",), "noise": ("noise_std",),
        "quantization": ("quantization",),
        "mismatch": ("mismatch_K_s", "mismatch_m_jc", "mismatch_B_eq", "mismatch_B_eqjc"),
        "none": (), "all": tuple(off),
    }[effect]
    for k in keep:
        off[k] = getattr(tw, k)
    return cfg.replace("twin", **off)


def run_ablation(cfg, duration: float | None = None, controllers=CONTROLLERS, backend=None) -> dict:
    """ITAE ``{(effect, controller, reference): (itae_xc, itae_xjc)}`` on the twin with one
    effect at a time, plus ``none`` (filtered velocities only) and ``all``."""
    from lfjc.derive import build_controller
    from lfjc.sim.twin import TwinLoop

    out = {}
    for effect in ("none",) + EFFECTS + ("all",):
        c = effect_config(cfg, effect)
        for name in controllers:
            loop = TwinLoop(c, build_controller(name, c), backend=backend)
            for ref in REFERENCES:
                res = loop.run(ref, duration)
                m = compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u)
                out[(effect, name, ref)] = (m["itae_xc"], m["itae_xjc"], m["rms_u"])
    return out


def ablation_markdown(abl: dict, cfg, controllers=CONTROLLERS) -> str:
    T = cfg.reference.duration
    lines = ["# Twin effects one at a time", "",
             f"ITAE x_c / ITAE x_jc in m s^2 over T = {T:g} s, RMS voltage in V; 'none' is the nominal plant with "
             "filtered velocities, each other row adds one effect of the twin config alone, 'all' is the full twin.",
             ""]
    for ref in REFERENCES:
        lines += [f"## {ref}", "", "| effect | " + " | ".join(n.upper() for n in controllers) + " |",
                  "|---|" + "---|" * len(controllers)]
        for effect in ("none",) + EFFECTS + ("all",):
            cells = []
            for n in controllers:
                xc, xjc, rms = abl[(effect, n, ref)]
                cells.append(f"{xc:.3g} / {xjc:.3g} ({rms:.2g} V)")
            lines.append(f"| {effect} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
