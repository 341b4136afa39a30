"""The tuners' study: tuned-versus-tuned comparisons (each law from its own tuned config). The
tuning library is :mod:`lfjc.tuning`; its names are re-exported here for the callers that
import them from this module."""

from __future__ import annotations

from lfjc.derive import LABELS
from lfjc.tuning.parameterization import (  # noqa: F401 (re-exported)
                                          SCENARIOS, UNCERTAIN_PARAMS, LQR_TUNED, SDA_ITERATIONS,
                                          ACCEPTABLE_TOL, ACCEPTABLE_OBJ_CHANGE, TuneError, sample_plants,
                                          Parameterization, two_loop_parameterization, lqr_gain_expr,
                                          lqr_parameterization, lqr_gain_parameterization, parameterization)
from lfjc.tuning.tuner import (  # noqa: F401 (re-exported)
                               TuneResult, GuardedObjective, BestIterate, weighted_itae, tune)
from lfjc.tuning.margin_search import (  # noqa: F401 (re-exported)
                                       bandwidth_scaled, plant_configs, plant_margins, worst_of,
                                       worst_margins, margin_line_search)
from lfjc.tuning.check import (  # noqa: F401 (re-exported)
                               CHECK_SENSOR, CHECK_DELAY, CHECK_PLANTS, comment_safe, MarginCheck,
                               margin_check, insert_header)


# --- tuned-vs-tuned comparison -------------------------------------------------------------

def tuned_compare(configs: dict, baseline_cfg, duration: float | None = None, twin_overlay=None,
                  out_dir=None) -> dict:
    """Each controller from its own (tuned) config through ``lfjc.studies.compare.run_compare`` (and,
    with ``twin_overlay``, ``lfjc.studies.twin_compare.run_twin_compare``), beside all three from
    ``baseline_cfg`` (the untuned defaults). ``configs`` maps controller name to Config.

    Returns ``{"T": ..., "rows": {setting: {scenario: {LABEL: metrics}}}}`` with settings
    ``default`` (baseline config, ideal sensor), ``tuned`` (ideal), ``tuned_rig`` (the
    simulator's rig sensor path) and, with an overlay, ``default_twin`` and ``tuned_twin``.
    """
    import tempfile
    from pathlib import Path

    from lfjc.studies.compare import run_compare

    keys = ("itae_xc", "itae_xjc", "peak_u", "rms_u")
    tmp = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="lfjc-tuned-"))
    rows = {}
    base = run_compare(baseline_cfg, tmp / "default", duration, "ideal", sweep=False, figures=False)
    rows["default"] = {s: {lab: {k: base["sim"][s][lab][k] for k in keys} for lab in base["sim"][s]}
                       for s in ("square", "sine")}
    for sensor, setting in (("ideal", "tuned"), ("rig", "tuned_rig")):
        rows[setting] = {"square": {}, "sine": {}}
        for name, c in configs.items():
            r = run_compare(c, tmp / f"{name}_{sensor}", duration, sensor, sweep=False, figures=False)
            for s in ("square", "sine"):
                rows[setting][s][LABELS[name]] = {k: r["sim"][s][LABELS[name]][k] for k in keys}
    if twin_overlay is not None:
        from lfjc.sim.twin import apply_twin_overlay
        from lfjc.studies.twin_compare import run_twin_compare
        for setting, cfgs in (("default_twin", {n: baseline_cfg for n in configs}), ("tuned_twin", configs)):
            rows[setting] = {"square": {}, "sine": {}}
            for name, c in cfgs.items():
                cells = run_twin_compare(apply_twin_overlay(c, twin_overlay), duration, controllers=(name,))
                for s in ("square", "sine"):
                    m = cells[(name, s)]["twin"][1]
                    rows[setting][s][LABELS[name]] = {k: float(m[k]) for k in keys}
    T = base["T"]
    return {"T": T, "units": "ITAE in m s^2 over T, voltages in V", "rows": rows,
            "configs": {n: str(c.path) for n, c in configs.items()},
            "twin_overlay": str(twin_overlay) if twin_overlay is not None else None}


def tuned_compare_markdown(res: dict) -> str:
    titles = {"default": "default gains, ideal sensor", "tuned": "tuned, ideal sensor",
              "tuned_rig": "tuned, rig sensor path (encoder + filtered velocity + DAC)",
              "default_twin": "default gains, twin", "tuned_twin": "tuned, twin"}
    lines = [f"T = {res['T']:g} s; {res['units']}; ratio = controller / LQR of the same row.", ""]
    for key, title in (("itae_xjc", "ITAE x_jc"), ("itae_xc", "ITAE x_c")):
        lines += [f"{title}:", "", "| setting | scenario | LQR | GDI | AGDI | GDI/LQR | AGDI/LQR |",
                  "|---|---|---|---|---|---|---|"]
        for setting, by_s in res["rows"].items():
            for s in ("square", "sine"):
                m = by_s[s]
                lq, gd, ag = (m[lab][key] for lab in ("LQR", "GDI", "AGDI"))
                lines.append(f"| {titles[setting]} | {s} | {lq:.4g} | {gd:.4g} | {ag:.4g} | "
                             f"{gd / lq:.3f} | {ag / lq:.3f} |")
        lines.append("")
    lines += ["RMS voltage (V):", "", "| setting | scenario | LQR | GDI | AGDI |", "|---|---|---|---|---|"]
    for setting, by_s in res["rows"].items():
        for s in ("square", "sine"):
            m = by_s[s]
            lines.append(f"| {titles[setting]} | {s} | " + " | ".join(f"{m[lab]['rms_u']:.3g}"
                                                                     for lab in ("LQR", "GDI", "AGDI")) + " |")
    return "\n".join(lines) + "\n"


