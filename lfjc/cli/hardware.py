"""``lfjc run``, ``rig``, ``flash`` and ``pil``: the generated loop in the firmware harness (virtual
cart, Quanser rig, STM32F4 board) and on the emulated Cortex-M4F."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys

from lfjc.cli.common import (UsageError, _check_log_path, _check_out_dir, _check_out_path, _duration, _inputs_of,
                             _limit_count, _load, _no_overlap, _nonneg_float, _positive_float, _print_metrics,
                             _scenario_arg)


def cmd_run(args) -> int:
    from lfjc.cli import _generated_config_sha256
    from lfjc.hardware import harness

    if args.daq == "serial":
        return _run_serial(args)
    if args.port:
        raise UsageError("--port is for --daq serial only")
    if args.board and args.daq != "quanser":
        raise UsageError("--board is for --daq quanser only (the Quanser board to open)")
    cfg = _load(args)
    if cfg.sha256 != _generated_config_sha256():
        raise UsageError(f"generated_c/ was not generated from {cfg.path}: run 'lfjc codegen --config "
                         f"{cfg.path}' and 'lfjc build' first")
    if getattr(args, "scenario", None) is not None:  # the options first, then the file's contents
        if args.daq != "sim":
            raise UsageError("--scenario: only the virtual cart (--daq sim) simulates a scenario")
        if args.sensor is not None:
            raise UsageError("--sensor and --scenario both given: the scenario names its sensor path ([sensor].path)")
    scenario = _scenario_arg(getattr(args, "scenario", None), args, runs=True)
    sensor = args.sensor or "rig"
    if scenario is not None:
        if scenario.sensor == "rig" and not scenario.quantization:
            raise UsageError(f"--scenario {scenario.path}: the virtual cart's rig path always has encoder "
                             f"counts and the DAC step: set [sensor].quantization = true")
        sensor = scenario.sensor
        why = harness.scenario_harness_problem(scenario, cfg)
        if why:
            raise UsageError(why)
    if args.fault:
        if args.daq != "sim":
            raise UsageError("--fault: only the virtual cart (--daq sim) injects faults")
        why = harness.fault_problem(args.fault, int(round(args.duration / cfg.sampling.T_s)), sensor)
        if why:
            raise UsageError(why)
    log = _check_log_path(args.log)
    _no_overlap(_inputs_of(args), {"--log": log, "--log (sidecar)": f"{log}.json"})
    if log.suffix.lower() == ".mat":
        return _run_to_mat(args, log)
    fw = ["--daq", args.daq, "--controller", args.controller, "--reference", args.reference,
          "--duration", repr(args.duration), "--log", str(log), "--sensor", sensor]
    if args.board:
        fw += ["--board", args.board]
    if args.frequency is not None:
        fw += ["--frequency", repr(args.frequency)]
    if args.amplitude is not None:
        fw += ["--amplitude", repr(args.amplitude)]
    if args.fast:
        fw.append("--fast")
    if args.fault:
        fw += ["--fault", args.fault]
    for opt in ("max_consecutive_overruns", "max_overruns"):
        if getattr(args, opt, None) is not None:
            fw += ["--" + opt.replace("_", "-"), str(getattr(args, opt))]
    sha = harness.manifest_sha256()
    if sha:
        fw += ["--manifest-sha256", sha]
    if args.calibration is not None and args.daq != "quanser":
        raise UsageError("--calibration: only with --daq quanser (the virtual cart starts at the centre)")
    import contextlib
    with contextlib.ExitStack() as stack:
        if args.daq == "quanser":
            # The rig: its wiring from [rig] and the carts' centre from `lfjc rig home`.
            from lfjc.hardware import rig
            if args.calibration is None:
                raise UsageError("--daq quanser needs --calibration FILE (write one with 'lfjc rig home')")
            try:
                cal = rig.load_calibration(args.calibration, cfg, args.board)
            except rig.RigError as exc:
                raise UsageError(f"--calibration: {exc}") from None
            fw += ["--rig", str(stack.enter_context(rig.profile_file(cfg, cal, args.board)))]
        return _run_with_files(args, cfg, scenario, fw)


def _run_with_files(args, cfg, scenario, fw) -> int:
    """The harness run with the flat files it reads (scenario, live gains) in a temporary folder."""
    from lfjc.hardware import harness

    gains_text = gains_of = None
    if getattr(args, "gains", None) is not None:
        from lfjc.derive import build_controller
        law, structure = build_controller(args.controller, cfg), harness.structure_sha256(args.controller)

        def gains_of():
            return harness.gains_file_text(args.gains, law, structure, cfg)[0]
        try:
            gains_text = gains_of()
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if scenario is None and gains_text is None:
        return harness.run(fw)
    import tempfile
    with tempfile.TemporaryDirectory(prefix="lfjc_run_") as d:
        from pathlib import Path
        if scenario is not None:
            sc_file = Path(d) / "scenario.txt"
            sc_file.write_text(harness.scenario_file_text(scenario, cfg))
            fw += ["--scenario", str(sc_file)]
        on_reload = None
        if gains_text is not None:
            from lfjc.core.atomic import write_text_atomic
            g_file = Path(d) / "gains.txt"
            g_file.write_text(gains_text)
            fw += ["--gains", str(g_file)]

            def on_reload():  # SIGUSR1: the TOML read again, then the harness re-reads the flat file
                write_text_atomic(g_file, gains_of())
        return harness.run(fw, on_reload=on_reload)


def _run_serial(args) -> int:
    """``lfjc run --daq serial``: a run on the flashed STM32F4 board (lfjc.hardware.board)."""
    from lfjc.cli import _generated_config_sha256
    from lfjc.hardware import board, harness

    for opt, bad in (("--fast", args.fast), ("--fault", args.fault), ("--board", args.board)):
        if bad:
            raise UsageError(f"{opt} is not available with --daq serial (the board runs in real time)")
    if args.sensor not in (None, "rig"):
        raise UsageError("--sensor ideal is not available with --daq serial (the board reads its encoders)")
    if not args.port:
        raise UsageError("--daq serial needs --port DEV (a tty such as /dev/ttyACM0, or unix:PATH)")
    cfg = _load(args)
    if cfg.sha256 != _generated_config_sha256():
        raise UsageError(f"generated_c/ was not generated from {cfg.path}: run 'lfjc codegen --config "
                         f"{cfg.path}' and flash the board again")
    log = _check_log_path(args.log, suffixes=None)
    _no_overlap(_inputs_of(args), {"--log": log, "--log (sidecar)": f"{log}.json"})
    rc = cfg.reference
    freq = rc.frequency if args.frequency is None else args.frequency
    amp = rc.amplitude if args.amplitude is None else args.amplitude
    n = int(round(args.duration / cfg.sampling.T_s))
    names = board.diag_names(args.controller)
    try:
        res = board.run_serial(args.port, args.controller, args.reference, freq, amp, n, config_sha256=cfg.sha256)
    except board.PortError as exc:
        raise UsageError(str(exc)) from None
    except board.BoardError as exc:
        print(f"lfjc: error: {exc}", file=sys.stderr)
        return 4
    code = board.write_run(res, log, args.controller, args.reference, freq, amp, args.duration, cfg.sha256,
                           harness.manifest_sha256(), names)
    e = res.end or {}
    unit = "instructions" if res.hello.io == "emu" else "cycles"
    print(f"lfjc: board ({res.hello.io}): {len(res.rows)} rows, exit {code}; timer interrupts "
          f"{e.get('interrupts', 0)}, missed {e.get('missed', 0)}; worst {unit}: interrupt "
          f"{board.stamps_to(res.hello, e.get('worst_isr', 0))}, entry to output "
          f"{board.stamps_to(res.hello, e.get('worst_output', 0))}, lfjc_{args.controller}_step "
          f"{board.stamps_to(res.hello, e.get('worst_step', 0))}; stack {e.get('stack_used', 0)} of "
          f"{res.hello.stack_size} B; wrote {log} and {log}.json", file=sys.stderr)
    if res.hello.reset_causes:
        print(f"lfjc: board: its last reset: {', '.join(res.hello.reset_causes)}", file=sys.stderr)
    return code


def cmd_flash(args) -> int:
    from lfjc.cli import _generated_config_sha256
    from lfjc.hardware import board, harness

    cfg = _load(args)
    if cfg.sha256 != _generated_config_sha256():
        raise UsageError(f"generated_c/ was not generated from {cfg.path}: run 'lfjc codegen --config "
                         f"{cfg.path}' first")
    why = board.output_stage_problem(cfg, args.variant)
    if why and not args.allow_clipping:
        raise UsageError(f"{why} (--allow-clipping flashes it anyway)")
    if why:
        print(f"lfjc: note: {why}", file=sys.stderr)
    why = board.missing_tools()
    if why:
        raise UsageError(why)
    build = board.build_images()
    elf = build / f"{board.IMAGE}{args.variant}.elf"
    size = harness.image_size(elf)
    print(f"built {elf} (text {size['text']} B, data {size['data']} B, bss {size['bss']} B)")
    cmd = board.openocd_command(elf, args.probe)
    shown = " ".join(f"'{c}'" if " " in c else c for c in cmd)
    if shutil.which("openocd") is None:
        print(f"lfjc: error: openocd not found (apt-get install openocd); the command would be: {shown}",
              file=sys.stderr)
        return 3
    if not board.stlink_present():
        print(f"lfjc: error: no ST-LINK probe attached; connect the board's USB and run: {shown}", file=sys.stderr)
        return 3
    p = subprocess.run(cmd)
    if p.returncode != 0:
        print(f"lfjc: error: openocd failed (exit {p.returncode}): {shown}", file=sys.stderr)
        return 4
    print(f"flashed {elf.name} at 0x{board.FLASH_ADDRESS:08x}")
    return 0


def _run_to_mat(args, log) -> int:
    """``lfjc run --log X.mat``: the harness writes its CSV into a private temporary directory
    beside ``X.mat`` (``mkdtemp``: mode 0700, a random name); the columns are then written to
    ``X.mat`` (atomically) and the sidecar moved beside it. A finished run is never lost: if
    the conversion fails or a stop signal comes during it, the CSV and its sidecar are kept as
    ``X.mat.csv`` and ``X.mat.csv.json`` (when those names are free) and the line says so."""
    import argparse as _ap
    import os
    import shutil
    import tempfile
    from pathlib import Path

    from lfjc.hardware.harness import Stopped
    from lfjc.io.logs import read_log, write_mat
    d = Path(tempfile.mkdtemp(prefix=f".{log.name}.", suffix=".run", dir=log.parent if str(log.parent) else "."))
    tmp = d / "run.csv"
    side = d / "run.csv.json"
    try:
        rc = cmd_run(_ap.Namespace(**{**vars(args), "log": str(tmp)}))
        if tmp.exists():
            try:
                meta = json.loads(side.read_text()) if side.exists() else None
                write_mat(read_log(tmp), log, meta)
                if side.exists():
                    side.replace(log.with_name(log.name + ".json"))
            except BaseException as exc:
                kept = _keep_finished_run(tmp, side, log)
                if isinstance(exc, Stopped) and kept:
                    exc.kept = kept
                elif kept:
                    print(f"lfjc: {kept}", file=sys.stderr)
                raise
        return rc
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _keep_finished_run(tmp, side, log) -> str | None:
    """Move a finished run's CSV (and sidecar) to ``LOG.csv`` (``LOG.csv.json``) without
    replacing anything (a hard link, then the temporary name removed); say where it is."""
    import os
    dest = log.with_name(log.name + ".csv")
    try:
        os.link(tmp, dest)
    except OSError:
        return None
    try:
        if side.exists():
            os.link(side, dest.with_name(dest.name + ".json"))
    except OSError:
        pass
    return f"the finished run is kept as {dest} (its .mat was not written)"


RIG_OUT_NAMES = {"check": "rig_check.json", "home": "rig_calibration.json"}


def cmd_rig(args) -> int:
    """``lfjc rig check`` / ``lfjc rig home`` through the harness binary."""
    from pathlib import Path

    from lfjc.hardware import rig

    cfg = _load(args)
    # --out DIR, as every other command: the report (check) or the calibration (home) is
    # DIR/rig_check.json or DIR/rig_calibration.json. A path ending in .json that is not a
    # directory is still that file itself (the form these commands took first).
    out_dir = None
    if str(args.out).lower().endswith(".json") and not Path(str(args.out)).is_dir():
        out = _check_out_path(args.out, "--out", (".json",))
    else:
        out_dir = _check_out_dir(args.out)
        out = out_dir / RIG_OUT_NAMES[args.rig_command]
        if out.is_dir():
            raise UsageError(f"--out {str(args.out)!r}: {str(out)!r} is a directory, expected a file")
    if args.harness is not None and not Path(args.harness).is_file():
        raise UsageError(f"--harness {args.harness!r}: no such file")
    if args.rig_command == "home" and (args.method == "end-stop") != (args.half_travel is not None):
        raise UsageError("--method end-stop needs --half-travel M (measured from the -x end stop to the "
                         "centre), and --half-travel needs --method end-stop")
    if out_dir is not None:
        out_dir.mkdir(exist_ok=True)
    if args.rig_command == "check":
        extra = (["--pulse-volts", repr(args.pulse_volts)] if args.pulse_volts is not None else []) + \
            (["--gain-tolerance", repr(args.gain_tolerance)] if args.gain_tolerance is not None else [])
        rc, report, err = rig.check(cfg, out, args.board, args.harness, extra)
    else:
        rc, report, err = rig.home(cfg, out, args.board, args.harness, args.half_travel)
    for line in err.strip().splitlines():
        print(line, file=sys.stderr)
    if rc == 0:
        print(f"rig {args.rig_command}: passed; wrote {out}")
    elif report is not None and args.rig_command == "check":
        bad = [c["name"] for c in report.get("checks", []) if not c.get("ok")]
        print(f"lfjc: error: rig check failed ({', '.join(bad)}); report in {out}; 0 V written", file=sys.stderr)
    return rc


def cmd_pil(args) -> int:
    from lfjc.studies import pil
    from lfjc.sim.metrics import compute_metrics

    cfg = _load(args)
    log = _check_log_path(args.log)
    _no_overlap(_inputs_of(args), {"--log": log, "--log (sidecar)": f"{log}.json"})
    why = pil.missing_tools()
    if why:
        raise UsageError(why)
    res = pil.run_pil(cfg, args.controller, args.reference, args.duration, args.precision,
                      frequency=args.frequency, amplitude=args.amplitude, timeout=args.timeout)
    s = res.sim
    m = compute_metrics(s.t, s.ref[:, 0], s.x[:, 0], s.x[:, 1], s.u, args.reference == "square")
    if not all(math.isfinite(v) for v in (m["itae_xc"], m["itae_xjc"], m["peak_u"])):
        print(f"lfjc: error: the {args.controller} PIL run produced non-finite values", file=sys.stderr)
        return 1
    from lfjc.io.logs import write_result
    write_result(pil.csv_result(res), log)
    n = res.step_instructions
    mcu = {"mcu_step_instructions_mean": float(n.mean()), "mcu_step_instructions_max": int(n.max()),
           "mcu_stack_bytes": res.stack_used}
    _print_metrics(m, args.json, {"controller": args.controller, "reference": args.reference,
                                  "sensor": "ideal", "precision": args.precision, **mcu})
    if not args.json:
        print(f"MCU ({pil.MACHINE}, {args.precision}): lfjc_{args.controller}_step {n.mean():.0f} instructions "
              f"mean, {n.max()} max; stack {res.stack_used} bytes")
    return 0


def _parser_run(sub) -> None:
    from lfjc.derive import CONTROLLERS
    from lfjc.sim.simulate import SENSORS

    r = sub.add_parser("run", help="run the generated loop in the firmware harness")
    r.add_argument("--daq", choices=("sim", "quanser", "serial"), required=True)
    r.add_argument("--port", help="with --daq serial: the board's tty (e.g. /dev/ttyACM0) or unix:PATH")
    r.add_argument("--board", choices=("q2_usb", "q8_usb", "qpid_e"), help="Quanser board (with --daq quanser)")
    r.add_argument("--controller", choices=CONTROLLERS, required=True)
    r.add_argument("--reference", choices=("square", "sine"), required=True)
    r.add_argument("--frequency", type=_positive_float("--frequency"), help="Hz (default: config)")
    r.add_argument("--amplitude", type=_nonneg_float("--amplitude"), help="m (default: config)")
    r.add_argument("--duration", type=_duration, required=True, help="s")
    r.add_argument("--log", required=True, help="run log to write: .csv, or .mat (sidecar LOG.json beside it)")
    r.add_argument("--fast", action="store_true", help="unpaced (simulation only)")
    r.add_argument("--sensor", choices=SENSORS, default=None,
                   help="virtual cart only: ideal state or as on the rig (default rig)")
    r.add_argument("--gains", help="TOML of the controller's gain names -> values, run through the "
                                   "runtime-gain entry points (no rebuild; the rest keep the config's); "
                                   "SIGUSR1 to lfjc reloads the file between samples")
    r.add_argument("--max-consecutive-overruns", type=_limit_count("--max-consecutive-overruns"),
                   help="stop at 0 V after N overruns in a row (default 10; 0: no limit)")
    r.add_argument("--max-overruns", type=_limit_count("--max-overruns"),
                   help="stop at 0 V after M overruns in all (default 1000; 0: no limit)")
    r.add_argument("--scenario", help="virtual cart only: plant scenario TOML (configs/scenarios/; delay, "
                                      "mismatch, friction, disturbances, noise)")
    r.add_argument("--fault", help="virtual cart only: KIND@STEP fault injection")
    r.add_argument("--config", help="the config generated_c/ was generated from (checked)")
    r.add_argument("--calibration", help="with --daq quanser (required): the file 'lfjc rig home' wrote")
    r.set_defaults(func=cmd_run)


def _parser_rig(sub) -> None:
    rg = sub.add_parser("rig", help="bring-up on the rig: check wiring, signs, scales, watchdog; home the carts")
    rgs = rg.add_subparsers(dest="rig_command", required=True)
    for name, what in (("check", "a small voltage pulse: signs, scales, joint cart, watchdog; JSON report"),
                       ("home", "carts held at the centre: their counts become the calibration")):
        q = rgs.add_parser(name, help=what)
        q.add_argument("--config", help="TOML config (default configs/lfjc_default.toml): its [rig] section")
        q.add_argument("--board", choices=("q2_usb", "q8_usb", "qpid_e"), help="override [rig].board")
        q.add_argument("--out", required=True,
                       help=f"directory to write {RIG_OUT_NAMES[name]} in (created if missing); a path ending "
                            f"in .json names the file itself")
        q.add_argument("--harness", help="harness binary (default: build/fw/lfjc_fw)")
        if name == "check":
            q.add_argument("--pulse-volts", type=_positive_float("--pulse-volts"),
                           help="V of the test pulse (default 1, at most 2); a second pulse of twice it "
                                "measures the amplifier gain with friction left out")
            q.add_argument("--gain-tolerance", type=_positive_float("--gain-tolerance"),
                           help="largest |measured / configured amplifier gain - 1| passed (default 0.2, "
                                "0.05 to 0.9)")
        else:
            q.add_argument("--method", choices=("centre", "end-stop"), default="centre",
                           help="carts held at the centre (default), or the cart driven slowly to the -x end stop")
            q.add_argument("--half-travel", type=_positive_float("--half-travel"),
                           help="m from the -x end stop to the centre, measured (with --method end-stop)")
        q.set_defaults(func=cmd_rig)


def _parser_flash(sub) -> None:
    fl = sub.add_parser("flash", help="build the STM32F4 image and flash it with OpenOCD")
    fl.add_argument("--board", choices=("stm32f4",), required=True, help="NUCLEO-F446RE (STM32F446RE)")
    fl.add_argument("--probe", choices=("stlink",), default="stlink", help="debug probe (default: the on-board ST-LINK)")
    fl.add_argument("--variant", choices=("", "_pwm", "_gains"), default="",
                    help="image: DAC output (default), _pwm (H-bridge), _gains (runtime gains)")
    fl.add_argument("--config", help="TOML config generated_c/ was generated from (default configs/lfjc_default.toml)")
    fl.add_argument("--allow-clipping", action="store_true",
                    help="flash although [limits].voltage_limit exceeds what the output stage reaches ([stm32]): "
                         "the board then clamps the law's command lower than the law assumes")
    fl.set_defaults(func=cmd_flash)


def _parser_pil(sub) -> None:
    from lfjc.derive import CONTROLLERS

    pl = sub.add_parser("pil", help="processor in the loop: the controller on an emulated Cortex-M4F (QEMU), "
                                    "the plant on the host")
    pl.add_argument("--controller", choices=CONTROLLERS, required=True)
    pl.add_argument("--reference", choices=("square", "sine"), required=True)
    pl.add_argument("--frequency", type=_positive_float("--frequency"), help="Hz (default: config)")
    pl.add_argument("--amplitude", type=_nonneg_float("--amplitude"), help="m (default: config)")
    pl.add_argument("--duration", type=_duration, required=True, help="s")
    pl.add_argument("--precision", choices=("double", "single"), default="double",
                    help="generated_c/ (double) or generated_c/single/ (float) on the MCU")
    pl.add_argument("--log", required=True, help="run log to write, .csv or .mat (columns of simulate, then "
                                                 "mcu_step_instructions)")
    pl.add_argument("--timeout", type=_positive_float("--timeout"), default=30.0,
                    help="s, longest wait for the emulated MCU before QEMU is killed (default 30)")
    pl.add_argument("--config", help="the config generated_c/ was generated from (checked)")
    pl.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    pl.set_defaults(func=cmd_pil)


# Each command of this family and the function that adds its subparser (lfjc.cli.build_parser
# calls them in the order `lfjc --help` lists the commands).
PARSERS = {
    "run": _parser_run,
    "rig": _parser_rig,
    "flash": _parser_flash,
    "pil": _parser_pil,
}

