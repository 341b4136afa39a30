"""What the families of commands share: the one-line usage error and its parser, the types of
the options, the figure options, and the checks of the paths a command reads and writes (all
before any work starts)."""

from __future__ import annotations

import argparse
import json
import math


class UsageError(Exception):
    """Bad input from the user; reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(message)


_DECIMAL = None


def _strict_float(text) -> float:
    """``float(text)`` for a plain ASCII decimal only (``float`` also takes ``1_000``, spaces
    and non-ASCII digits); ``inf``/``nan`` are read so that the caller's range check names them."""
    import re
    global _DECIMAL
    if _DECIMAL is None:
        _DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:inf|nan)\Z")
    if not _DECIMAL.fullmatch(text):
        raise ValueError(text)
    return float(text)


def _positive_float(name):
    def conv(text):
        try:
            v = _strict_float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a positive finite number, got {text!r}")
        return v
    return conv


from lfjc.core.config import MAX_DURATION_S  # noqa: E402  (one hour; the config module holds the budgets)


def _limit_count(name):
    """A whole number >= 0 (the harness's overrun limits, where 0 is no limit; the searches'
    refinement counts)."""
    def conv(text):
        if not (text.isascii() and text.isdigit()) or len(text) > 12:
            raise argparse.ArgumentTypeError(f"{name} must be a whole number >= 0, got {text!r}")
        return int(text)
    return conv


MAX_SEED = 2**64 - 1  # numpy's generators take any integer >= 0; 64 bits is plenty


def _seed(text):
    """A random seed: a whole number from 0 to ``MAX_SEED`` (numpy refuses negative seeds)."""
    if not (text.isascii() and text.isdigit()) or len(text) > 20 or int(text) > MAX_SEED:
        raise argparse.ArgumentTypeError(f"--seed must be a whole number from 0 to 2**64 - 1, got {text!r}")
    return int(text)


def _duration(text):
    v = _positive_float("--duration")(text)
    if v > MAX_DURATION_S:
        raise argparse.ArgumentTypeError(f"--duration must be at most {MAX_DURATION_S:g} s, got {text!r}")
    return v


def _check_duration(args) -> None:
    """``--duration``, ``--frequency``, ``--amplitude`` within the config's bounds and run
    budgets (at least two samples, at most the memory and time budget), before any work."""
    given = {k: getattr(args, k, None) for k in ("duration", "frequency", "amplitude")}
    if all(v is None for v in given.values()):
        return
    from lfjc.core.config import check_run, load_config
    cfg = load_config(getattr(args, "config", None))
    T_s = cfg.sampling.T_s
    d = given["duration"]
    if d is not None and round(d / T_s) < 2:
        raise UsageError(f"--duration {d:g} s is shorter than two samples of {T_s:g} s")
    check_run(cfg, **given)


def _nonneg_float(name):
    def conv(text):
        try:
            v = _strict_float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v < 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= 0, got {text!r}")
        return v
    return conv


def _load(args):
    from lfjc.core.config import load_config
    return load_config(args.config)


def _print_metrics(m: dict, as_json: bool, extra: dict | None = None) -> None:
    from lfjc.sim.metrics import json_ready, nonfinite_metric
    bad = nonfinite_metric(m)
    if bad:
        raise UsageError(f"metric {bad} is not finite (the run's values are too large to integrate)")
    if as_json:
        out = json_ready(m)
        if extra:
            out.update(extra)
        print(json.dumps(out, sort_keys=True, allow_nan=False))
        return
    u = m["units"]
    print(f"T = {m['T']:.3f} {u['T']}")
    print(f"ITAE x_c  = {m['itae_xc']:.6g} {u['itae']}   ITAE x_jc = {m['itae_xjc']:.6g} {u['itae']}")
    print(f"IAE  x_c  = {m['iae_xc']:.6g} {u['iae']}     IAE  x_jc = {m['iae_xjc']:.6g} {u['iae']}")
    print(f"peak |u|  = {m['peak_u']:.4g} V   RMS u = {m['rms_u']:.4g} V")
    if "overshoot_xc_pct" in m:
        print(f"overshoot x_c = {m['overshoot_xc_pct']:.3g} %  settling x_c = {m['settling_xc_s']:.3g} s   "
              f"overshoot x_jc = {m['overshoot_xjc_pct']:.3g} %  settling x_jc = {m['settling_xjc_s']:.3g} s")


