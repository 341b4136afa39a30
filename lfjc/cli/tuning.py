"""``lfjc tune``, ``identify`` and ``margins``: gains tuned through the closed loop, the plant
fitted to a run log, the margins of the loop as it runs."""

from __future__ import annotations

import argparse
import json
import math
import sys

from lfjc.cli.common import (_DEPRECATED, COLUMNS_HELP, FIGURE, TOML, UsageError, _add_figure_options, _check_in_file,
                             _check_out_path, _columns_arg, _count, _Deprecated, _duration, _inputs_of, _load,
                             _no_overlap, _nonneg_float, _Parser, _positive_float, _required, _scenario_arg, _seed)


def cmd_identify(args) -> int:
    from lfjc.studies.identify import identify, read_log, write_config
    from lfjc.io.logs import check_period

    cfg = _load(args)
    _required(args, "save_config", "--save-config")
    out = _check_out_path(args.save_config, "--save-config", TOML)
    plot = _check_out_path(args.plot, "--plot", FIGURE) if args.plot is not None else None
    _no_overlap(_inputs_of(args, log=args.log), {"--save-config": out, "--plot": plot})
    log = read_log(args.log, args.columns)
    check_period(log.path, log.T_s, cfg)
    validate = None
    if args.validate is not None:
        validate = read_log(args.validate, args.columns)
        check_period(validate.path, validate.T_s, cfg)
    friction = {"on": True, "off": False}.get(args.friction)
    if friction is None:  # auto: fit friction when the config's twin has it enabled
        friction = cfg.twin.coulomb_c > 0 or cfg.twin.coulomb_jc > 0
    if friction and (cfg.twin.coulomb_c == 0 or cfg.twin.coulomb_jc == 0):
        cfg = cfg.replace("twin", coulomb_c=cfg.twin.coulomb_c or 0.1, coulomb_jc=cfg.twin.coulomb_jc or 0.1)
    progress = None if args.verbose else _identify_progress(args.max_iter)
    try:
        ident = identify(cfg, log, friction=friction, interval=args.interval, max_iter=args.max_iter,
                         verbose=args.verbose, progress=progress)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    finally:
        if progress is not None:
            sys.stderr.write("\n")
    if not ident.success:
        if args.verbose:
            print(ident.report())
        raise UsageError(f"identification did not converge (IPOPT {ident.status} after {ident.iterations} "
                         f"iterations); nothing written")
    bad = [n for n, v in zip(ident.names, ident.values) if not math.isfinite(float(v))]
    if bad:
        raise UsageError(f"identification gave a non-finite {bad[0]}; nothing written")
    from lfjc.core.log_schema import TRUE_POSITIONS
    rig = " (no measured positions in the log: read as the encoder positions of a rig log)" \
        if log.position_columns == TRUE_POSITIONS else ""
    print(f"log {log.path}: {log.t.size} samples, T_s = {log.T_s:g} s, positions from "
          f"{','.join(log.position_columns)}{rig}")
    print(ident.report())
    fits = None
    if plot is not None or validate is not None:
        from lfjc.studies.identify import replay
        try:
            fits = [replay(cfg, ident, log, "identification", args.interval)]
            if validate is not None:
                fits.append(replay(cfg, ident, validate, "validation", args.interval))
        except ValueError as exc:
            raise UsageError(f"{validate.path if validate is not None else log.path}: {exc}; nothing written") from None
        if validate is not None:
            v = fits[-1]
            print(f"validation on {validate.path}: fit x_c = {v.fit_pct[0]:.3f} %  x_jc = {v.fit_pct[1]:.3f} %  "
                  f"RMS residual {v.rms[0] * 1e6:.3g} / {v.rms[1] * 1e6:.3g} \u00b5m (the identified plant on the "
                  f"log's volts, restarted from the measured state every {args.interval} samples)")
    write_config(cfg, ident, log, out)
    print(f"wrote {out}")
    if plot is not None:
        from lfjc.studies.identify import plot_fit
        plot_fit(fits, plot)
        print(f"wrote {plot}")
    return 0


