"""The ``lfjc`` command line.

Every subcommand is a function ``cmd_<name>(args) -> int`` registered in :func:`build_parser`.
Bad input (arguments, config files, logs) ends with one line ``lfjc: error: ...`` on stderr,
exit code 2, and nothing written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys


class UsageError(Exception):
    """Bad input from the user; reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(message)


def _positive_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a positive finite number, got {text!r}")
        return v
    return conv


def _nonneg_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v < 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= 0, got {text!r}")
        return v
    return conv


def _load(args):
    from lfjc.config import load_config
    return load_config(args.config)


def _print_metrics(m: dict, as_json: bool, extra: dict | None = None) -> None:
    if as_json:
        out = dict(m)
        if extra:
            out.update(extra)
        print(json.dumps(out, sort_keys=True))
        return
    u = m["units"]
    print(f"T = {m['T']:.3f} {u['T']}")
    print(f"ITAE x_c  = {m['itae_xc']:.6g} {u['itae']}   ITAE x_jc = {m['itae_xjc']:.6g} {u['itae']}")
    print(f"IAE  x_c  = {m['iae_xc']:.6g} {u['iae']}     IAE  x_jc = {m['iae_xjc']:.6g} {u['iae']}")
    print(f"peak |u|  = {m['peak_u']:.4g} V   RMS u = {m['rms_u']:.4g} V")
    if "overshoot_xc_pct" in m:
        print(f"overshoot x_c = {m['overshoot_xc_pct']:.3g} %  settling x_c = {m['settling_xc_s']:.3g} s   "
              f"overshoot x_jc = {m['overshoot_xjc_pct']:.3g} %  settling x_jc = {m['settling_xjc_s']:.3g} s")


def _check_out_path(path):
    from pathlib import Path
    p = Path(path)
    if not p.parent.exists():
        raise UsageError(f"output directory {str(p.parent)!r} does not exist")
    return p


def cmd_simulate(args) -> int:
    from lfjc.derive import build_controller
    from lfjc.metrics import compute_metrics
    from lfjc.sim import ClosedLoop, write_csv

    cfg = _load(args)
    out = _check_out_path(args.out)
    plot = _check_out_path(args.plot) if args.plot else None
    law = build_controller(args.controller, cfg)
    res = ClosedLoop(cfg, law, args.sensor).run(args.reference, args.duration, args.frequency, args.amplitude)
    m = compute_metrics(res.t, res.ref[:, 0], res.x[:, 0], res.x[:, 1], res.u, args.reference == "square")
    if not all(math.isfinite(v) for v in (m["itae_xc"], m["itae_xjc"], m["peak_u"])):
        print(f"lfjc: error: the {args.controller} simulation produced non-finite values", file=sys.stderr)
        return 1
    write_csv(res, out)
    if plot:
        from lfjc.plots import plot_run
        plot_run(res, plot)
    _print_metrics(m, args.json, {"controller": args.controller, "reference": args.reference,
                                  "sensor": args.sensor})
    return 0


def _controller_list(text):
    from lfjc.derive import CONTROLLERS
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"--controllers must be distinct names from {','.join(CONTROLLERS)}, got {text!r}")
    return tuple(names)


def cmd_codegen(args) -> int:
    from pathlib import Path

    from lfjc.codegen import DEFAULT_OUT, generate
    from lfjc.codegen.tree import diff_tree, write_tree

    cfg = _load(args)
    out = Path(args.out) if args.out else DEFAULT_OUT
    if not out.parent.is_dir():
        raise UsageError(f"output directory {str(out.parent)!r} does not exist")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is not a directory")
    files = generate(cfg, args.controllers)
    if args.check:
        diffs = diff_tree(files, out)
        if diffs:
            print(f"lfjc codegen --check: {out} differs from what would be generated now "
                  f"(run `lfjc codegen` to regenerate):")
            for d in diffs:
                print(f"  {d}")
            return 1
        print(f"lfjc codegen --check: {out} is up to date ({len(files)} files)")
        return 0
    write_tree(files, out)
    print(f"lfjc codegen: wrote {len(files)} files to {out} "
          f"(controllers {','.join(args.controllers)}, config sha256 {cfg.sha256[:12]})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from lfjc.derive import CONTROLLERS
    from lfjc.reference import EXCITATION_KINDS, KINDS
    from lfjc.sim import SENSORS

    ap = _Parser(prog="lfjc", description="AGDI for the Quanser Linear Flexible Joint Cart")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="closed-loop simulation of one controller")
    s.add_argument("--controller", choices=CONTROLLERS, required=True)
    s.add_argument("--reference", choices=KINDS + EXCITATION_KINDS, required=True)
    s.add_argument("--frequency", type=_positive_float("--frequency"), help="Hz (default: config)")
    s.add_argument("--amplitude", type=_nonneg_float("--amplitude"), help="m (default: config)")
    s.add_argument("--duration", type=_positive_float("--duration"), help="s (default: config)")
    s.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    s.add_argument("--sensor", choices=SENSORS, default="ideal")
    s.add_argument("--out", required=True, help="CSV log to write")
    s.add_argument("--plot", help="PNG figure to write")
    s.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    s.set_defaults(func=cmd_simulate)

    g = sub.add_parser("codegen", help="generate the C of the controllers, plant and filter")
    g.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    g.add_argument("--out", help="directory to (re)write (default generated_c/ of the project)")
    g.add_argument("--controllers", type=_controller_list, default=CONTROLLERS,
                   help=f"comma-separated subset of {','.join(CONTROLLERS)} (default all)")
    g.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 naming the files that differ from a fresh generation")
    g.set_defaults(func=cmd_codegen)
    return ap


def main(argv=None) -> int:
    from lfjc.config import ConfigError

    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (UsageError, ConfigError) as exc:
        print(f"lfjc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lfjc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