# --- CLI conventions (README, "Command-line conventions") ---------------------------------
# --log FILE: a run log (written by simulate/run/pil; .csv or .mat by its suffix);
# --out DIR: always a directory; --save-config FILE: a TOML config written (tune, identify);
# --plot FILE: one figure (.png/.pdf/.svg by its suffix); --format/--dpi: figures;
# --sensor: the sensing path (ideal, rig, twin); --reference: the reference signal;
# --scenario FILE: a plant scenario TOML. Old spellings work for one release, with one line
# on stderr (printed when the command has run, so an error stays one line).

_DEPRECATED: list = []


class _Deprecated(argparse.Action):
    """An old option spelling: stores into the new option's ``dest`` and notes the change."""

    def __init__(self, option_strings, dest, new=None, **kw):
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        _DEPRECATED.append(f"lfjc: {option_string} is deprecated, use {self.new} (the old spelling "
                           f"is removed in the next release)")
        setattr(namespace, self.dest, values)


def _required(args, dest, option) -> None:
    if getattr(args, dest, None) is None:
        raise UsageError(f"the following arguments are required: {option}")


def _dpi(text):
    try:
        if not (text.isascii() and text.isdigit()):
            raise ValueError(text)
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--dpi must be an integer, got {text!r}") from None
    if not 50 <= v <= 1200:
        raise argparse.ArgumentTypeError(f"--dpi must be in [50, 1200], got {text!r}")
    return v


def _figsize(text):
    try:
        w, h = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--figsize must be W,H in inches, got {text!r}") from None
    if not (0.5 <= w <= 50 and 0.5 <= h <= 50):
        raise argparse.ArgumentTypeError(f"--figsize: each of W,H must be in [0.5, 50] in, got {text!r}")
    return (w, h)