def _bound_spec(text):
    """``NAME=LO:HI`` for ``lfjc tune --bound``."""
    try:
        name, rng = text.split("=", 1)
        lo, hi = (float(v) for v in rng.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--bound must look like NAME=LO:HI, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise argparse.ArgumentTypeError(f"--bound {name}: bounds must be finite, got {text!r}")
    return name.strip(), (lo, hi)


def _identify_progress(max_iter: int):
    """``lfjc identify``'s progress on a terminal's stderr: one line, rewritten after every
    IPOPT iteration and ended when the fit ends; nothing when stderr is not a terminal (logs,
    pipes and the one-line error promise untouched)."""
    import time
    if not sys.stderr.isatty():
        return None
    t0 = time.monotonic()

    def report(k: int, cost: float) -> None:
        sys.stderr.write(f"\rlfjc identify: iteration {k} of at most {max_iter}, cost {cost:.6g}, "
                         f"{time.monotonic() - t0:.0f} s\033[K")
        sys.stderr.flush()
    return report


def _tune_progress(k: int, cost: float, best: float) -> None:
    """One stderr line per IPOPT iteration of ``lfjc tune``."""
    print(f"lfjc tune: iteration {k}: cost {cost:.6g}, best {best:.6g}", file=sys.stderr, flush=True)


class _TuneParser(_Parser):
    """The ``tune`` subparser: keeps its arguments as typed (``args.typed_args``), for the
    command line recorded in the header of the written config."""

    def parse_known_args(self, args=None, namespace=None):
        ns, rest = super().parse_known_args(args, namespace)
        ns.typed_args = list(sys.argv[1:] if args is None else args)
        return ns, rest


def _tune_command(args) -> str | None:
    """``lfjc tune`` and its arguments exactly as given, shell-quoted."""
    import shlex
    typed = getattr(args, "typed_args", None)
    return None if typed is None else shlex.join(["lfjc", "tune", *typed])


def _tune_check_and_write(args, text: str, out, controller: str):
    """The margin check of a tuned config (``lfjc.studies.tune.margin_check``: the loop as it
    runs, on the nominal and ``--robust N`` (default 8) sampled plants), then the write: only
    when every target is met, or with --allow-unsafe; the margins go into its header either
    way. Returns ``(check, written)``."""
    from lfjc.core.atomic import write_text_atomic
    from lfjc.core.config import parse_config
    from lfjc.studies.tune import CHECK_PLANTS, TuneError, insert_header, margin_check
    tuned = parse_config(text, str(out))  # the output must load before it is written
    try:
        chk = margin_check(tuned, controller, plants=args.robust or CHECK_PLANTS, seed=args.seed)
    except TuneError as exc:
        raise UsageError(str(exc)) from None
    text = insert_header(text, chk.header_lines(allowed=args.allow_unsafe))
    parse_config(text, str(out))
    written = bool(chk.met or args.allow_unsafe)
    if written:
        write_text_atomic(out, text)
    return chk, written


def _tune_verdict(chk, out, written: bool) -> int:
    """Exit code of ``lfjc tune`` after the margin check: 0 when the targets are met; with
    --allow-unsafe 0 and a warning line; otherwise 1 and one error line (nothing written)."""
    if chk.met:
        return 0
    if written:
        print(f"lfjc: warning: {chk.error()}; wrote {out} anyway (--allow-unsafe)", file=sys.stderr)
        return 0
    _DEPRECATED.clear()  # the error stays one line, as for every other error
    print(f"lfjc: error: {chk.error()}; {out} not written (--allow-unsafe writes it anyway)", file=sys.stderr)
    return 1


def _tune_print_check(args, chk) -> None:
    """The margins table on stdout (with --json the margins are in the JSON object)."""
    if not args.json:
        print("\n".join(chk.table()))


def cmd_tune(args) -> int:
    from lfjc.studies.tune import TuneError, tune

    cfg = _load(args)
    _required(args, "save_config", "--save-config")
    out = _check_out_path(args.save_config, "--save-config", TOML)
    _no_overlap(_inputs_of(args), {"--save-config": out})
    scenario_list = args.scenario_or_reference or []  # --scenario is repeatable for --margin-constraints
    if args.margin_constraints:
        return _tune_margin_constraints(args, cfg, out, scenario_list)
    if args.max_wall is not None:
        raise UsageError("--max-wall applies only with --margin-constraints")
    if len(scenario_list) > 1:
        raise UsageError("--scenario given more than once: only --margin-constraints takes several")
    args.scenario_or_reference = scenario_list[0] if scenario_list else None
    if args.scenario_or_reference is not None:  # --scenario FILE; --scenario square|sine|both is the old --reference
        if args.scenario_or_reference in ("square", "sine", "both"):
            _DEPRECATED.append(f"lfjc: --scenario {args.scenario_or_reference} is deprecated, use --reference "
                               f"{args.scenario_or_reference} (--scenario FILE is a plant scenario)")
            args.scenario = args.scenario_or_reference
        elif args.plant_scenario is not None:
            raise UsageError("--scenario FILE and --plant-scenario both given: use --scenario FILE")
        else:
            args.plant_scenario = args.scenario_or_reference
    sim_cfg = cfg
    plant_scenario = _scenario_arg(args.plant_scenario, args)
    if plant_scenario is not None and (args.path != "twin" or args.twin is not None):
        raise UsageError("--scenario FILE (--plant-scenario) needs --sensor twin and replaces --twin")
    if args.twin is not None and args.path != "twin":
        raise UsageError("--twin applies only with --sensor twin")
    if args.path == "twin" and args.twin != "none":
        from lfjc.sim.twin import apply_twin_overlay, default_twin_overlay
        overlay = default_twin_overlay() if args.twin is None else args.twin
        _check_in_file(overlay, "--twin")
        sim_cfg = apply_twin_overlay(cfg, overlay)
    if args.margins:
        return _tune_margins(args, cfg, out)
    bounds = dict(args.bound or [])
    if len(bounds) != len(args.bound or []):
        raise UsageError("--bound given twice for the same gain")
    try:
        r = tune(cfg, args.controller, args.scenario, robust=args.robust, seed=args.seed,
                 w_xc=args.weight_xc, bound_factor=args.bound_factor, bounds=bounds,
                 rms_limit=args.rms_limit, max_iter=args.max_iter, duration=args.duration,
                 verbose=args.verbose, path=args.path, sim_cfg=sim_cfg, plant_scenario=plant_scenario,
                 progress=None if (args.quiet or args.verbose) else _tune_progress, command=_tune_command(args))
    except TuneError as exc:
        raise UsageError(str(exc)) from None
    chk, written = _tune_check_and_write(args, r.config_text, out, r.controller)
    if args.json:
        print(json.dumps({
            "controller": r.controller, "out": str(out), "written": written, "status": r.status,
            "success": r.success,
            "iterations": r.iterations, "wall_s": r.wall_s, "cost0": r.cost0, "cost": r.cost,
            "tuned": {k: [a, b] for k, a, b in zip(r.keys, r.v0.tolist(), r.v.tolist())},
            "held": r.held, "metrics0": r.metrics0, "metrics": r.metrics, "rho0": r.rho0,
            "rho": r.rho, "rho_max": r.rho_max, "settings": r.settings,
            "rejected_trial_points": r.rejected, "evaluations": r.evaluations, "margin_check": chk.to_json(),
            "units": {"itae": "m s^2", "u": "V", "T": "s"}}, sort_keys=True))
        return _tune_verdict(chk, out, written)
    print(f"{r.controller}: IPOPT {r.status} after {r.iterations} iterations, {r.wall_s:.1f} s; "
          f"cost {r.cost0:.6g} -> {r.cost:.6g}; {f'wrote {out}' if written else 'not written'}")
    for k, a, b in zip(r.keys, r.v0, r.v):
        print(f"  {k:<36} {a:>12.6g} -> {b:<12.6g}")
    if r.held:
        print("  held (default 0, no --bound): " + ", ".join(r.held))
    T = r.settings["duration_s"]
    for s in ("square", "sine"):
        m0, m1 = r.metrics0[s], r.metrics[s]
        print(f"  {s:<6} T = {T:g} s  ITAE x_c {m0['itae_xc']:.5g} -> {m1['itae_xc']:.5g} m s^2   "
              f"ITAE x_jc {m0['itae_xjc']:.5g} -> {m1['itae_xjc']:.5g} m s^2   "
              f"RMS u {m0['rms_u']:.3g} -> {m1['rms_u']:.3g} V")
    print(f"  spectral radius of the linearized loop of the cost ({r.settings['path']} sensing) {r.rho0:.6f} -> "
          f"{r.rho:.6f} (limit {r.rho_max:.6f})")
    _tune_print_check(args, chk)
    return _tune_verdict(chk, out, written)


def _tune_margins(args, cfg, out) -> int:
    """``lfjc tune --margins``: the margin line search of docs/tuning.md, section 8."""
    from lfjc.studies.tune import TuneError, margin_line_search
    if args.path != "ideal" or args.plant_scenario or args.twin or args.bound or args.rms_limit:
        raise UsageError("--margins takes only --controller, --robust, --seed, --config, --save-config, --json, "
                         "--allow-unsafe")
    if args.robust < 0:
        raise UsageError(f"--robust must be >= 0, got {args.robust}")
    plants = args.robust or 8
    try:
        r = margin_line_search(cfg, args.controller, plants=plants, seed=args.seed)
    except TuneError as exc:
        raise UsageError(str(exc)) from None
    w = r["worst"]
    from lfjc.studies.tune import comment_safe
    command = _tune_command(args) or (f"lfjc tune --margins --controller {args.controller} --robust {plants} "
                                      f"--seed {args.seed}")
    text = (f"# Tuned by `{comment_safe(command)}`: bandwidth scale {r['scale']:.6g} "
            f"(docs/tuning.md, section 8)\n" + r["config"].to_toml())
    chk, written = _tune_check_and_write(args, text, out, args.controller)
    if args.json:
        print(json.dumps({"controller": args.controller, "out": str(out), "written": written, "scale": r["scale"],
                          "plants": plants, "seed": args.seed, "worst": w, "evaluations": len(r["evaluations"]),
                          "wall_s": r["wall_s"], "margin_check": chk.to_json()}, sort_keys=True))
        return _tune_verdict(chk, out, written)
    print(f"{args.controller}: bandwidth scale {r['scale']:.4f} ({len(r['evaluations'])} evaluations, "
          f"{r['wall_s']:.1f} s); worst of {plants + 1} plants, rig loop with 1 sample of delay: "
          f"DM {w['delay_margin_samples']:.3g} samples, GM up {w['gain_margin_up_db']:.3g} dB, "
          f"GM down {w['gain_margin_down_db']:.3g} dB, modulus margin {w['modulus_margin']:.4f}; "
          f"{f'wrote {out}' if written else 'not written'}")
    _tune_print_check(args, chk)
    return _tune_verdict(chk, out, written)


def _tune_margin_constraints(args, cfg, out, scenario_files) -> int:
    """``lfjc tune --margin-constraints``: the robust tuner of docs/tuning.md, section 9."""
    from lfjc.studies.robust_tune import robust_tune
    from lfjc.studies.tune import TuneError
    if args.margins or args.path != "ideal" or args.plant_scenario or args.twin or args.bound or args.rms_limit:
        raise UsageError("--margin-constraints does not take --margins, --sensor twin, --twin, --plant-scenario, "
                         "--bound or --rms-limit")
    if args.robust < 0:
        raise UsageError(f"--robust must be >= 0, got {args.robust}")
    scenarios = []
    for f in scenario_files:
        if f in ("square", "sine", "both"):
            raise UsageError(f"--scenario {f}: with --margin-constraints --scenario is a scenario FILE "
                             "(use --reference for the reference)")
        scenarios.append(_scenario_arg(f, args))
    try:
        r = robust_tune(cfg, args.controller, n=args.robust or 8, seed=args.seed, scenarios=scenarios,
                        reference=args.scenario, w_xc=args.weight_xc, max_iter=args.max_iter,
                        max_wall_s=110.0 if args.max_wall is None else args.max_wall, duration=args.duration,
                        verbose=args.verbose, progress=None if (args.quiet or args.verbose) else _tune_progress,
                        command=_tune_command(args))
    except TuneError as exc:
        raise UsageError(str(exc)) from None
    chk, written = _tune_check_and_write(args, r.config_text, out, r.controller)
    w = r.worst
    if args.json:
        def finite(d):  # unbounded margins as null, the convention of `lfjc margins --json`
            return {k: (None if isinstance(v, float) and math.isinf(v) else v) for k, v in d.items()}
        print(json.dumps({
            "controller": r.controller, "out": str(out), "written": written, "status": r.status,
            "success": r.success, "iterations": r.iterations, "wall_s": r.wall_s, "cost0": r.cost0, "cost": r.cost,
            "factors": dict(zip(r.names, r.factors.tolist())), "margin_check": chk.to_json(),
            "tuned": {k: [a, b] for k, a, b in zip(r.keys, r.values0.tolist(), r.values.tolist())},
            "metrics0": r.metrics0, "metrics": r.metrics, "worst0": finite(r.worst0), "worst": finite(w),
            "grid_min_abs_1_plus_L": r.min_mod1, "grid_min_abs_2_plus_L": r.min_mod2, "backoff": r.backoff,
            "samples": r.n_samples, "rejected_trial_points": r.rejected, "evaluations": r.evaluations,
            "settings": r.settings}, sort_keys=True, default=lambda v: None))
        return _tune_verdict(chk, out, written)
    fmt = lambda v: "n/a" if v is None else f"{v:.3g}"  # noqa: E731
    print(f"{r.controller}: IPOPT {r.status} after {r.iterations} iterations, {r.wall_s:.1f} s; cost "
          f"{r.cost0:.6g} -> {r.cost:.6g} over {r.n_samples} samples; back-off {r.backoff:.3g}; "
          f"{f'wrote {out}' if written else 'not written'}")
    for k, a, b in zip(r.keys, r.values0, r.values):
        print(f"  {k:<24} {a:>12.6g} -> {b:<12.6g}")
    print(f"  worst of {r.n_samples} samples, rig loop with 1 sample of delay: DM {fmt(w['delay_margin_samples'])} "
          f"samples, GM up {fmt(w['gain_margin_up_db'])} dB, GM down {fmt(w['gain_margin_down_db'])} dB, "
          f"modulus margin {w['modulus_margin']:.4f}, spectral radius {w['spectral_radius']:.5f}; "
          f"targets {'met' if w['met'] else 'NOT met'}")
    _tune_print_check(args, chk)
    return _tune_verdict(chk, out, written)


# ---- lfjc margins: linear analysis of the loop as it runs (lfjc.studies.margins) ----
MARGIN_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _delay_samples(text):
    from lfjc.studies.margins import MAX_DELAY
    v = _nonneg_float("--delay")(text)
    if v > MAX_DELAY:
        raise argparse.ArgumentTypeError(f"--delay must be at most {MAX_DELAY:g} samples, got {text!r}")
    return v


def cmd_margins(args) -> int:
    from lfjc.studies.margins import analyze, build_loop, format_report, plot_margins

    plot = None
    if args.plot:
        plot = _check_out_path(args.plot, "--plot")
        _no_overlap(_inputs_of(args), {"--plot": plot})
        if plot.suffix.lower() not in MARGIN_PLOT_SUFFIXES:
            raise UsageError(f"--plot {args.plot!r}: the file name must end in "
                             f"{', '.join(MARGIN_PLOT_SUFFIXES)}")
        if plot.is_dir():
            raise UsageError(f"--plot {args.plot!r} is a directory")
    cfg = _load(args)
    m = analyze(cfg, args.controller, args.sensor, args.delay)
    if plot:
        plot_margins(build_loop(cfg, args.controller, args.sensor, args.delay), m, plot)
    if args.json:
        print(json.dumps(m, sort_keys=True))
    else:
        print(format_report(m))
        if plot:
            print(f"wrote {plot}")
    return 0


def _parser_tune(sub) -> None:
    from lfjc.derive import CONTROLLERS

    tu = sub.add_parser("tune", help="tune a controller's gains with IPOPT through the closed loop",
                        description="Every mode checks its result with the margins of the loop as it runs (rig "
                                    "sensing, one sample of delay, the config's rate) on the nominal and "
                                    "--robust N (default 8) sampled plants, prints them, and writes the config "
                                    "only if every target is met (or with --allow-unsafe).")
    tu.__class__ = _TuneParser  # records the arguments as typed (the header of the written config)
    tu.add_argument("--controller", choices=CONTROLLERS, required=True)
    tu.add_argument("--reference", dest="scenario", choices=("square", "sine", "both"), default="both",
                    help="reference(s) of the cost (default both)")
    tu.add_argument("--scenario", dest="scenario_or_reference", metavar="FILE", action="append",
                    help="with --sensor twin: plant scenario TOML for the differentiable twin; with "
                         "--margin-constraints: repeatable, the scenarios the samples run in turn")
    tu.add_argument("--robust", type=int, default=0, metavar="N",
                    help="mean cost over N plants from the +/-20%% box on K_s, m_jc, B_eq, B_eqjc; the margin "
                         "check uses the nominal and these N plants (8 when N is 0)")
    tu.add_argument("--seed", type=_seed, default=0,
                    help="seed of the --robust plants and the margin check's plants (default 0)")
    tu.add_argument("--weight-xc", type=_nonneg_float("--weight-xc"), default=1.0,
                    help="cost weight of ITAE x_c against ITAE x_jc (default 1)")
    tu.add_argument("--bound-factor", type=_positive_float("--bound-factor"), default=10.0,
                    help="every gain bounded to [v0/F, v0*F] (default 10)")
    tu.add_argument("--bound", type=_bound_spec, action="append", metavar="NAME=LO:HI",
                    help="explicit bounds for one gain (repeatable); required to tune a gain whose default is 0")
    tu.add_argument("--rms-limit", type=_positive_float("--rms-limit"), help="V: constrain the RMS voltage")
    tu.add_argument("--max-iter", type=int, default=200, help="IPOPT iteration budget (default 200)")
    tu.add_argument("--duration", type=_duration, help="s (default: config)")
    tu.add_argument("--config", help="TOML config to start from (default configs/lfjc_default.toml)")
    tu.add_argument("--save-config", metavar="FILE", help="tuned TOML config to write")
    tu.add_argument("--out", dest="save_config", metavar="FILE", action=_Deprecated, new="--save-config",
                    help=argparse.SUPPRESS)  # deprecated spelling of --save-config
    tu.add_argument("--allow-unsafe", action="store_true",
                    help="write the config even if the margin check misses a target (a warning line, the "
                         "margins in its header)")
    tu.add_argument("--quiet", action="store_true", help="no progress line per iteration on stderr")
    tu.add_argument("--json", action="store_true", help="print the result as one JSON object")
    tu.add_argument("--verbose", action="store_true", help="show IPOPT's iteration log")
    tu.add_argument("--sensor", dest="path", choices=("ideal", "twin"), default="ideal",
                    help="loop simulated in the cost: ideal sensor (default), or the twin's sensing, "
                         "delay and friction with quantization as noise (nominal plant)")
    tu.add_argument("--path", dest="path", choices=("ideal", "twin"), action=_Deprecated, new="--sensor",
                    help=argparse.SUPPRESS)  # deprecated spelling of --sensor
    tu.add_argument("--plant-scenario", metavar="FILE", action=_Deprecated, new="--scenario FILE",
                    help=argparse.SUPPRESS)  # deprecated spelling of --scenario FILE
    tu.add_argument("--twin", help="with --sensor twin: [twin] overlay TOML (default configs/twin_rig.toml; "
                                   "its mismatch factors are not used), or 'none'")
    tu.add_argument("--margins", action="store_true",
                    help="instead of IPOPT: the largest bandwidth scale meeting the margin targets in the rig "
                         "loop with one sample of delay, on the nominal and --robust N plants (default 8)")
    tu.add_argument("--margin-constraints", action="store_true",
                    help="robust tuner: ITAE over the nominal and --robust N plants (default 8) and the "
                         "--scenario files, with |1+L| >= 0.5 and |2+L| >= 0.5 of the rig loop with one "
                         "sample of delay as constraints, then a margin check and back-off")
    tu.add_argument("--max-wall", type=_positive_float("--max-wall"), metavar="S",
                    help="with --margin-constraints: IPOPT wall-time budget (default 110 s)")
    tu.set_defaults(func=cmd_tune)


def _parser_identify(sub) -> None:
    i = sub.add_parser("identify", help="fit K_s, m_jc, B_eq, B_eqjc (and friction) to a run log")
    i.add_argument("log", help="run log (as for analyze: CSV, CSV with --columns, or .mat); velocities not "
                               "needed. Fitted to the measured positions y_x_c,y_x_jc; a log without "
                               "them (a rig log of QUARC, Simulink or a CSV, its encoder positions "
                               "mapped onto x_c,x_jc) to its x_c,x_jc")
    i.add_argument("--columns", type=_columns_arg, help=COLUMNS_HELP)
    i.add_argument("--config", help="starting config (default configs/lfjc_default.toml)")
    i.add_argument("--save-config", metavar="FILE", help="identified config (complete TOML) to write")
    i.add_argument("--out", dest="save_config", metavar="FILE", action=_Deprecated, new="--save-config",
                   help="deprecated spelling of --save-config")
    i.add_argument("--validate", metavar="LOG", help="a second log (same layout): report the identified "
                                                     "plant's fit on it")
    i.add_argument("--plot", help="figure of the fit (and validation) to write (.png, .pdf or .svg)")
    _add_figure_options(i, directory=False)
    i.add_argument("--friction", choices=("auto", "on", "off"), default="auto",
                   help="also fit the Coulomb forces (auto: when the config's [twin] has friction)")
    i.add_argument("--interval", type=_count("--interval"), default=50,
                   help="samples per multiple-shooting interval (default 50)")
    i.add_argument("--max-iter", type=_count("--max-iter", 100_000), default=100,
                   help="IPOPT iteration budget (default 100)")
    i.add_argument("--verbose", action="store_true", help="show IPOPT's iteration log and, on failure, the report")
    i.set_defaults(func=cmd_identify)


def _parser_margins(sub) -> None:
    from lfjc.derive import CONTROLLERS

    mg = sub.add_parser("margins", help="gain, phase, delay and modulus margins of the sampled loop "
                                        "broken at the plant input; Bode and Nyquist plots")
    mg.add_argument("--controller", choices=CONTROLLERS, required=True)
    mg.add_argument("--sensor", choices=("ideal", "rig"), default="ideal",
                    help="ideal state, or as on the rig (encoders at unity gain, filtered velocities)")
    mg.add_argument("--delay", type=_delay_samples, default=0.0,
                    help="computation delay in samples, fractions allowed (default 0)")
    mg.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    mg.add_argument("--json", action="store_true", help="print the margins as one JSON object")
    mg.add_argument("--plot", help="Bode and Nyquist figure to write (.png, .pdf or .svg)")
    _add_figure_options(mg, directory=False)
    mg.set_defaults(func=cmd_margins)


# Each command of this family and the function that adds its subparser (lfjc.cli.build_parser
# calls them in the order `lfjc --help` lists the commands).
PARSERS = {
    "tune": _parser_tune,
    "identify": _parser_identify,
    "margins": _parser_margins,
}

