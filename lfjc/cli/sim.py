"""``lfjc simulate``, ``analyze``, ``demo`` and the studies on the simulated loop and the twin:
``compare``, ``tuned-compare``, ``twin-compare``, ``montecarlo``, ``sensitivity``,
``paper-conditions``, ``ablation``."""

from __future__ import annotations

import argparse
import json
import math
import sys

from lfjc.cli.common import (COLUMNS_HELP, FIGURE, POSITION_LIMIT_EXIT, UsageError, _add_figure_options, _check_in_file,
                             _check_log_path, _check_out_dir, _check_out_path, _columns_arg, _controller_list, _count,
                             _Deprecated, _duration, _inputs_of, _load, _no_overlap, _nonneg_float, _positive_float,
                             _print_metrics, _required, _scenario_arg, _seed)


def cmd_simulate(args) -> int:
    from lfjc.derive import build_controller
    from lfjc.sim.metrics import compute_metrics
    from lfjc.sim.simulate import ClosedLoop

    cfg = _load(args)
    scenario = _scenario_arg(args.scenario, args, runs=True)
    if scenario is not None and args.sensor is not None:
        raise UsageError("--sensor and --scenario both given: the scenario names its sensor path ([sensor].path)")
    _required(args, "log", "--log")
    out = _check_log_path(args.log)
    plot = _check_out_path(args.plot, "--plot", FIGURE) if args.plot is not None else None
    _no_overlap(_inputs_of(args), {"--log": out, "--log (sidecar)": f"{out}.json", "--plot": plot})
    law = build_controller(args.controller, cfg)
    if scenario is None:
        sensor = args.sensor or "ideal"
        res = ClosedLoop(cfg, law, sensor).run(args.reference, args.duration, args.frequency, args.amplitude)
    else:
        from lfjc.sim.twin import TwinLoop
        sensor = scenario.sensor
        res = TwinLoop(cfg, law, scenario=scenario).run(args.reference, args.duration, frequency=args.frequency,
                                                        amplitude=args.amplitude)
    # The harness's supervisor stops at the first measured position beyond the limit (0 V).
    lim = cfg.limits.position_limit
    res = res.stopped_at_limit(lim)
    m = compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u, args.reference == "square")
    if not all(math.isfinite(v) for v in (m["itae_xc"], m["itae_xjc"], m["peak_u"])):
        print(f"lfjc: error: the {args.controller} simulation produced non-finite values", file=sys.stderr)
        return 1
    from lfjc.io.logs import write_result
    write_result(res, out, sidecar={"reference": args.reference, "config_sha256": cfg.sha256, "sensor": sensor})
    if plot:
        from lfjc.io.plots import plot_run
        dist = scenario.disturbance_samples(res.t) if scenario is not None and scenario.has_disturbance else None
        plot_run(res, plot, disturbance=dist, reference=args.reference)
    extra = {"controller": args.controller, "reference": args.reference, "sensor": sensor}
    if scenario is not None:
        extra["scenario"] = scenario.name
    if res.exit_reason != "completed":
        extra["exit_reason"] = res.exit_reason
    _print_metrics(m, args.json, extra)
    if res.exit_reason == "position_limit":
        k = res.stop_step
        peak = max(abs(float(v)) for v in res.y[k, :2])
        print(f"lfjc: position limit: measured |x| = {peak:.4g} m > {lim:g} m at t = {res.t[k]:.4g} s "
              f"(sample {k}); stopped at 0 V as the harness does, log ends there", file=sys.stderr)
        return POSITION_LIMIT_EXIT
    return 0


def cmd_paper_conditions(args) -> int:
    from pathlib import Path

    from lfjc.studies.paper_conditions import write_study

    cfg = _load(args)
    out = _check_out_dir(args.out)
    res = write_study(cfg, out, quick=args.quick, fmt=args.format, dpi=args.dpi)
    rows = res["conditions"]
    full = sum(r["agdi_wins"] == 4 for r in rows)
    print(f"AGDI lowest in all 4 cells under {full} of {len(rows)} conditions; "
          f"most cells won: {max(r['agdi_wins'] for r in rows)} of 4")
    print(f"wrote {out}/report.md, results.json, pareto_square.{args.format}, pareto_sine.{args.format}")
    return 0


