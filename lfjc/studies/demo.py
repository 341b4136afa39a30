"""``lfjc demo`` (``make demo``): the whole pipeline once, end to end.

1. regenerate ``generated_c/`` from the config (byte-identical when nothing changed);
2. build the firmware harness against it;
3. run the generated AGDI, GDI and LQR loops in the harness against the virtual cart
   (``--fast``, sensing as on the rig) for the paper's square and sine scenarios;
4. analyze the logs and check them against the Python simulation of the same loop;
5. run the simulation study (``lfjc compare``) and write one report with the figures.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from lfjc.core.atomic import write_text_atomic
from lfjc.hardware import harness
from lfjc.core.config import load_config
from lfjc.derive import CONTROLLERS, build_controller
from lfjc.io.logs import log_metrics, read_log
from lfjc.io.report_html import write_report_html
from lfjc.sim.metrics import compute_metrics
from lfjc.sim.simulate import ClosedLoop

REFERENCES = ("square", "sine")


def glossary(cfg) -> list[str]:
    """Markdown lines defining the symbols, references, laws and ITAE used by the reports."""
    rc, lim = cfg.reference, cfg.limits.voltage_limit
    A, f, off = rc.amplitude * 1e3, rc.frequency, rc.offset * 1e3
    shift = f"{off:+g} mm " if off else ""
    return [
        "## Symbols and laws", "",
        "- x_c: position of the cart (the motorised one), m (mm in the figures).",
        "- x_jc: position of the joint cart, coupled to the cart by the spring K_s; the one to control, m.",
        "- r: reference position for the joint cart (and, through the laws, for the cart), m.",
        f"- u (V_m in the figures): motor voltage, V, clamped at +-{lim:g} V; the figures shade the samples "
        "with |u| at that limit (saturated).",
        f"- square reference: r = {shift}+{A:g} mm while frac(f t) < 1/2, {shift}-{A:g} mm after, f = {f:g} Hz "
        f"(period {1 / f:g} s, A = {A:g} mm), derivatives zero between the jumps.",
        f"- sine reference: r = {shift}{A:g} mm sin(2 pi f t), f = {f:g} Hz.",
        "- LQR: linear-quadratic regulator, u = -K (x - [r, r, r', r']), K from Bryson's rule on the sampled "
        "linear model.",
        "- LQI: the LQR with integral action on the joint cart's error (x_jc - r), designed on the sampled "
        "loop.",
        "- GDI: generalised dynamic inversion in two loops (outer: joint cart -> a cart position command; "
        "inner: cart -> voltage), each imposing error dynamics phi'' + c_1 phi' + c_2 phi = 0 through a "
        "dynamically scaled Moore-Penrose inverse, with null-space control; no robust term.",
        "- AGDI: adaptive GDI, the same two loops plus a sliding-mode robust term whose switching gain "
        "adapts on line from the sliding surfaces S (C_hat(t)).",
        "- ITAE: integral of t |e(t)| dt over [0, T], e = x_c - r or x_jc - r, in m s^2 (trapezoid over "
        "the samples); lower is better.",
        "",
    ]


def run_demo(out: Path, config=None, say=print) -> int:
    from lfjc.codegen import DEFAULT_OUT, generate
    from lfjc.codegen.tree import write_tree
    from lfjc.studies.compare import run_compare

    cfg = load_config(config)
    out.mkdir(parents=True, exist_ok=True)
    # The project's generated_c/ belongs to the default config; another config's code (or any,
    # outside a project: lfjc.core.project) goes beside the report, so the project's tree is never
    # overwritten by it.
    in_project = config is None and DEFAULT_OUT is not None
    gen_dir = DEFAULT_OUT if in_project else out / "generated_c"
    build_dir = harness.BUILD_DIR if in_project else out / "build"
    say(f"[1/5] regenerating {gen_dir}")
    write_tree(generate(cfg, CONTROLLERS), gen_dir)
    say("[2/5] building the firmware harness")
    binary = harness.build(build_dir=build_dir, generated_dir=gen_dir)
    duration = cfg.reference.duration
    rows = []
    say(f"[3/5] running the generated loops on the virtual cart ({duration:g} s each, unpaced)")
    for ctrl in CONTROLLERS:
        law = build_controller(ctrl, cfg)
        loop = ClosedLoop(cfg, law, "rig")
        for ref in REFERENCES:
            log = out / f"fw_{ctrl}_{ref}.csv"
            cmd = [str(binary), "--daq", "sim", "--controller", ctrl, "--reference", ref, "--duration",
                   repr(duration), "--log", str(log), "--fast", "--sensor", "rig",
                   "--manifest-sha256", harness.manifest_sha256(gen_dir)]
            p = subprocess.run(cmd, capture_output=True, text=True)
            if p.returncode != 0:
                say(f"      {ctrl}/{ref}: harness exited {p.returncode}: {p.stderr.strip()}")
                return 1
            fw = log_metrics(read_log(log), square=(ref == "square"))
            sim = loop.run(ref, duration)
            # Both from the measured positions: the harness logs only what it measured.
            py = compute_metrics(sim.t, sim.ref[:, 0], sim.y[:, 0], sim.y[:, 1], sim.u, ref == "square")
            rows.append((ctrl, ref, fw, py))
            say(f"      {ctrl:4s} {ref:6s}  ITAE x_c {fw['itae_xc']:.4g}  x_jc {fw['itae_xjc']:.4g} m s^2  "
                f"(Python: {py['itae_xc']:.4g}, {py['itae_xjc']:.4g})  -> {log}")
    say("[4/5] simulation study (lfjc compare)")
    study = out / "study"
    res = run_compare(cfg, study)
    for sc in ("square", "sine"):
        say("      " + "  ".join(f"{lab} {sc} ITAE x_c {m['itae_xc']:.4g} x_jc {m['itae_xjc']:.4g}"
                                  for lab, m in res["sim"][sc].items()))
    say(f"      -> {study}/report.md")
    say("[5/5] writing the report")
    lines = ["# Demo report", "",
             f"Config: `{cfg.path}` (sha256 `{cfg.sha256[:16]}`), T_s = {cfg.sampling.T_s * 1e3:g} ms, "
             f"voltage limit {cfg.limits.voltage_limit:g} V, T = {duration:g} s. Produced by `make demo` "
             "(`lfjc demo --out DIR`, which writes this file, `report.html` with the figures embedded, the logs "
             "and `study/`).", ""]
    lines += glossary(cfg) + [
        "## The generated loop in the firmware harness (virtual cart, sensing as on the rig)",
        "",
        "ITAE in m s^2 over the logged samples, from the measured (encoder-quantized) positions in both "
        "columns; the Python column is the simulator's `--sensor rig` run of the same law.",
        "",
        "Reproduce: `lfjc demo --out DIR` (the table); one harness row: `lfjc build`, then "
        f"`lfjc run --daq sim --controller C --reference R --duration {duration:g} --log LOG --fast "
        "--sensor rig` and `lfjc analyze LOG`; its Python column: "
        f"`lfjc simulate --controller C --reference R --sensor rig --duration {duration:g} --log LOG`.",
        "",
        "| controller | reference | ITAE x_c harness | ITAE x_c Python | ITAE x_jc harness | ITAE x_jc Python | "
        "peak abs(u) (V) |",
        "|---|---|---|---|---|---|---|",
    ]
    for ctrl, ref, fw, py in rows:
        lines.append(f"| {ctrl.upper()} | {ref} | {fw['itae_xc']:.4g} | {py['itae_xc']:.4g} | "
                     f"{fw['itae_xjc']:.4g} | {py['itae_xjc']:.4g} | {fw['peak_u']:.3g} |")
    lines += ["", "Logs: " + ", ".join(f"`fw_{c}_{r}.csv`" for c, r, _, _ in rows), ""]
    study_md = study / "report.md"
    if study_md.exists():
        body = study_md.read_text().replace("](", "](study/").replace("`fig", "`study/fig")
        lines += ["## Simulation study (paper Tables 1-2, Figs. 4-6)", "", "The report of `lfjc compare` "
                  "(its own file: `study/report.md`), headings one level down.", "",
                  "\n".join(("#" + ln) if ln.startswith("#") else ln for ln in body.splitlines())]
    write_text_atomic(out / "report.md", "\n".join(lines) + "\n")
    write_report_html(out / "report.md")
    summary = {f"{c}/{r}": {"harness": {k: fw[k] for k in ("itae_xc", "itae_xjc", "peak_u", "rms_u")},
                            "python": {k: py[k] for k in ("itae_xc", "itae_xjc", "peak_u", "rms_u")}}
               for c, r, fw, py in rows}
    write_text_atomic(out / "harness_results.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
    say(f"report: {out / 'report.md'}, {out / 'report.html'} (figures embedded)")
    say(f"figures: {study}/fig4_square.png, fig5_sine.png, fig6_voltage.png, fig_tradeoff.png")
    return 0
