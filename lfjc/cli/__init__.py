"""The ``lfjc`` command line.

Every subcommand is a function ``cmd_<name>(args) -> int`` in the module of its family of
commands, which also adds its subparser (its ``PARSERS`` table): :mod:`lfjc.cli.sim` (simulate, analyze,
demo and the studies), :mod:`lfjc.cli.codegen` (init, build, codegen, export),
:mod:`lfjc.cli.hardware` (run, rig, flash, pil) and :mod:`lfjc.cli.tuning` (tune, identify,
margins), :mod:`lfjc.cli.reports` (report, search); what they share is in :mod:`lfjc.cli.common`. :func:`build_parser` registers them
in the order ``lfjc --help`` lists them.
Bad input (arguments, config files, logs) ends with one line ``lfjc: error: ...`` on stderr,
exit code 2, and nothing written."""

from __future__ import annotations

import argparse
import sys

from lfjc.cli import codegen, hardware, reports, sim, tuning
from lfjc.cli.codegen import _owned_tree, _refuse_replacing, cmd_init  # noqa: F401 (the package's names)
from lfjc.cli.common import _DEPRECATED, MAX_DURATION_S, UsageError, _check_duration, _Parser  # noqa: F401


# Every subcommand with the module of its family, in the order `lfjc --help` lists them.
COMMANDS = (("init", codegen), ("simulate", sim), ("analyze", sim), ("build", codegen), ("run", hardware),
            ("rig", hardware), ("demo", sim), ("codegen", codegen), ("export", codegen),
            ("paper-conditions", sim), ("ablation", sim), ("sensitivity", sim), ("tune", tuning),
            ("tuned-compare", sim), ("identify", tuning), ("montecarlo", sim), ("twin-compare", sim),
            ("compare", sim), ("flash", hardware), ("pil", hardware), ("margins", tuning), ("report", reports),
            ("search", reports))


def _version_text() -> str:
    import casadi

    from lfjc import __version__
    return f"lfjc {__version__} (CasADi {casadi.__version__})"


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="lfjc", description="AGDI for the Quanser Linear Flexible Joint Cart")
    ap.add_argument("--version", action="version", version=_version_text(),
                    help="print the lfjc and CasADi versions and exit")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, family in COMMANDS:
        family.PARSERS[name](sub)
    return ap


# The sha256 of the config generated_c/ was generated from. The run and flash commands
# (lfjc.cli.hardware) look it up here, under this package's name.
def _generated_config_sha256() -> str:
    import re

    from lfjc.hardware.harness import GENERATED_DIR
    api = GENERATED_DIR / "lfjc_api.h"
    if not api.exists():
        raise UsageError(f"{api} not found: run 'lfjc codegen' first")
    m = re.search(r'#define\s+LFJC_CONFIG_SHA256\s+"([0-9a-f]+)"', api.read_text())
    return m.group(1) if m else ""


def _project_check(args) -> None:
    """Refuse to run in a project that another user could have written (lfjc.core.trust):
    its CMake files would be configured and its binaries run. ``lfjc init`` writes a new one."""
    from lfjc.core import project
    if project.UNTRUSTED and getattr(args, "func", None) is not cmd_init:
        raise UsageError(f"not using the project found here: {project.UNTRUSTED} (run from a directory of "
                         f"yours, or fix the permissions)")


def main(argv=None) -> int:
    from lfjc.core.config import ConfigError
    from lfjc.core.trust import TrustError
    from lfjc.hardware.harness import HarnessError, Stopped, stop_signals_raise
    from lfjc.io.logs import LogError

    _DEPRECATED.clear()
    try:
        # Every stop signal (SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR2) raises Stopped, so
        # that each temporary file is removed and a running harness is stopped at 0 V
        # first (lfjc.hardware.harness) on every way out; `lfjc run` forwards them instead.
        with stop_signals_raise():
            args = build_parser().parse_args(argv)
            _project_check(args)
            _check_duration(args)
            if getattr(args, "dpi", None) is not None:
                from lfjc.io.plots import figure_settings
                with figure_settings(dpi=args.dpi):
                    rc = args.func(args)
            else:
                rc = args.func(args)
        for line in dict.fromkeys(_DEPRECATED):
            print(line, file=sys.stderr)
        return rc
    except (UsageError, ConfigError, LogError, HarnessError, TrustError) as exc:
        from lfjc.core.errors import one_line
        print(f"lfjc: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Stopped as exc:
        print(f"lfjc: {exc}; {getattr(exc, 'kept', None) or 'nothing written'}", file=sys.stderr)
        return 128 + exc.signum
    except MemoryError:  # an estimate before the work (montecarlo) missed: one line, not a traceback
        print("lfjc: error: out of memory: lower the run's size (--duration, --runs, --jobs)", file=sys.stderr)
        return 1
    except BrokenPipeError:  # stdout closed by the reader (`lfjc ... | head`): end quietly
        import os
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
        return 141
    except KeyboardInterrupt:
        print("lfjc: interrupted", file=sys.stderr)
        return 130


def console_main() -> int:
    """The ``lfjc`` program. It writes figures to files and never shows them, so matplotlib
    uses Agg (no display needed) unless ``MPLBACKEND`` says otherwise; importing
    :mod:`lfjc.io.plots` in a notebook chooses no backend."""
    import os
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        return main()
    except KeyboardInterrupt:  # Ctrl-C before main's handlers are in place (during imports)
        print("lfjc: interrupted", file=sys.stderr)
        return 130