def cmd_ablation(args) -> int:
    from lfjc.studies.ablation_report import write_study

    cfg = _load(args)
    out = _check_out_dir(args.out)
    if args.overlay is not None:
        _check_in_file(args.overlay, "--overlay")
    res = write_study(cfg, out, quick=args.quick, overlay=args.overlay)
    t = res["targets"]
    for k, r in t["rejection"].items():
        print(f"{k}: matched-disturbance ITAE within 10 %: {'met' if r['met'] else 'not met'}")
    for k, r in t["chattering"].items():
        print(f"{k}: chattering at equal rejection <= 0.7x fixed-gain SM: {'met' if r['met'] else 'not met'} "
              f"(TV ratio {r['ratio_tv']:.3g}, equal rejection {'yes' if r['equal'] else 'no'})")
    print(f"wrote {out}/report.md, results.json, fig_disturbance.png, fig_chat.png, fig_S.png")
    return 0


def cmd_analyze(args) -> int:
    from lfjc.io.logs import load_log, log_metrics

    plot = _check_out_path(args.plot, "--plot", FIGURE) if args.plot is not None else None
    _no_overlap({"log": args.log}, {"--plot": plot})
    cols = load_log(args.log, args.columns)
    m = log_metrics(cols, path=args.log)
    if plot:
        from lfjc.io.plots import plot_log
        plot_log(cols, None, plot)
    _print_metrics(m, args.json, {"log": str(args.log)})
    return 0


def cmd_demo(args) -> int:
    from pathlib import Path

    from lfjc.studies.demo import run_demo
    _check_out_dir(args.out, parents=True)
    if args.config is not None:
        _load(args)
    return run_demo(Path(args.out), args.config)


def _twin_config(args):
    """The config with ``--twin`` applied (``'none'``: as is)."""
    from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay

    cfg = _load(args)
    overlay = getattr(args, "twin", None)
    if overlay is None:
        overlay = default_twin_overlay()
    if str(overlay) != "none":
        _check_in_file(overlay, "--twin")
    return cfg if str(overlay) == "none" else apply_twin_overlay(cfg, overlay)


def _out_dir(path):
    p = _check_out_dir(path)
    p.mkdir(exist_ok=True)
    return p


def cmd_montecarlo(args) -> int:
    from lfjc.studies.montecarlo import run_montecarlo, summary_table, write_outputs

    scenario = _scenario_arg(args.scenario, args, runs=True)
    if scenario is not None and args.twin != "none":
        raise UsageError("--scenario replaces the [twin] options: not with --twin")
    cfg = _twin_config(args)
    from lfjc.studies.montecarlo import available_memory, memory_estimate
    need, have = memory_estimate(cfg, args.controllers, args.runs, args.duration, args.jobs), available_memory()
    if have is not None and need > 0.8 * have:
        raise UsageError(f"--runs {args.runs} over {args.duration or cfg.reference.duration:g} s would hold about "
                         f"{need / 2**30:.3g} GiB at once, and {have / 2**30:.3g} GiB are available: lower "
                         f"--duration or --jobs")
    out = _out_dir(args.out)
    res = run_montecarlo(cfg, args.controllers, args.reference, args.runs, args.spread, args.seed,
                         args.duration, args.jobs, progress=not args.quiet, scenario=scenario)
    files = write_outputs(res, out, fmt=args.format)
    print(summary_table(res), end="")
    print(f"{len(res.factors)} plants x {len(res.runs)} controllers in {res.wall_time:.1f} s "
          f"(of which compiling {res.compile_time:.1f} s); wrote {', '.join(f.name for f in files)} to {out}")
    return 0