class _FigureSettings(argparse.Action):
    """``--figsize`` / ``--style``: stored, and the command then runs within
    :func:`lfjc.io.plots.figure_settings` of both (``--dpi`` is applied by
    :func:`lfjc.cli.main`). The subcommand's ``func`` is already in the namespace when its
    options are parsed."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        func = getattr(namespace, "func", None)
        if func is not None and not getattr(func, "_figure_settings", False):
            def run(args, _func=func):
                from lfjc.io.plots import figure_settings
                with figure_settings(figsize=getattr(args, "figsize", None), style=getattr(args, "style", None)):
                    return _func(args)
            run._figure_settings = True
            namespace.func = run


def _add_figure_options(p, directory: bool, dpi_default=None) -> None:
    """``--dpi``, ``--figsize``, ``--style`` (and ``--format`` for a command that writes figures
    into a directory)."""
    if directory:
        p.add_argument("--format", choices=("png", "pdf", "svg"), default="png",
                       help="figure format (default png)")
    p.add_argument("--dpi", type=_dpi, default=dpi_default, help="figure resolution of PNG files (default 150)")
    p.add_argument("--figsize", type=_figsize, action=_FigureSettings, metavar="W,H",
                   help="figure size in inches (default: each figure's size in the style)")
    p.add_argument("--style", choices=("screen", "paper"), action=_FigureSettings,
                   help="screen (default), or paper: 3.5 in wide (7 in for multi-column figures), "
                        "fonts sized for print")


def _columns_arg(text):
    from lfjc.io.logs import LogError, parse_columns
    try:
        return parse_columns(text)
    except LogError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--columns: ")) from None


COLUMNS_HELP = ("map a log's columns or .mat signals onto t,r,x_c,x_jc,u (or the measured "
                "y_x_c,y_x_jc; velocities v_c,v_jc,y_v_c,y_v_jc are not needed): NAME=SOURCE[*FACTOR],... "
                "(SOURCE a CSV column, .mat variable or signal label, or VAR:K for row K of a QUARC "
                "matrix / column K of a Simulink structure's values, of a Simulink or Scope array; "
                "FACTOR scales to SI, e.g. x_c=pos_mm*0.001)")


# --- output paths: all checked before any work starts ------------------------------------

CSV = (".csv",)
LOG = (".csv", ".mat")  # run logs written: CSV, or MATLAB v5 .mat by the suffix
TOML = (".toml",)
FIGURE = (".png", ".pdf", ".svg")  # formats matplotlib writes


def _probe_writable(d, option, path) -> None:
    """Create and remove a temporary file in directory ``d``: the only test of writability
    that also holds for root, read-only mounts and /proc."""
    import os
    import tempfile
    try:
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".lfjc-probe-")
    except OSError as exc:
        raise UsageError(f"{option} {str(path)!r}: cannot write in {str(d)!r}: {_os_why(exc)}") from None
    os.close(fd)
    os.unlink(tmp)


def _examine(p, option, text) -> None:
    """Refuse a path that cannot be examined: a symbolic link loop, a dangling link, a name
    too long (what ``Path.exists`` would report as a traceback or silently as missing)."""
    import os
    try:
        os.stat(p)
    except FileNotFoundError:
        if os.path.islink(p):
            raise UsageError(f"{option} {text!r}: a dangling symbolic link (to {os.readlink(p)!r})") from None
    except OSError as exc:
        raise UsageError(f"{option} {text!r}: {_os_why(exc)}") from None


def _os_why(exc: OSError) -> str:
    """The reason of an OSError as the rest of the messages write it ("not a directory")."""
    why = exc.strerror or str(exc)
    return why[:1].lower() + why[1:]


def _check_out_path(path, option="--out", suffixes=None):
    """An output file: not empty, the right suffix, not a directory or other non-file, in an
    existing writable directory. Nothing is created."""
    from pathlib import Path
    text = str(path)
    if not text.strip():
        raise UsageError(f"{option}: empty path")
    p = Path(text)
    _examine(p, option, text)
    if text.endswith(("/", "\\")) or p.name in ("", ".", ".."):
        raise UsageError(f"{option} {text!r}: a directory, expected a file name")
    if p.is_dir():
        raise UsageError(f"{option} {text!r}: is a directory, expected a file")
    if suffixes and p.suffix.lower() not in suffixes:
        raise UsageError(f"{option} {text!r}: expected a {' or '.join(suffixes)} file")
    if p.exists() and not p.is_file():
        raise UsageError(f"{option} {text!r}: exists and is not a regular file")
    if not p.parent.exists():
        raise UsageError(f"output directory {str(p.parent)!r} does not exist")
    if not p.parent.is_dir():
        raise UsageError(f"{option} {text!r}: {str(p.parent)!r} is not a directory")
    _probe_writable(p.parent, option, text)
    return p


# --- plant scenarios (lfjc.sim.scenario) ------------------------------------------------------

POSITION_LIMIT_EXIT = 10  # the harness's exit code for its position_limit stop


def _scenario_arg(path, args=None, runs=False):
    """The scenario of a ``--scenario`` / ``--plant-scenario`` option (None if not given);
    with ``args``, checked against their config (lfjc.sim.scenario.check_scenario), and with
    ``runs`` its disturbances against the run's ``--duration`` (else the config's)."""
    if path is None:
        return None
    from lfjc.sim.scenario import check_scenario, load_scenario
    scenario = load_scenario(path)
    if args is not None:
        cfg = _load(args)
        duration = (getattr(args, "duration", None) or cfg.reference.duration) if runs else None
        check_scenario(scenario, cfg, duration)
    return scenario


def _check_out_dir(path, option="--out", parents=False):
    """An output directory: an existing writable directory, or one that can be created
    (its parent, or with ``parents`` its nearest existing ancestor, a writable directory).
    Nothing is created."""
    from pathlib import Path
    text = str(path)
    if not text.strip():
        raise UsageError(f"{option}: empty path")
    p = Path(text)
    _examine(p, option, text)
    if p.exists():
        if not p.is_dir():
            raise UsageError(f"{option} {text!r} exists and is not a directory")
        _probe_writable(p, option, text)
        return p
    base = p.parent
    if parents:
        while not base.exists() and base != base.parent:
            base = base.parent
    if not base.exists():
        raise UsageError(f"output directory {str(p.parent)!r} does not exist")
    if not base.is_dir():
        raise UsageError(f"{option} {text!r}: {str(base)!r} is not a directory")
    _probe_writable(base, option, text)
    return p


def _check_log_path(path, option="--log", suffixes=LOG):
    """A run log to write and its sidecar ``LOG.json``: both checked before any work."""
    log = _check_out_path(path, option, suffixes)
    _check_out_path(log.with_name(log.name + ".json"), f"{option} (sidecar)")
    return log


def _same_file(a, b) -> bool:
    import os
    try:
        return os.path.samefile(a, b)
    except OSError:
        from pathlib import Path
        return Path(a).absolute().resolve() == Path(b).absolute().resolve()


def _no_overlap(inputs: dict, outputs: dict) -> None:
    """No output is also an input, and no two outputs are one file: ``{option: path}`` each
    (``None`` paths skipped). An output that names an input would replace what is being read."""
    ins = [(o, p) for o, p in inputs.items() if p is not None]
    outs = [(o, p) for o, p in outputs.items() if p is not None]
    for i, (oo, po) in enumerate(outs):
        for oi, pi in ins:
            if _same_file(po, pi):
                raise UsageError(f"{oo} {str(po)!r} is also the input {oi}: write the output elsewhere")
        for oo2, po2 in outs[i + 1:]:
            if _same_file(po, po2):
                raise UsageError(f"{oo} and {oo2} name the same file {str(po)!r}")


# Options that name files a command reads (an output must not be one of them).
_INPUT_OPTIONS = (("config", "--config"), ("scenario", "--scenario"), ("plant_scenario", "--plant-scenario"),
                  ("gains", "--gains"), ("calibration", "--calibration"), ("twin", "--twin"),
                  ("overlay", "--overlay"), ("validate", "--validate"), ("harness", "--harness"))


def _inputs_of(args, **more) -> dict:
    """``{option: path}`` of the input files ``args`` name (and ``more``, e.g. a positional log)."""
    out = {}
    if hasattr(args, "config") and args.config is None:  # the config read when none is given
        from lfjc.core.config import DEFAULT_CONFIG
        out["--config (the default)"] = str(DEFAULT_CONFIG)
    for dest, opt in _INPUT_OPTIONS:
        v = getattr(args, dest, None)
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                out[f"{opt}#{i + 1}"] = x
        elif isinstance(v, str) and v != "none":
            out[opt] = v
    sc = getattr(args, "scenario_or_reference", None)
    for i, x in enumerate(sc or []):
        if x not in ("square", "sine", "both"):
            out[f"--scenario#{i + 1}"] = x
    out.update(more)
    return out


def _check_in_file(path, option):
    """An input file given by path: it must be a regular file (a FIFO would block)."""
    from lfjc.io.logs import open_regular
    open_regular(path, option.lstrip("-"), error=UsageError).close()


def _controller_list(text):
    from lfjc.derive import CONTROLLERS
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"--controllers must be distinct names from {','.join(CONTROLLERS)}, got {text!r}")
    return tuple(names)


def _count(name, most=None):
    def conv(text):
        try:
            if not (text.isascii() and text.lstrip("+-").isdigit()):
                raise ValueError(text)
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {text!r}")
        if most is not None and v > most:
            raise argparse.ArgumentTypeError(f"{name} must be at most {most}, got {text!r}")
        return v
    return conv
