"""The ``lfjc`` command line.

Every subcommand is a function ``cmd_<name>(args) -> int`` registered in :func:`build_parser`.
Bad input (arguments, config files, logs) ends with one line ``lfjc: error: ...`` on stderr,
exit code 2, and nothing written.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys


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
    """A count >= 0 (0: no limit), for the harness's overrun limits."""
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
    :func:`lfjc.io.plots.figure_settings` of both (``--dpi`` is applied by :func:`main`). The
    subcommand's ``func`` is already in the namespace when its options are parsed."""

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


def _controller_list(text):
    from lfjc.derive import CONTROLLERS
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"--controllers must be distinct names from {','.join(CONTROLLERS)}, got {text!r}")
    return tuple(names)


def _manifest_casadi_version(tree_dir):
    """The CasADi version recorded in a generated tree's manifest (None if there is none)."""
    try:
        return json.loads((tree_dir / "manifest.json").read_text())["casadi_version"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _owned_tree(out, kind: str, config=None) -> list[str]:
    """Check ``--out DIR`` of ``lfjc codegen`` (``kind`` "codegen") or ``lfjc export``
    ("export") before anything is generated; return the entries of DIR that the command did
    not write, to be carried over unchanged.

    DIR may be missing, empty, or a tree the command wrote before, recognised by its record
    (``manifest.json`` of ``lfjc codegen``, ``index.json`` of ``lfjc export``), which lists the
    files it owns: only those are replaced. Anything else is refused, as are a DIR that holds
    the working directory or the ``--config`` file, and a new file that would replace one the
    command did not write."""
    import os
    from pathlib import Path

    from lfjc.codegen.tree import foreign_entries
    d = Path(out)
    text = str(out)
    _examine(d, "--out", text)
    if not d.exists():
        return []
    if not d.is_dir():
        raise UsageError(f"--out {text!r} exists and is not a directory")
    here = Path.cwd().resolve()
    full = d.resolve()
    if here == full or full in here.parents:
        raise UsageError(f"--out {text!r}: the working directory is inside it, and the tree is replaced as a "
                         f"whole: run from outside it")
    if config is not None and full in Path(config).resolve().parents:
        raise UsageError(f"--out {text!r}: the --config file {str(config)!r} is inside it: keep the config elsewhere")
    if not any(d.iterdir()):
        return []
    record = "manifest.json" if kind == "codegen" else "index.json"
    try:
        meta = json.loads((d / record).read_text(encoding="utf-8"))
        if kind == "codegen":
            if meta.get("generator") != "lfjc codegen":
                raise ValueError
            owned = set(meta["files"])
        else:
            owned = {f["file"] for f in meta["functions"]} | set(meta.get("files", []))
        if not all(isinstance(f, str) for f in owned):
            raise ValueError
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        raise UsageError(f"--out {text!r} is not empty and is not a tree 'lfjc {kind}' wrote (no valid {record}): "
                         f"give a new or empty directory") from None
    owned.add(record)
    # Directories that hold owned files are the command's too (single/ of generated_c).
    owned |= {str(Path(f).parent.as_posix()) for f in owned if "/" in f}
    return foreign_entries(d, owned)


def _refuse_replacing(files, keep, out) -> None:
    """A file about to be written must not be one of the entries the command does not own."""
    clash = sorted(set(files) & set(keep))
    if clash:
        raise UsageError(f"--out {str(out)!r}: {clash[0]} would be replaced, and it was not written by lfjc "
                         f"(not in the tree's record): move it away first")


def cmd_codegen(args) -> int:
    from pathlib import Path

    import casadi as ca

    from lfjc.codegen import DEFAULT_OUT, generate
    from lfjc.codegen.tree import diff_tree, write_tree

    cfg = _load(args)
    out = Path(args.out) if args.out is not None else DEFAULT_OUT
    if out is None:
        raise UsageError("no lfjc project here (lfjc.toml, or configs/ and generated_c/, in this directory "
                         "or a parent): pass --out DIR, or run 'lfjc init DIR' and codegen there")
    _not_into_package(out)
    keep = []
    if not args.check:
        keep = _owned_tree(out, "codegen", args.config)
        out = _check_out_dir(out)
    else:
        _examine(out, "--out", str(out))
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {str(out)!r} is not a directory")
    files = generate(cfg, args.controllers)
    if args.check:
        on_disk = _manifest_casadi_version(out)
        if on_disk is not None and on_disk != ca.__version__:
            print(f"lfjc codegen --check: {out} was generated by CasADi {on_disk}, this is CasADi "
                  f"{ca.__version__}; a byte comparison needs the same version: install "
                  f"casadi=={on_disk} (constraints.txt) or regenerate with `lfjc codegen`")
            return 1
        diffs = diff_tree(files, out)
        if diffs:
            print(f"lfjc codegen --check: {out} differs from what would be generated now "
                  f"(run `lfjc codegen` to regenerate):")
            for d in diffs:
                print(f"  {d}")
            return 1
        print(f"lfjc codegen --check: {out} is up to date ({len(files)} files)")
        return 0
    _refuse_replacing(files, keep, out)
    write_tree(files, out, keep=keep)
    print(f"lfjc codegen: wrote {len(files)} files to {out} "
          f"(controllers {','.join(args.controllers)}, config sha256 {cfg.sha256[:12]})"
          + (f"; kept {len(keep)} entries it did not write" if keep else ""))
    return 0


def cmd_export(args) -> int:
    from pathlib import Path

    from lfjc.codegen.export import export_tree
    from lfjc.codegen.tree import write_tree

    cfg = _load(args)
    out = Path(args.out)
    _not_into_package(out)
    keep = _owned_tree(out, "export", args.config)
    _check_out_dir(out)
    from lfjc.codegen.fmu import FmuBuildError, platform_dir
    if args.fmu and platform_dir() is None:
        print(f"lfjc export: FMI 2.0 names no binary directory for this platform: the FMUs hold "
              f"their sources only (an importer compiles them)", file=sys.stderr)
    try:
        files = export_tree(cfg, args.controllers, fmu=args.fmu, mex=args.mex)
    except FmuBuildError as exc:
        raise UsageError(f"--fmu: the C compiler failed on the FMU's sources: {str(exc).splitlines()[0]}") from None
    _refuse_replacing(files, keep, out)
    write_tree(files, out, keep=keep)
    n_fn = sum(1 for f in files if f.endswith(".casadi"))
    laws = ",".join(args.controllers)
    extras = ([f"the FMI 2.0 co-simulation FMUs of {laws}"] if args.fmu else []) + \
             ([f"mex/ (the MEX functions of {laws}: run build_mex in MATLAB or Octave)"] if args.mex else [])
    print(f"lfjc export: wrote {n_fn} CasADi Functions, " + "".join(e + ", " for e in extras)
          + f"and index.json to {out}")
    return 0


def _not_into_package(path) -> None:
    from lfjc.core.project import ProjectError, check_writable
    try:
        check_writable(path)
    except ProjectError as exc:
        raise UsageError(str(exc)) from None


def cmd_init(args) -> int:
    from lfjc.core.project import InitError, init_project

    try:
        files = init_project(args.dir, force=args.force)
    except InitError as exc:
        raise UsageError(str(exc)) from None
    print(f"lfjc init: wrote a project to {args.dir} ({files} files: lfjc.toml, README.md, configs/, "
          f"generated_c/, firmware_harness/)")
    print(f"next: cd {args.dir} && lfjc simulate --controller agdi --reference sine --log sine.csv")
    return 0


def _version_text() -> str:
    import casadi

    from lfjc import __version__
    return f"lfjc {__version__} (CasADi {casadi.__version__})"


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
    from lfjc.studies.ablation import write_study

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


def cmd_build(args) -> int:
    from lfjc.hardware import harness

    binary = harness.build(quiet=not args.verbose)
    print(f"built {binary}")
    return 0


def _generated_config_sha256() -> str:
    import re

    from lfjc.hardware.harness import GENERATED_DIR
    api = GENERATED_DIR / "lfjc_api.h"
    if not api.exists():
        raise UsageError(f"{api} not found: run 'lfjc codegen' first")
    m = re.search(r'#define\s+LFJC_CONFIG_SHA256\s+"([0-9a-f]+)"', api.read_text())
    return m.group(1) if m else ""


def cmd_run(args) -> int:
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
    from lfjc.hardware import board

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
    size = board.image_size(elf)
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


def _add_margins_parser(sub, controllers) -> None:
    mg = sub.add_parser("margins", help="gain, phase, delay and modulus margins of the sampled loop "
                                        "broken at the plant input; Bode and Nyquist plots")
    mg.add_argument("--controller", choices=controllers, required=True)
    mg.add_argument("--sensor", choices=("ideal", "rig"), default="ideal",
                    help="ideal state, or as on the rig (encoders at unity gain, filtered velocities)")
    mg.add_argument("--delay", type=_delay_samples, default=0.0,
                    help="computation delay in samples, fractions allowed (default 0)")
    mg.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    mg.add_argument("--json", action="store_true", help="print the margins as one JSON object")
    mg.add_argument("--plot", help="Bode and Nyquist figure to write (.png, .pdf or .svg)")
    _add_figure_options(mg, directory=False)
    mg.set_defaults(func=cmd_margins)
# ---- end lfjc margins ----


def build_parser() -> argparse.ArgumentParser:
    from lfjc.derive import CONTROLLERS
    from lfjc.signals.reference import EXCITATION_KINDS, KINDS
    from lfjc.sim.simulate import SENSORS

    ap = _Parser(prog="lfjc", description="AGDI for the Quanser Linear Flexible Joint Cart")
    ap.add_argument("--version", action="version", version=_version_text(),
                    help="print the lfjc and CasADi versions and exit")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    ini = sub.add_parser("init", help="write a working project (config, generated_c/, firmware sources) to DIR")
    ini.add_argument("dir", help="directory to create (must be empty or missing)")
    ini.add_argument("--force", action="store_true",
                     help="write into a non-empty DIR, replacing the project files (other files are kept)")
    ini.set_defaults(func=cmd_init)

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

    a = sub.add_parser("analyze", help="metrics (and a figure) of a run log from simulate or run")
    a.add_argument("log", help="run log: the project's CSV (header t,r,x_c,x_jc,v_c,v_jc,u,...), a CSV "
                               "with --columns, or a .mat (named signals, Simulink structure with time, "
                               "QUARC matrix)")
    a.add_argument("--columns", type=_columns_arg, help=COLUMNS_HELP)
    a.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    a.add_argument("--plot", help="figure to write (.png, .pdf or .svg)")
    _add_figure_options(a, directory=False)
    a.set_defaults(func=cmd_analyze)

    b = sub.add_parser("build", help="configure and build the firmware harness into build/fw")
    b.add_argument("--verbose", action="store_true", help="show the compiler output")
    b.set_defaults(func=cmd_build)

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

    d = sub.add_parser("demo", help="regenerate, build, run the generated loops on the virtual cart, report")
    d.add_argument("--out", default="out/demo", help="report directory (default out/demo)")
    d.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    _add_figure_options(d, directory=False)
    d.set_defaults(func=cmd_demo)

    g = sub.add_parser("codegen", help="generate the C of the controllers, plant and filter")
    g.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    g.add_argument("--out", help="directory to (re)write (default generated_c/ of the project)")
    g.add_argument("--controllers", type=_controller_list, default=CONTROLLERS,
                   help=f"comma-separated subset of {','.join(CONTROLLERS)} (default all)")
    g.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 naming the files that differ from a fresh generation")
    g.set_defaults(func=cmd_codegen)

    ex = sub.add_parser("export", help="save the CasADi Functions behind generated_c/ as .casadi files "
                                       "(loadable by CasADi in MATLAB, Octave, Python)")
    ex.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    ex.add_argument("--out", required=True, help="directory to (re)write")
    ex.add_argument("--controllers", type=_controller_list, default=CONTROLLERS,
                    help=f"comma-separated subset of {','.join(CONTROLLERS)} (default all)")
    ex.add_argument("--fmu", action="store_true",
                    help="also write lfjc_<law>.fmu: each law as an FMI 2.0 co-simulation FMU (sources and "
                         "a binary for this platform; Simulink's FMU Import block, OpenModelica, FMPy)")
    ex.add_argument("--mex", action="store_true",
                    help="also write mex/: each law as a MEX function [u, state] = lfjc_<law>(y, ref, state) "
                         "for MATLAB and Octave (build_mex.m compiles them)")
    ex.set_defaults(func=cmd_export)

    pc = sub.add_parser("paper-conditions", help="the paper's ordering searched over prefilter, deviation, "
                                                 "LQR weight, T and sample rate; Pareto fronts over w")
    pc.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    pc.add_argument("--out", required=True, help="report directory")
    pc.add_argument("--quick", action="store_true", help="a 4-condition subset (for tests)")
    _add_figure_options(pc, directory=True, dpi_default=150)
    pc.set_defaults(func=cmd_paper_conditions)

    ab = sub.add_parser("ablation", help="LQR, LQI, GDI, GDI + integral, fixed-gain sliding mode, AGDI per "
                                         "adaptation law, on every scenario; the issue's targets")
    ab.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    ab.add_argument("--out", required=True, help="report directory")
    ab.add_argument("--overlay", help="[agdi]-only TOML of the active variants (default configs/agdi_active.toml)")
    ab.add_argument("--quick", action="store_true", help="3 scenarios, 4 s runs, short grids (for tests)")
    ab.set_defaults(func=cmd_ablation)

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

    c = sub.add_parser("compare", help="LQR, GDI and AGDI on the paper's scenarios (Tables 1-2, "
                                       "Figs. 4-6) and the equal-effort sweep")
    c.add_argument("--config", help="TOML config (default configs/lfjc_default.toml)")
    c.add_argument("--duration", type=_duration, help="s (default: config)")
    c.add_argument("--sensor", choices=SENSORS, default="ideal")
    c.add_argument("--out", required=True, help="output directory (created if missing)")
    _add_figure_options(c, directory=True)
    c.set_defaults(func=cmd_compare)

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
    _add_margins_parser(sub, CONTROLLERS)
    return ap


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


if __name__ == "__main__":
    sys.exit(console_main())