def cmd_twin_compare(args) -> int:
    from lfjc.studies.twin_compare import run_twin_compare, tables_markdown, write_twin_compare

    scenario = _scenario_arg(args.scenario, args, runs=True)
    if scenario is not None and (args.twin is not None or args.ablation):
        raise UsageError("--scenario replaces the [twin] options: not with --twin or --ablation")
    cfg = _load(args) if scenario is not None else _twin_config(args)
    out = _out_dir(args.out)
    runs = run_twin_compare(cfg, args.duration, scenario=scenario)
    write_twin_compare(runs, cfg, out, scenario=scenario, fmt=args.format)
    print(tables_markdown(runs, cfg, scenario=scenario), end="")
    if args.ablation:
        from lfjc.core.atomic import write_text_atomic
        from lfjc.studies.twin_compare import ablation_markdown, run_ablation
        text = ablation_markdown(run_ablation(cfg, args.duration), cfg)
        write_text_atomic(out / "twin_ablation.md", text)
        print(text, end="")
    print(f"wrote {out}/twin_tables.md, twin_metrics.json, twin_square.{args.format}, twin_sine.{args.format} "
          f"and the twin CSV logs")
    return 0


def _spread(text):
    v = _nonneg_float("--spread")(text)
    if v >= 1:
        raise argparse.ArgumentTypeError(f"--spread must be in [0, 1), got {text!r}")
    return v


def cmd_sensitivity(args) -> int:
    from lfjc.studies.sensitivity import format_table, sensitivities, to_json

    cfg = _load(args)
    if args.duration is not None and args.duration * cfg.sampling.sample_rate < 2:
        raise UsageError(f"--duration {args.duration:g} s is shorter than two samples")
    info, rows = sensitivities(cfg, args.controller, args.reference, args.duration, path=args.path)
    if args.json:
        print(json.dumps(to_json(info, rows), sort_keys=True))
    else:
        print(format_table(info, rows))
    return 0


def cmd_compare(args) -> int:
    import time
    from pathlib import Path

    from lfjc.studies.compare import run_compare

    cfg = _load(args)
    out = _check_out_dir(args.out, parents=True)
    t0 = time.perf_counter()
    res = run_compare(cfg, out, duration=args.duration, sensor=args.sensor, fmt=args.format)
    wall = time.perf_counter() - t0
    for sc in ("square", "sine"):
        for lab in ("LQR", "GDI", "AGDI"):
            m = res["sim"][sc][lab]
            print(f"{sc:6s} {lab:4s} ITAE x_c = {m['itae_xc']:.4g}  ITAE x_jc = {m['itae_xjc']:.4g} "
                  f"m s^2  peak |u| = {m['peak_u']:.3g} V")
    print(f"wrote {out}/results.json, report.md and 4 figures in {wall:.2f} s")
    return 0


def cmd_tuned_compare(args) -> int:
    from pathlib import Path

    from lfjc.core.config import load_config
    from lfjc.core.atomic import write_text_atomic
    from lfjc.studies.tune import tuned_compare, tuned_compare_markdown

    configs = {"lqr": load_config(args.lqr), "gdi": load_config(args.gdi), "agdi": load_config(args.agdi)}
    baseline = _load(args)
    out = _check_out_dir(args.out, parents=True)
    overlay = None
    if args.twin != "none":
        from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
        overlay = default_twin_overlay() if args.twin is None else Path(args.twin)
        _check_in_file(overlay, "--twin")
        apply_twin_overlay(baseline, overlay)  # a bad overlay fails here, before any run
    out.mkdir(parents=True, exist_ok=True)
    res = tuned_compare(configs, baseline, args.duration, overlay, out / "runs")
    md = tuned_compare_markdown(res)
    write_text_atomic(out / "tuned_compare.md", md)
    write_text_atomic(out / "tuned_compare.json", json.dumps(res, indent=2) + "\n")
    print(md, end="")
    print(f"wrote {out}/tuned_compare.md and tuned_compare.json")
    return 0


