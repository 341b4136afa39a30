"""The ablation study's report: the markdown tables, the figures and the files of
``lfjc ablation`` (the runs and targets are :mod:`lfjc.studies.ablation`'s)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lfjc.core.atomic import atomic_path, write_text_atomic
from lfjc.studies.ablation import ADAPTIVE, fmt, run_study


# --- report ----------------------------------------------------------------------------------

def _table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def render_report(res: dict, fig_ext: str = "png") -> str:
    by = {(r["variant"], r["scenario"]): r for r in res["rows"]}
    vkeys = [v["key"] for v in res["variants"]]
    labels = {v["key"]: v["label"] for v in res["variants"]}
    scen = [s["name"] for s in res["scenarios"]]
    tg = res["targets"]
    L = ["# Ablation of the AGDI law", "",
         f"`lfjc ablation` with `{res['config']}` (sha256 {res['config_sha256'][:12]}), `[agdi]` overlay "
         f"`{res['overlay']}` for the \"active\" variants; sine reference, T = {fmt(res['duration_s'])} s, "
         f"ITAE in {res['units']['itae']} against the raw reference; every scenario of configs/scenarios/ "
         f"through the one closed-loop sample (`lfjc.sim.twin.TwinLoop`).{' QUICK MODE (subset).' if res['quick'] else ''}",
         "", "## Variants", ""]
    L += _table(["key", "what it is", "gain overrides"],
                [[v["key"], v["label"] + (f": {v['note']}" if v["note"] else "")
                  + (f" (adaptation {v['adaptation']})" if v["adaptation"] else ""),
                  ", ".join(f"{k} = {fmt(x)}" for k, x in v["gains"].items()) or "config"] for v in res["variants"]])
    L += ["", "With C = 0 the AGDI law is exactly GDI: the integral lies inside S, and S acts only through "
          "the gain C. `gdi_int` is the boundary layer's interior made global (linear feedback of S); "
          "its largest |S|/epsilon over all scenarios is "
          + fmt(max(max(by[('gdi_int', s)]['max_S_over_eps'].values()) for s in scen if ('gdi_int', s) in by))
          + " (below 1: linear throughout). lambda = eta / epsilon = c_a / 2 per loop; in the outer loop the "
          "pole it adds is scaled by N_o1^2 / (N_o1^2 + w^2 N_lin^2) = 1 / (1 + w^2) (N_o1 = N_lin = K_s / m_jc "
          "for the linear deviation).", ""]
    tu = res["smc_tuning"]
    L += ["## Fixed-gain sliding mode: tuning of eta", "", f"Rule: {tu['rule']}. Matched scenarios: "
          + ", ".join(s["name"] for s in res["scenarios"] if s["matched"]) + ".", ""]
    L += _table(["eta", "worst ratio", "nominal ITAE x_c", "nominal ITAE x_jc", "nominal TV (V/s)", "passes"],
                [[fmt(r["eta"]), fmt(r["worst_ratio"]), fmt(r["nominal"]["itae_xc"]), fmt(r["nominal"]["itae_xjc"]),
                  fmt(r["nominal"]["tv_per_s"]), "yes" if r["ok"] else "no"] for r in tu["grid"]])
    L += ["", f"Chosen eta = {fmt(tu['eta'])} ({'rule met' if tu['met'] else 'no eta of the grid meets the rule: the best ratio'}). "
          "The ratio rule rewards a law whose disturbance-free run is already poor: larger eta degrades "
          "the nominal ITAE as much as the disturbed one.", ""]
    L += ["## ITAE x_c / x_jc per scenario", ""]
    L += _table(["variant"] + scen, [[labels[k]] + [f"{fmt(by[(k, s)]['itae_xc'])} / {fmt(by[(k, s)]['itae_xjc'])}"
                                                  + ("" if by[(k, s)]["exit_reason"] == "completed" else " (stopped)")
                                                  for s in scen] for k in vkeys])
    L += ["", "## Voltage: peak / RMS (V)", ""]
    L += _table(["variant"] + scen, [[labels[k]] + [f"{fmt(by[(k, s)]['peak_u'])} / {fmt(by[(k, s)]['rms_u'])}"
                                                  for s in scen] for k in vkeys])
    L += ["", "## Chattering: total variation of u per second (V/s) / power of u above 50 Hz (V^2)", ""]
    L += _table(["variant"] + scen, [[labels[k]] + [f"{fmt(by[(k, s)]['tv_per_s'])} / {fmt(by[(k, s)]['hf_power'])}"
                                                  for s in scen] for k in vkeys])
    L += ["", "## Adaptive gains: range [min, max] and share of samples at the upper bound (outer; inner)", "",
          "Paper law: C_hat in [0, C_hat_max]; Plestan law: the gain K in [K_floor, K_max].", ""]
    rows = []
    for k in vkeys:
        if k not in ADAPTIVE:
            continue
        cells = []
        for s in scen:
            r = by[(k, s)]
            o, i = r["C_hat_o"], r["C_hat_i"]
            cells.append(f"[{fmt(o['min'])}, {fmt(o['max'])}] {fmt(o['at_max'])}; [{fmt(i['min'])}, {fmt(i['max'])}] {fmt(i['at_max'])}")
        rows.append([labels[k]] + cells)
    L += _table(["variant"] + scen, rows)
    L += ["", "## Targets", "", "### 1. Matched disturbances: ITAE within 10 % of the law's own disturbance-free ITAE", ""]
    rows = []
    for k, t in tg["rejection"].items():
        rows.append([labels[k]] + [f"{fmt(c['xc'])} / {fmt(c['xjc'])}" for c in t["ratios"].values()]
                    + ["met" if t["met"] else "**not met**"])
    L += _table(["variant"] + [f"{n} ratio x_c / x_jc" for n in next(iter(tg["rejection"].values()))["ratios"]]
                + ["verdict"], rows)
    L += ["", "### 2. Chattering at equal disturbance rejection", "",
          "For each AGDI variant, a fixed-gain sliding mode with the same boundary layers and the adaptation "
          "off, eta on a log grid of 0.005-20 refined between the best point's neighbours, the one whose matched-disturbance ITAEs (both carts, all matched "
          "scenarios) are closest to AGDI's; \"equal\" when the worst relative difference is <= 5 %. Then "
          "AGDI's disturbance-free chattering over the sliding mode's (target <= 0.7).", ""]
    L += _table(["AGDI variant", "eta of the SM", "worst ITAE difference", "equal", "TV ratio", "HF power ratio", "verdict"],
                [[labels[k], fmt(t["eta"]), fmt(t["worst_rel_diff"]), "yes" if t["equal"] else "no",
                  fmt(t["ratio_tv"]), fmt(t["ratio_hf"]), "met" if t["met"] else "**not met**"]
                 for k, t in tg["chattering"].items()])
    L += ["", "### 3. Adaptation bounded, C_hat at C_hat_max < 5 % of the time in every scenario", ""]
    L += _table(["variant", "worst share at the upper bound", "in scenario", "verdict"],
                [[labels[k], fmt(t["worst_at_max"]), t["worst_scenario"], "met" if t["met"] else "**not met**"]
                 for k, t in tg["bounded"].items()])
    L += ["", "### 4. An alive adaptive term: C_hat rises >= 10x under a 1 N cart pulse (3-6 s, nominal plant) "
          "and is back within 2 s after it ends", "",
          "Rise: peak during the pulse over the mean of 2-3 s. Back: the time after 6 s from which C_hat stays below "
          "pre + 0.1 (peak - pre) to the end of the run (- : never).", ""]
    L += _table(["variant", "outer rise", "outer back (s)", "inner rise", "inner back (s)",
                 "rise of the total gain C (outer; inner)", "verdict (outer; inner)"],
                [[labels[k], fmt(t["rise_o"]), fmt(t["return_o_s"]), fmt(t["rise_i"]), fmt(t["return_i_s"]),
                  f"{fmt(t['C_rise_o'])}; {fmt(t['C_rise_i'])}",
                  f"{'met' if t['met_o'] else '**not met**'}; {'met' if t['met_i'] else '**not met**'}"]
                 for k, t in tg["alive"].items()])
    L += ["", "The total gain is C = |u_eq| C_hat + eta (paper law) or C = K (Plestan law), diag `C_o`, `C_i`; "
          "its rise is its peak during the pulse over its mean over 2-3 s.", ""]
    L += ["", "Margins of the AGDI variants (`lfjc.studies.margins.analyze`: loop broken at the plant input, linearized "
          "at rest with the adaptive gains at their initial values, no delay; targets: delay margin >= 1 sample, "
          "gain margins >= 6 dB, modulus margin >= 0.5):", ""]
    L += _table(["variant", "sensor", "stable", "delay margin (samples)", "gain margin up (dB)", "modulus margin",
                 "targets"],
                [[labels[k], sensor, "yes" if m["stable"] else "no", fmt(m["delay_margin_samples"]),
                  fmt(m["gain_margin_up_db"]), fmt(m["modulus_margin"]), "met" if m["targets_met"] else "**not met**"]
                 for k, ms in res["margins"].items() for sensor, m in ms.items()])
    if res.get("margins_rig_delay1"):
        L += ["", "In the rig loop with one sample of delay (`lfjc margins --controller agdi --sensor rig --delay 1`, "
              "the shipped targets: a further sample of delay margin, 6 dB up and down, modulus 0.5), at rest and "
              "with the adaptive gain at its peak under the 1 N cart pulse (\"risen\": eta = C_peak for the paper "
              "law, K_floor = K_peak for the Plestan law, so the linearization sees that gain):", ""]
        L += _table(["variant", "gain", "stable", "delay margin (samples)", "gain margin up / down (dB)",
                     "modulus margin", "targets"],
                    [[labels[k], g, "yes" if m["stable"] else "no", fmt(m["delay_margin_samples"]),
                      f"{fmt(m['gain_margin_up_db'])} / {fmt(m['gain_margin_down_db'])}", fmt(m["modulus_margin"]),
                      "met" if m["targets_met"] else "**not met**"]
                     for k, ms in res["margins_rig_delay1"].items() for g, m in (("rest", ms["rest"]), ("risen", ms["risen"]))])
    L += ["", "## Figures", "",
          f"- `fig_disturbance.{fig_ext}`: tracking errors of both carts under the cart-force step, the voltage ramp "
          "and the joint-cart force step.",
          f"- `fig_chat.{fig_ext}`: C_hat_o(t), C_hat_i(t) of the AGDI variants (diag `C_hat_o`, `C_hat_i`), "
          "with the 1 N cart pulse.",
          f"- `fig_S.{fig_ext}`: S_o(t), S_i(t) (diag `S_o`, `S_i`) under the cart-force step.", "",
          f"Run time {fmt(res['runtime_s'])} s.", ""]
    return "\n".join(L)


def plot_figures(res: dict, traces: dict, out: Path, fmt_ext: str = "png", dpi: int = 120) -> list:
    import matplotlib.pyplot as plt
    labels = {v["key"]: v["label"] for v in res["variants"]}
    paths = []
    shown = ("lqi", "gdi", "gdi_int", "smc_fixed", "agdi_paper", "agdi_active_paper", "agdi_active_plestan")
    scen = [s for s in ("cart_force_step", "voltage_offset_ramp", "joint_force_step")
            if any(k[1] == s for k in traces)]
    if scen:
        fig, axes = plt.subplots(2, len(scen), figsize=(5 * len(scen), 6.5), sharex=True, squeeze=False)
        for j, s in enumerate(scen):
            for k in shown:
                r = traces.get((k, s))
                if r is None:
                    continue
                axes[0, j].plot(r.t, (r.ref[:, 0] - r.x[:, 0]) * 1e3, lw=0.9, label=labels[k])
                axes[1, j].plot(r.t, (r.ref[:, 0] - r.x[:, 1]) * 1e3, lw=0.9, label=labels[k])
            axes[0, j].set_title(s)
            axes[0, j].set_ylabel("r - x_c (mm)")
            axes[1, j].set_ylabel("r - x_jc (mm)")
            axes[1, j].set_xlabel("time (s)")
            for a in axes[:, j]:
                a.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        fig.tight_layout()
        paths.append(_save(fig, out / f"fig_disturbance.{fmt_ext}", dpi))
    ad = [k for k in ADAPTIVE if any(t[0] == k for t in traces)]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), squeeze=False)
    for k in ad:
        r = traces.get((k, "cart_force_step"))
        if r is not None:
            n = list(r.diag_names)
            axes[0, 0].semilogy(r.t, np.maximum(r.diag[:, n.index("C_hat_o")], 1e-8), lw=0.9, label=labels[k])
            axes[0, 1].semilogy(r.t, np.maximum(r.diag[:, n.index("C_hat_i")], 1e-8), lw=0.9, label=labels[k])
        a = res["alive"].get(k)
        if a:
            tr = a["trace"]
            axes[1, 0].semilogy(tr["t"], np.maximum(tr["C_hat_o"], 1e-8), lw=0.9, label=labels[k])
            axes[1, 1].semilogy(tr["t"], np.maximum(tr["C_hat_i"], 1e-8), lw=0.9, label=labels[k])
    axes[0, 0].set_title("C_hat_o, cart_force_step")
    axes[0, 1].set_title("C_hat_i, cart_force_step")
    axes[1, 0].set_title("C_hat_o, 1 N cart pulse 3-6 s")
    axes[1, 1].set_title("C_hat_i, 1 N cart pulse 3-6 s")
    for a in axes.ravel():
        a.grid(True, alpha=0.3)
        a.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    paths.append(_save(fig, out / f"fig_chat.{fmt_ext}", dpi))
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k in ("gdi_int", "smc_fixed") + ADAPTIVE:
        r = traces.get((k, "cart_force_step"))
        if r is None:
            continue
        n = list(r.diag_names)
        axes[0].plot(r.t, r.diag[:, n.index("S_o")], lw=0.9, label=labels[k])
        axes[1].plot(r.t, r.diag[:, n.index("S_i")], lw=0.9, label=labels[k])
    axes[0].set_ylabel("S_o (m/s)")
    axes[1].set_ylabel("S_i (m/s)")
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("sliding variables, cart_force_step")
    axes[0].legend(fontsize=7)
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    paths.append(_save(fig, out / f"fig_S.{fmt_ext}", dpi))
    return paths


def _save(fig, path, dpi):
    import matplotlib.pyplot as plt
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


def write_study(cfg, out_dir, quick: bool = False, overlay=None, fmt_ext: str = "png", dpi: int = 120) -> dict:
    """Run the study and write ``results.json``, ``report.md`` and the figures in ``out_dir``."""
    res, traces = run_study(cfg, quick, overlay)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot_figures(res, traces, out, fmt_ext, dpi)
    write_text_atomic(out / "results.json", json.dumps(res, indent=2, default=json_default) + "\n")
    write_text_atomic(out / "report.md", render_report(res, fmt_ext))
    return res
