"""The reports and searches behind figures in the docs: ``lfjc report pil|board`` (the PIL and
STM32F4 tables) and ``lfjc search alive|agdi`` (the random search for an alive adaptive term,
the two-stage AGDI gain search)."""

from __future__ import annotations

import json
import sys

from lfjc.cli.common import UsageError, _check_out_path, _count, _limit_count, _load, _positive_float, _seed


def cmd_report(args) -> int:
    if args.report_command == "pil":
        from lfjc.studies.pil import PilError, report
        cfg = _load(args)
        try:
            text = report(cfg, args.duration, args.build, args.generated)
        except PilError as exc:
            print(f"lfjc report pil: error: {exc}", file=sys.stderr)
            return 1
    else:
        from lfjc.hardware.board import BoardError
        from lfjc.hardware.emulation import report
        try:
            text = report(args.duration)
        except BoardError as exc:
            print(f"lfjc report board: error: {exc}", file=sys.stderr)
            return 1
    print(text)
    return 0


def _box_overrides(items) -> dict:
    from lfjc.studies.alive_search import SEARCH_BOX
    over = {}
    for item in items:
        key, _, rng = item.partition("=")
        lo, _, hi = rng.partition(":")
        try:
            over[key] = (float(lo), float(hi))
        except ValueError:
            raise UsageError(f"--box {item}: expected KEY=LO:HI") from None
        if not 0 < over[key][0] <= over[key][1] or not any(key in b for b in SEARCH_BOX.values()):
            raise UsageError(f"--box {item}: not a key of the search box, or not 0 < LO <= HI")
    return over


def cmd_search(args) -> int:
    cfg = _load(args)
    if args.search_command == "alive":
        from pathlib import Path

        from lfjc.core.atomic import write_text_atomic
        from lfjc.studies.ablation_report import json_default
        from lfjc.studies.alive_search import alive_search
        out = _check_out_path(args.out, suffixes=(".json",))
        over = _box_overrides(args.box)

        def progress(law, k, p):
            al = p["alive"]["i"]
            print(f"{law} {k:3d} worst {p['worst_ratio']:.4g} inner rise {al['rise']:.4g} back {al['return_s']} "
                  f"C_rise {al['C_rise']:.4g}", flush=True)
        res = alive_search(cfg, args.samples, args.seed, args.keep, args.refine, progress, over)
        write_text_atomic(Path(out), json.dumps(res, indent=2, default=json_default) + "\n")
        return 0
    from lfjc.studies.agdi_tuning import gains_toml, tune
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--set {item}: expected KEY=VALUE")
        cfg = cfg.replace("two_loop", **{key: value})
    gdi, agdi, summary = tune(cfg, args.samples1, args.samples2, args.refine1, args.refine2)
    print(gains_toml(gdi, agdi), end="")
    print(summary)
    return 0


def _parser_report(sub) -> None:
    rp = sub.add_parser("report", help="the PIL or STM32F4 table of the docs: sizes, instruction counts, checks")
    rps = rp.add_subparsers(dest="report_command", required=True)
    p = rps.add_parser("pil", help="PIL images: sizes, worst step instructions, the runs' checks")
    p.add_argument("--duration", type=_positive_float("--duration"), default=10.0, help="s per run (default 10)")
    p.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    p.add_argument("--generated", help="generated tree (default generated_c/)")
    p.add_argument("--build", help="image directory (default build/mcu/)")
    b = rps.add_parser("board", help="STM32F4 images: sizes, an emulated AGDI run's interrupt timing and ITAE")
    b.add_argument("--duration", type=_positive_float("--duration"), default=10.0, help="s per run (default 10)")
    for q in (p, b):
        q.set_defaults(func=cmd_report)


def _parser_search(sub) -> None:
    se = sub.add_parser("search", help="random searches behind the shipped AGDI gains (docs/protocol.md)")
    ses = se.add_subparsers(dest="search_command", required=True)
    a = ses.add_parser("alive", help="random search of [agdi] gains with an alive adaptive term")
    a.add_argument("--config")
    a.add_argument("--samples", type=_count("--samples"), default=60)
    a.add_argument("--seed", type=_seed, default=0)
    a.add_argument("--keep", type=_count("--keep"), default=4)
    a.add_argument("--refine", type=_limit_count("--refine"), default=0)
    a.add_argument("--box", action="append", default=[], metavar="KEY=LO:HI",
                   help="replace one range of the search box (both laws)")
    a.add_argument("--out", required=True, help="JSON file to write")
    g = ses.add_parser("agdi", help="the two-stage GDI/AGDI gain search; prints the [two_loop] and [agdi] sections")
    g.add_argument("--config")
    for name, default in (("--samples1", 600), ("--samples2", 300)):
        g.add_argument(name, type=_count(name), default=default)
    for name, default in (("--refine1", 400), ("--refine2", 200)):
        g.add_argument(name, type=_limit_count(name), default=default)
    g.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="structural [two_loop] choice to tune under, e.g. cart_row_reference=raw")
    for q in (a, g):
        q.set_defaults(func=cmd_search)


# Each command of this family and the function that adds its subparser (lfjc.cli.build_parser
# calls them in the order `lfjc --help` lists the commands).
PARSERS = {"report": _parser_report, "search": _parser_search}