def _parser_simulate(sub) -> None:
    from lfjc.derive import CONTROLLERS
    from lfjc.signals.reference import EXCITATION_KINDS, KINDS
    from lfjc.sim.simulate import SENSORS

    s = sub.add_parser("simulate", help="closed-loop simulation of one controller")
    s.add_argument("--controller", choices=CONTROLLERS, required=True)
    s.add_argument("--reference", choices=KINDS + EXCITATION_KINDS, required=True)
    s.add_argument("--frequency", type=_positive_float("--frequency"), help="Hz (default: config)")
    s.add_argument("--amplitude", type=_nonneg_float("--amplitude"), help="m (default: config)")
    s.add_argument("--duration", type=_duration, help="s (default: config)")
    s.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    s.add_argument("--sensor", choices=SENSORS, help="ideal (default) or rig")
    s.add_argument("--scenario", help="plant scenario TOML (configs/scenarios/; sensor, delay, friction, "
                                      "mismatch, disturbances); exclusive with --sensor")
    s.add_argument("--log", metavar="FILE", help="run log to write: .csv, or .mat (MATLAB v5) (sidecar LOG.json beside it)")
    s.add_argument("--out", dest="log", metavar="FILE", action=_Deprecated, new="--log", help="deprecated spelling of --log")
    s.add_argument("--plot", help="figure to write (.png, .pdf or .svg): positions, voltage, a zoom on the "
                                  "first step; the scenario's disturbances; AGDI's C_hat(t) and S(t)")
    _add_figure_options(s, directory=False)
    s.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    s.set_defaults(func=cmd_simulate)


def _parser_analyze(sub) -> None:
    a = sub.add_parser("analyze", help="metrics (and a figure) of a run log from simulate or run")
    a.add_argument("log", help="run log: the project's CSV (header t,r,x_c,x_jc,v_c,v_jc,u,...), a CSV "
                               "with --columns, or a .mat (named signals, Simulink structure with time, "
                               "QUARC matrix)")
    a.add_argument("--columns", type=_columns_arg, help=COLUMNS_HELP)
    a.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    a.add_argument("--plot", help="figure to write (.png, .pdf or .svg)")
    _add_figure_options(a, directory=False)
    a.set_defaults(func=cmd_analyze)


def _parser_demo(sub) -> None:
    d = sub.add_parser("demo", help="regenerate, build, run the generated loops on the virtual cart, report")
    d.add_argument("--out", default="out/demo", help="report directory (default out/demo)")
    d.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    _add_figure_options(d, directory=False)
    d.set_defaults(func=cmd_demo)


def _parser_paper_conditions(sub) -> None:
    pc = sub.add_parser("paper-conditions", help="the paper's ordering searched over prefilter, deviation, "
                                                 "LQR weight, T and sample rate; Pareto fronts over w")
    pc.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    pc.add_argument("--out", required=True, help="report directory")
    pc.add_argument("--quick", action="store_true", help="a 4-condition subset (for tests)")
    _add_figure_options(pc, directory=True, dpi_default=150)
    pc.set_defaults(func=cmd_paper_conditions)


def _parser_ablation(sub) -> None:
    ab = sub.add_parser("ablation", help="LQR, LQI, GDI, GDI + integral, fixed-gain sliding mode, AGDI per "
                                         "adaptation law, on every scenario; the issue's targets")
    ab.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    ab.add_argument("--out", required=True, help="report directory")
    ab.add_argument("--overlay", help="[agdi]-only TOML of the active variants (default configs/agdi_active.toml)")
    ab.add_argument("--quick", action="store_true", help="3 scenarios, 4 s runs, short grids (for tests)")
    ab.set_defaults(func=cmd_ablation)


def _parser_sensitivity(sub) -> None:
    from lfjc.derive import CONTROLLERS

    sn = sub.add_parser("sensitivity", help="ranked normalized ITAE sensitivities to gains and plant parameters")
    sn.add_argument("--controller", choices=CONTROLLERS, required=True)
    sn.add_argument("--reference", choices=("square", "sine"), required=True)
    sn.add_argument("--duration", type=_duration, help="s (default: config)")
    sn.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    sn.add_argument("--json", action="store_true", help="print the table as one JSON object")
    sn.add_argument("--sensor", dest="path", choices=("ideal", "twin"), default="ideal",
                    help="differentiable loop: ideal sensor, or the twin of the config's [twin] section with quantization as noise")
    sn.add_argument("--path", dest="path", choices=("ideal", "twin"), action=_Deprecated, new="--sensor",
                    help="deprecated spelling of --sensor")
    sn.set_defaults(func=cmd_sensitivity)


def _parser_tuned_compare(sub) -> None:
    tc2 = sub.add_parser("tuned-compare", help="each controller from its own tuned config, through lfjc compare "
                                               "(and the twin), beside the default gains")
    tc2.add_argument("--lqr", required=True, help="tuned config of the LQR (from lfjc tune)")
    tc2.add_argument("--gdi", required=True, help="tuned config of GDI")
    tc2.add_argument("--agdi", required=True, help="tuned config of AGDI")
    tc2.add_argument("--config", help="baseline (untuned) config (default configs/lfjc_default.toml)")
    tc2.add_argument("--twin", help="[twin] overlay TOML (default configs/twin_rig.toml), or 'none'")
    tc2.add_argument("--duration", type=_duration, help="s (default: config)")
    tc2.add_argument("--out", required=True, help="output directory (created if missing)")
    tc2.set_defaults(func=cmd_tuned_compare)


def _parser_montecarlo(sub) -> None:
    from lfjc.derive import CONTROLLERS
    from lfjc.signals.reference import KINDS

    mc = sub.add_parser("montecarlo", help="robustness: N sampled plants x controllers on the twin")
    mc.add_argument("--out", required=True, help="directory for montecarlo.{csv,md,json,png}")
    mc.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    mc.add_argument("--twin", default="none",
                    help="[twin] overlay TOML, or 'none' (default: the config's [twin] as is)")
    mc.add_argument("--scenario", help="plant scenario TOML: its plant is the centre of the sampled box")
    mc.add_argument("--runs", type=_count("--runs", 100_000), default=1000, help="sampled plants (default 1000)")
    mc.add_argument("--spread", type=_spread, default=0.2,
                    help="K_s, m_jc, B_eq, B_eqjc each x U[1-s, 1+s] (default 0.2)")
    mc.add_argument("--seed", type=_seed, default=0, help="seed of the sampled plants (default 0)")
    mc.add_argument("--reference", choices=KINDS, default="sine")
    mc.add_argument("--duration", type=_duration, help="s (default: config)")
    mc.add_argument("--controllers", type=_controller_list, default=CONTROLLERS,
                    help=f"comma-separated subset of {','.join(CONTROLLERS)} (default all)")
    mc.add_argument("--jobs", type=_count("--jobs"), help="threads (default: the number of cores)")
    mc.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_figure_options(mc, directory=True)
    mc.set_defaults(func=cmd_montecarlo)


def _parser_twin_compare(sub) -> None:
    tc = sub.add_parser("twin-compare", help="Tables 3-4 analogue: LQR, GDI, AGDI on the rig-like twin")
    tc.add_argument("--out", required=True, help="directory for the tables, figures and logs")
    tc.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    tc.add_argument("--twin", help="[twin] overlay TOML (default configs/twin_rig.toml), or 'none'")
    tc.add_argument("--scenario", help="plant scenario TOML for the twin runs (instead of --twin)")
    tc.add_argument("--duration", type=_duration, help="s (default: config)")
    tc.add_argument("--ablation", action="store_true",
                    help="also run each twin effect alone (twin_ablation.md)")
    _add_figure_options(tc, directory=True)
    tc.set_defaults(func=cmd_twin_compare)


def _parser_compare(sub) -> None:
    from lfjc.sim.simulate import SENSORS

    c = sub.add_parser("compare", help="LQR, GDI and AGDI on the paper's scenarios (Tables 1-2, "
                                       "Figs. 4-6) and the equal-effort sweep")
    c.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    c.add_argument("--duration", type=_duration, help="s (default: config)")
    c.add_argument("--sensor", choices=SENSORS, default="ideal")
    c.add_argument("--out", required=True, help="output directory (created if missing)")
    _add_figure_options(c, directory=True)
    c.set_defaults(func=cmd_compare)


# Each command of this family and the function that adds its subparser (lfjc.cli.build_parser
# calls them in the order `lfjc --help` lists the commands).
PARSERS = {
    "simulate": _parser_simulate,
    "analyze": _parser_analyze,
    "demo": _parser_demo,
    "paper-conditions": _parser_paper_conditions,
    "ablation": _parser_ablation,
    "sensitivity": _parser_sensitivity,
    "tuned-compare": _parser_tuned_compare,
    "montecarlo": _parser_montecarlo,
    "twin-compare": _parser_twin_compare,
    "compare": _parser_compare,
}

