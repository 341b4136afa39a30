"""Run logs: the CSV written by ``lfjc simulate`` and by the firmware harness (``lfjc run``).

The columns, their units and the two layouts are :mod:`lfjc.core.log_schema`'s: the header starts
``t,r,x_c,x_jc,v_c,v_jc,u`` (a simulation: true state) or ``t,r,y_x_c,y_x_jc,y_v_c,y_v_jc,u``
(a harness or rig log: measured values); more columns may follow. A harness log written
before the schema (``t,r,x_c,...`` holding measured values, no ``y_*`` column) is read with
those columns renamed to ``y_*`` (:func:`lfjc.core.log_schema.normalise`). :func:`read_log`
validates while it reads and raises :class:`LogError` with one line naming the file and the
line.

What is accepted, and why:

- a regular file only (not a FIFO, a device such as ``/dev/zero``, or a directory), read as a
  stream: one line at a time into typed column buffers (8 bytes per value, about half the
  size of the CSV text), never the whole text;
- a header of distinct names (``[A-Za-z_][A-Za-z0-9_]*``): a repeated name would silently
  replace a column already checked;
- plain ASCII decimal numbers (``-1.5e-3``); not ``1_000``, ``0x10``, spaces or non-ASCII
  digits, all of which Python's ``float()`` accepts. ``nan``/``inf`` text (as C's ``%g`` and
  numpy write it) is allowed only in the columns after the required ones (controller
  diagnostics); the required columns must be finite;
- time strictly increasing; lines of at most ``MAX_LINE_BYTES``.
"""

from __future__ import annotations

import math
import os
import re
import stat
from array import array
from pathlib import Path

import numpy as np

from lfjc.core import log_schema

REQUIRED = log_schema.SIMULATED     # or log_schema.MEASURED_LAYOUT: the leading columns
LAYOUTS = log_schema.LAYOUTS
MAX_LINE_BYTES = 1 << 16     # a log line of 40 columns of %.17g is about 1 kB
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_DECIMAL = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_NONFINITE = r"-?nan|[+-]?inf"
_DECIMAL_RE = re.compile(_DECIMAL + r"\Z")
_NONFINITE_RE = re.compile(rf"(?:{_NONFINITE})\Z")


class LogError(ValueError):
    """A log file is unusable; the message is one line naming the file and line."""


def _row_pattern(n_required: int, n_extra: int):
    cell_extra = rf"(?:{_DECIMAL}|{_NONFINITE})"
    parts = [_DECIMAL] * n_required + [cell_extra] * n_extra
    return re.compile(",".join(parts) + r"\Z")


def open_regular(path, what: str = "log", error=LogError):
    """``path`` opened for binary reading, refused (``error``, one line) unless it is a regular
    file. The open does not block on a FIFO (``O_NONBLOCK``)."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise error(f"{p}: no such file") from None
    except IsADirectoryError:
        raise error(f"{p}: is a directory, expected a {what} file") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error(f"{p}: is a directory, expected a {what} file")
        if not stat.S_ISREG(mode):
            raise error(f"{p}: not a regular file (a FIFO, device or socket), expected a {what} file")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_log(path, require_final_newline: bool = False, finite=None) -> dict:
    """Columns of a run log as numpy arrays, keyed by the header's names.

    ``require_final_newline``: refuse a last line without a line end (a log cut off while it
    was written can end inside a number). ``finite``: ``None`` for the project's own log
    (the header must start ``t,r,x_c,x_jc,v_c,v_jc,u``); otherwise any header of plain names
    is read and the columns named in ``finite`` must be present and finite, the first of them
    the time (strictly increasing). See :func:`load_log` for other layouts.
    """
    path = Path(path)
    with open_regular(path) as fh:
        return _read_stream(fh, path, require_final_newline, finite)


def _read_line(fh, path, lineno):
    raw = fh.readline(MAX_LINE_BYTES + 1)
    if len(raw) > MAX_LINE_BYTES:
        raise LogError(f"{path}: line {lineno}: longer than {MAX_LINE_BYTES} bytes (not a run log?)")
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError:
        raise LogError(f"{path}: line {lineno}: not ASCII text") from None


def _read_stream(fh, path, require_final_newline: bool, finite=None) -> dict:
    header = _read_line(fh, path, 1)
    expected = " or ".join(",".join(lay) for lay in LAYOUTS)
    if not header.strip():
        if finite is None:
            raise LogError(f"{path}: line 1: empty file, expected a header starting {expected}")
        raise LogError(f"{path}: line 1: empty file, expected a header of column names")
    names = [n.strip() for n in header.rstrip("\r\n").split(",")]
    if finite is None and not any(tuple(names[: len(lay)]) == lay for lay in LAYOUTS):
        raise LogError(f"{path}: line 1: header must start with {expected}, got {header[:80]!r}")
    seen = set()
    for n in names:
        if not _NAME.match(n):
            raise LogError(f"{path}: line 1: column name {n[:40]!r} is not a plain name ([A-Za-z_][A-Za-z0-9_]*)")
        if n in seen:
            raise LogError(f"{path}: line 1: column name {n!r} appears twice")
        seen.add(n)
    if finite is None:
        order = list(range(len(names)))
        nreq = len(REQUIRED)
    else:
        missing = [c for c in finite if c not in seen]
        if missing:
            raise LogError(f"{path}: line 1: no column {missing[0]!r} (the header has {','.join(names)[:200]})")
        # the checked (finite) columns first, in the order given: the reader's rules hold as
        # for a log of the project's own header
        first = [names.index(c) for c in dict.fromkeys(finite)]
        order = first + [k for k in range(len(names)) if k not in first]
        names = [names[k] for k in order]
        nreq = len(first)
    ncol = len(names)
    row_re = _row_pattern(nreq, ncol - nreq)
    cols = [array("d") for _ in names]
    t_prev = None
    lineno, n, last = 1, 0, header
    while True:
        line = _read_line(fh, path, lineno + 1)
        if not line:
            break
        lineno += 1
        last = line
        body = line.rstrip("\r\n") if line.endswith("\n") else line
        if not body.strip():
            continue
        cells = body.split(",")
        if finite is not None and len(cells) == ncol:
            cells = [cells[order[k]] for k in range(ncol)]
            body = ",".join(cells)
        if not row_re.match(body):
            _explain_bad_row(path, lineno, body, names, nreq)
        vals = [float(c) for c in cells]
        if not math.isfinite(sum(vals[:nreq])):  # a decimal beyond 1.8e308 reads as inf
            bad = [k for k in range(nreq) if not math.isfinite(vals[k])]
            if bad:
                raise LogError(f"{path}: line {lineno}: non-finite value in column {names[bad[0]]} "
                               f"(beyond the double range)")
        t = vals[0]
        if t_prev is not None and not t > t_prev:
            raise LogError(f"{path}: line {lineno}: time does not increase")
        t_prev = t
        for c, v in zip(cols, vals):
            c.append(v)
        n += 1
    if require_final_newline and n and not last.endswith("\n"):
        raise LogError(f"{path}: line {lineno}: last line has no line end (truncated log?)")
    if n < 2:
        raise LogError(f"{path}: line {lineno + 1}: fewer than two samples")
    out = {name: np.frombuffer(c, dtype=float) for name, c in zip(names, cols)}
    # the project's own layout only: a foreign header (``finite``) is read by the names the
    # --columns mapping gives it, whatever they are
    return log_schema.normalise(out) if finite is None else out


def _explain_bad_row(path, lineno, body, names, nreq):
    """Raise the one-line error naming why ``body`` is not a row of ``names``."""
    cells = body.split(",")
    if len(cells) != len(names):
        raise LogError(f"{path}: line {lineno}: expected {len(names)} fields, got {len(cells)} (truncated?)")
    for k, c in enumerate(cells):
        if _DECIMAL_RE.match(c):
            continue
        if _NONFINITE_RE.match(c):
            if k < nreq:
                raise LogError(f"{path}: line {lineno}: non-finite value in column {names[k]}")
            continue
        raise LogError(f"{path}: line {lineno}: not a number in column {names[k]}: {c[:40]!r} "
                       f"(plain ASCII decimals only)")
    raise LogError(f"{path}: line {lineno}: not a row of numbers: {body[:80]!r}")


def log_period(cols: dict) -> float:
    """The sample period of a log from its time column, s (mean step)."""
    t = cols["t"]
    return float((t[-1] - t[0]) / (t.size - 1))


def check_period(path, T_s_log: float, cfg) -> None:
    """Refuse a log whose sample period (from its time column) is not the config's T_s."""
    T_s = cfg.sampling.T_s
    if not math.isclose(T_s_log, T_s, rel_tol=1e-6):
        raise LogError(f"{path}: its time column gives T_s = {T_s_log:.6g} s, the config {cfg.path} "
                       f"has T_s = {T_s:.6g} s ([sampling].sample_rate = {cfg.sampling.sample_rate:g} Hz)")


def log_metrics(cols: dict, square: bool | None = None, path="log") -> dict:
    """The metrics of :func:`lfjc.sim.metrics.compute_metrics` for a log; ``square=None`` detects
    a square reference from its jumps. Raises :class:`LogError` when a metric is not finite
    (values so large that the integrals overflow)."""
    from lfjc.sim.metrics import compute_metrics, nonfinite_metric

    r = cols["r"]
    xc, xjc = log_schema.positions(cols)  # true positions of a simulation, else the measured ones
    if square is None:
        d = np.abs(np.diff(r))
        square = bool(np.count_nonzero(d) > 0 and np.count_nonzero(d) <= 0.01 * d.size)
    with np.errstate(over="ignore", invalid="ignore"):
        m = compute_metrics(cols["t"], r, cols[xc], cols[xjc], cols["u"], square=square)
    bad = nonfinite_metric(m)
    if bad:
        raise LogError(f"{path}: metric {bad} is not finite (the log's values are too large to integrate)")
    return m


# --- other layouts: .mat files and CSV files with other column names ----------------------
#
# The project's column names (``t, r, x_c, x_jc, v_c, v_jc, u``; SI units) are the names
# every analysis reads. ``CANONICAL`` lists them with their units; the layer below maps a
# foreign log onto them and writes the project's own columns to ``.mat``. A change of the
# log schema only needs ``CANONICAL`` (and ``_ALIASES``) updated.

CANONICAL = {"t": "s", "r": "m", "x_c": "m", "x_jc": "m", "v_c": "m/s", "v_jc": "m/s", "u": "V"}
_ALIASES: dict = {}          # other spellings of a canonical name in a named layout -> canonical
# A position or velocity is there when the log has it true (a simulation: x_c) or measured (a
# harness or rig log: y_x_c, lfjc.core.log_schema); the metrics pick with log_schema.positions,
# identification with log_schema.measured_positions (in a log without measured positions, the
# true-position names are what the encoders read: a rig log of QUARC, Simulink or a CSV).
_MEASURED = dict(zip(log_schema.TRUE_STATE, log_schema.MEASURED))
# The names --columns maps onto: the canonical ones and the measured ones, with their units.
MAPPABLE = {**CANONICAL, **{m: CANONICAL[n] for n, m in _MEASURED.items()}}
_POSITIONS = log_schema.TRUE_POSITIONS + log_schema.MEASURED_POSITIONS


def _present(cols, name) -> bool:
    return name in cols or _MEASURED.get(name) in cols


def _needed(name, need) -> bool:
    return name in need or any(_MEASURED.get(n) == name for n in need)


def _positions_problem(cols) -> str | None:
    """Why ``cols`` has no usable positions (``None``: it has both carts' true positions
    ``x_c, x_jc`` or both measured ones ``y_x_c, y_x_jc``)."""
    tp, mp = log_schema.TRUE_POSITIONS, log_schema.MEASURED_POSITIONS
    if all(n in cols for n in tp) or all(n in cols for n in mp):
        return None
    have = [n for n in _POSITIONS if n in cols]
    true, measured = f"{','.join(tp)} (true, or a rig log's encoder positions)", f"{','.join(mp)} (measured)"
    if not have:
        return f"no positions: neither {true} nor {measured}"
    return (f"positions {','.join(have)} only: both carts' positions are needed, as {true} "
            f"or as {measured}")


MAX_MAT_BYTES = 256 << 20    # a .mat is loaded whole: 256 MiB (1 h at 1 kHz, 4 signals, is 115 MB)
LOG_SUFFIXES = (".csv", ".mat")
_SOURCE = re.compile(r"(?P<var>[A-Za-z_][A-Za-z0-9_]*)(?::(?P<k>[0-9]+))?(?:\*(?P<f>" + _DECIMAL + r"))?\Z")


def parse_columns(text: str) -> dict:
    """The ``--columns`` mapping ``NAME=SOURCE[*FACTOR],...`` as ``{name: (var, k, factor)}``.

    ``NAME`` is one of :data:`MAPPABLE`: a canonical name (``t, r, x_c, x_jc, v_c, v_jc, u``)
    or a measured one (``y_x_c, y_x_jc, y_v_c, y_v_jc``); a rig log mapped onto ``x_c, x_jc``
    without measured positions is identified from them
    (:func:`lfjc.core.log_schema.measured_positions`). ``SOURCE`` is a CSV column or ``.mat`` variable /
    signal label, or ``VAR:K`` (row ``K`` of a QUARC matrix ``VAR``, row 1 being its time;
    column ``K`` of ``VAR.signals.values`` for a Simulink structure); ``FACTOR`` multiplies
    the values into SI units (``x_c=pos_mm*0.001``). Raises :class:`LogError`.
    """
    out = {}
    items = [i.strip() for i in str(text).split(",")]
    if not any(items):
        raise LogError("--columns: empty mapping, expected NAME=SOURCE[*FACTOR],...")
    for item in items:
        name, eq, src = item.partition("=")
        name, src = name.strip(), src.strip()
        if not eq or not name:
            raise LogError(f"--columns: {item[:60]!r} is not NAME=SOURCE[*FACTOR]")
        if name not in MAPPABLE:
            raise LogError(f"--columns: unknown name {name[:40]!r}, expected one of {','.join(MAPPABLE)}")
        if name in out:
            raise LogError(f"--columns: {name} given twice")
        m = _SOURCE.match(src)
        if not m:
            raise LogError(f"--columns: {name}={src[:60]!r}: the source must be a column name or VAR:K, "
                           f"optionally followed by *FACTOR (a plain decimal)")
        k = int(m["k"]) if m["k"] is not None else None
        if k is not None and k < 1:
            raise LogError(f"--columns: {name}={src}: K counts from 1")
        f = float(m["f"]) if m["f"] is not None else 1.0
        if not math.isfinite(f) or f == 0:
            raise LogError(f"--columns: {name}={src}: the factor must be finite and nonzero")
        out[name] = (m["var"], k, f)
    return out


def load_log(path, columns=None, need=("t", "r", "x_c", "x_jc", "u"),
             require_final_newline: bool = False) -> dict:
    """A run log of any supported layout as a dict of the project's columns (SI units).

    - ``.csv`` without ``columns``: the project's own log (:func:`read_log`).
    - ``.csv`` with ``columns`` (a ``--columns`` string or :func:`parse_columns` dict): any
      header of plain names; each mapped column scaled by its factor.
    - ``.mat`` (MATLAB v5/v7, read by ``scipy.io.loadmat``, at most ``MAX_MAT_BYTES``): named
      variables (what ``lfjc simulate --log X.mat`` writes), a Simulink "To Workspace" or
      Scope structure with time (``S.time``, ``S.signals.values``; signal labels are names),
      a Simulink "Structure" or "Array" (time in ``tout``), or a QUARC "To Host File" matrix
      (row 1 time, one row per signal; needs ``columns``), MATLAB v4 (as QUARC writes it) or
      v5/v7. v7.3 (HDF5) files are refused.

    ``need``: the canonical names that must be present, each true or measured (velocities are
    optional for ``analyze`` and ``identify``); positions as a pair of one kind, ``x_c, x_jc``
    or ``y_x_c, y_x_jc`` (or both). Returns the columns as 1-D float arrays, named as the
    mapping names them; ``t`` strictly increasing, the needed columns finite. Raises
    :class:`LogError` (one line).
    """
    path = Path(path)
    mapping = parse_columns(columns) if isinstance(columns, str) else columns
    if path.suffix.lower() == ".mat":
        cols = _load_mat(path, mapping, need)
    elif mapping is None:
        cols = read_log(path, require_final_newline)
    else:
        bad = [n for n, (v, k, f) in mapping.items() if k is not None]
        if bad:
            raise LogError(f"{path}: --columns {bad[0]}: VAR:K selects a row of a .mat matrix, "
                           f"a CSV column is given by its header name")
        if "t" not in mapping:
            raise LogError(f"{path}: --columns must map t (the time column) for a CSV file")
        srcs = [mapping["t"][0]] + [v for n, (v, k, f) in mapping.items() if n != "t"]
        raw = read_log(path, require_final_newline, finite=srcs)
        cols = {n: raw[v] * f if f != 1.0 else raw[v] for n, (v, k, f) in mapping.items()}
        if mapping["t"][2] != 1.0:
            _check_time(path, cols["t"])
    for n in need:
        if n in _POSITIONS:
            problem = _positions_problem(cols)
            if problem:
                hint = "" if mapping is not None else " (map them with --columns NAME=SOURCE)"
                raise LogError(f"{path}: {problem}{hint}")
        elif not _present(cols, n):
            hint = "" if mapping is not None else " (map it with --columns NAME=SOURCE)"
            raise LogError(f"{path}: no {n} signal{hint}")
    return cols


def _check_time(path, t) -> None:
    if t.size < 2:
        raise LogError(f"{path}: fewer than two samples")
    d = np.diff(t)
    if not np.all(d > 0):
        k = int(np.flatnonzero(~(d > 0))[0])
        raise LogError(f"{path}: sample {k + 2}: time does not increase")


def _load_mat(path: Path, mapping, need) -> dict:
    import scipy.io as sio

    with open_regular(path, "log") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > MAX_MAT_BYTES:
            raise LogError(f"{path}: {size} bytes, more than the {MAX_MAT_BYTES >> 20} MiB read for a .mat log")
        head = fh.read(128)
        if b"MATLAB 7.3" in head[:116] or head[:8] == b"\x89HDF\r\n\x1a\n":
            raise LogError(f"{path}: a MATLAB v7.3 (HDF5) file; save it with save(..., '-v7') and read it again")
        _check_inflated(fh, path)
        fh.seek(0)
        try:
            mat = sio.loadmat(fh, squeeze_me=False, struct_as_record=True)
        except NotImplementedError:
            raise LogError(f"{path}: a MATLAB v7.3 (HDF5) file; save it with save(..., '-v7') and read it again") from None
        except Exception as exc:  # scipy raises ValueError, TypeError, struct.error... on damage
            raise LogError(f"{path}: not a readable MATLAB v5/v7 .mat file ({type(exc).__name__}: "
                           f"{str(exc).splitlines()[0][:80] if str(exc) else 'damaged'})") from None
    vars_ = {k: v for k, v in mat.items() if not k.startswith("__")}
    if not vars_:
        raise LogError(f"{path}: no variables")
    signals, times = _mat_signals(path, vars_)
    if mapping is None:
        named = {_ALIASES.get(k, k): v for k, v in signals.items() if ":" not in k}
        if "t" not in named and len(times) == 1:
            named["t"] = next(iter(times.values()))
        if not all(_present(named, n) for n in need):
            found = ", ".join(sorted(signals)[:12]) or "none"
            raise LogError(f"{path}: no named {','.join(n for n in need if not _present(named, n))} signals "
                           f"(found: {found}); map them with --columns NAME=SOURCE[*FACTOR] "
                           f"(SOURCE a name or VAR:K)")
        cols = named
    else:
        cols = {}
        for n, (v, k, f) in mapping.items():
            key = v if k is None else f"{v}:{k}"
            if key not in signals:
                what = f"row/column {k} of {v}" if k is not None else v
                raise LogError(f"{path}: --columns {n}: no {what} in the file "
                               f"(found: {', '.join(sorted(signals)[:12])})")
            cols[n] = signals[key] * f if f != 1.0 else signals[key]
        if "t" not in cols:
            used = {v for v, k, f in mapping.values()}
            tv = [times[v] for v in used if v in times]
            if len(tv) != 1:
                raise LogError(f"{path}: --columns must map t (the signals do not come from one "
                               f"matrix or structure with its own time)")
            cols["t"] = tv[0]
    n = cols["t"].size
    for name, a in cols.items():
        if a.size != n:
            raise LogError(f"{path}: signal {name} has {a.size} samples, the time has {n}")
        if _needed(name, need) and not np.all(np.isfinite(a)):
            k = int(np.flatnonzero(~np.isfinite(a))[0])
            raise LogError(f"{path}: sample {k + 1}: non-finite value in {name}")
    _check_time(path, cols["t"])
    return cols


_MI_COMPRESSED = 15  # the MAT-file v7 data type of a zlib-compressed element


def _check_inflated(fh, path, limit: int = MAX_MAT_BYTES) -> None:
    """Refuse a MATLAB v5/v7 file whose elements hold more than ``limit`` bytes once inflated,
    before ``scipy.io.loadmat`` inflates them: a compressed element is inflated as a stream
    here (``max_length`` bounded, nothing kept) and counted, so that a small zlib bomb (a
    1.6 MB file of 3.1 GB) is refused after reading ``limit`` bytes of its output. The limit is
    that of a file read whole: what a log holds is at most ``MAX_MAT_BYTES``, compressed or not.
    A file this walk cannot follow (damaged, v4) is left to scipy's reader to refuse."""
    import struct
    import zlib

    fh.seek(0)
    head = fh.read(128)
    order = {b"IM": "<", b"MI": ">"}.get(head[126:128])
    if len(head) < 128 or order is None:
        return
    total = 0

    def count(n):
        nonlocal total
        total += n
        if total > limit:
            raise LogError(f"{path}: holds more than {limit >> 20} MiB once inflated, more than is read "
                           f"for a .mat log")
    while True:
        tag = fh.read(8)
        if len(tag) < 8:
            return
        mtype, nbytes = struct.unpack(order + "II", tag)
        if mtype >> 16:  # a small data element: its data are inside the tag
            continue
        if mtype != _MI_COMPRESSED:
            count(nbytes)
            fh.seek(nbytes, 1)
            continue
        inflate = zlib.decompressobj()
        left = nbytes
        try:
            while left > 0 and not inflate.eof:
                chunk = fh.read(min(left, 1 << 16))
                if not chunk:
                    return
                left -= len(chunk)
                while chunk and not inflate.eof:
                    count(len(inflate.decompress(chunk, 1 << 20)))
                    chunk = inflate.unconsumed_tail
        except zlib.error:
            return
        fh.seek(left, 1)


def _vector(a):
    a = np.asarray(a)
    if a.dtype.kind not in "fiub" or a.ndim > 2 or (a.ndim == 2 and min(a.shape) != 1):
        return None
    return a.astype(float).ravel()


def _mat_signals(path, vars_: dict):
    """``({key: 1-D array}, {var: its time})`` of every signal in a loaded .mat: named
    vectors (``key`` their name), QUARC matrices (``VAR:K`` for row K, row 1 the time),
    Simulink structures with time (``VAR:K`` for column K of the values, numbered across the
    ports of a Scope's ``signals`` array, and the labels), Simulink "Structure" (its time
    empty: the time is another variable, ``tout``) and "Array" matrices, a Scope's included
    (``VAR:K`` for column K, no time of their own: ``--columns t=tout`` or ``t=VAR:1``)."""
    signals, times = {}, {}
    for name, v in vars_.items():
        v = np.asarray(v)
        if v.dtype.names is not None:   # a MATLAB structure
            if v.size != 1 or "time" not in v.dtype.names or "signals" not in v.dtype.names:
                continue
            s = v.flat[0]
            if np.asarray(s["time"]).size == 0:   # Simulink "Structure": time in tout (--columns t=tout)
                t = None
            else:
                t = _vector(s["time"])
                if t is None or t.size < 2:
                    raise LogError(f"{path}: {name}.time is not a time vector (save with the "
                                   f"'Structure With Time' format)")
                times[name] = t
            sig = np.asarray(s["signals"])
            if sig.dtype.names is None or "values" not in sig.dtype.names:
                raise LogError(f"{path}: {name}.signals is not a structure with values (save with the "
                               f"'Structure With Time' format)")
            k = 0
            for port in sig.flat:       # one element per port; columns numbered across them
                vals = np.asarray(port["values"])
                if vals.dtype.kind not in "fiub":
                    raise LogError(f"{path}: {name}.signals.values is not numeric")
                vals = vals.astype(float)
                if vals.ndim >= 3:      # Simulink writes a matrix signal as (rows, cols, N)
                    raise LogError(f"{path}: {name}.signals.values is {vals.ndim}-D; log vector signals")
                if vals.size == 0:
                    raise LogError(f"{path}: {name}.signals.values is empty")
                if vals.ndim == 1:
                    vals = vals[:, None]
                if t is not None and vals.shape[0] != t.size and vals.shape[1] == t.size:
                    vals = vals.T
                elif t is None and vals.shape[0] == 1:   # a row vector: one signal
                    vals = vals.T
                label = _label(port)
                labels = [x.strip() for x in label.split(",")] if label else []
                for j in range(vals.shape[1]):
                    k += 1
                    signals[f"{name}:{k}"] = vals[:, j]
                    if len(labels) == vals.shape[1] and _NAME.match(labels[j]):
                        signals.setdefault(labels[j], vals[:, j])
            continue
        if v.dtype.kind not in "fiub" or v.size == 0:  # an empty variable holds no signal
            continue
        vec = _vector(v)
        if vec is not None:
            signals[name] = vec
        elif v.ndim == 2:               # QUARC "To Host File": row 1 time, a row per signal
            m = v.astype(float)
            if m.shape[0] > m.shape[1]:  # Simulink "Array" (a sample per row; time in tout)
                for k in range(m.shape[1]):
                    signals[f"{name}:{k + 1}"] = m[:, k]
                continue
            for k in range(m.shape[0]):
                signals[f"{name}:{k + 1}"] = m[k]
            times[name] = m[0]
    return signals, times


def _label(port) -> str:
    try:
        lab = np.asarray(port["label"]).ravel()
    except (ValueError, KeyError, IndexError):
        return ""
    return str(lab[0]) if lab.size and lab.dtype.kind in "US" else ""


def write_mat(cols: dict, path, meta: dict | None = None) -> Path:
    """Write columns (``{name: 1-D array}``) to a MATLAB v5 ``.mat`` file, atomically: one
    column vector per name, ``units`` (a structure of unit strings of the named columns) and
    ``lfjc_meta`` (JSON text of ``meta``). MATLAB: ``L = load('run.mat'); plot(L.t, L.x_c)``."""
    import json

    import scipy.io as sio

    data = {n: np.asarray(a, float).reshape(-1, 1) for n, a in cols.items()}
    data["units"] = {n: u for n, u in CANONICAL.items() if n in cols}
    if meta is not None:
        data["lfjc_meta"] = json.dumps(meta, sort_keys=True, default=float)
    from lfjc.core.atomic import atomic_path
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            sio.savemat(fh, data, format="5", long_field_names=True, do_compression=True)
    return Path(path)


def write_csv(result, path, sidecar: dict | None = None, precision: str = "schema") -> None:
    """A :class:`lfjc.sim.simulate.SimResult` as CSV in the simulated layout of :mod:`lfjc.core.log_schema` (header
    ``t,r,x_c,x_jc,v_c,v_jc,u,y_x_c,y_x_jc,y_v_c,y_v_jc,...``), written atomically; numbers in
    the schema's format (``precision="full"``: ``%.17g``, every double round-trips).

    ``sidecar``: also write ``PATH.json`` (the harness's sidecar name) with these entries plus
    the run's controller, sensor, T_s, steps, exit reason, stop step, scenario and the
    ``columns`` (name, unit, meaning of each CSV column)."""
    from lfjc.core.atomic import atomic_path
    cols = result.columns()
    data = np.column_stack(list(cols.values()))
    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="",
                   fmt=log_schema.fmt(cols, precision))
    if sidecar is not None:
        import json

        from lfjc.core.atomic import write_text_atomic
        meta = {"controller": result.controller, "sensor": result.sensor, "T_s": result.T_s,
                "steps": int(result.t.size), "stop_step": result.stop_step,
                "exit_reason": result.exit_reason, "scenario": result.scenario,
                "columns": log_schema.sidecar_columns(cols), **sidecar}
        write_text_atomic(f"{path}.json", json.dumps(meta, indent=2, sort_keys=True) + "\n")


def write_result(result, path, sidecar: dict | None = None) -> None:
    """A :class:`lfjc.sim.simulate.SimResult` as a log chosen by the suffix: ``.csv``
    (:func:`write_csv`) or ``.mat`` (:func:`write_mat`, with the sidecar entries
    also stored in the file). ``sidecar``: also write ``PATH.json`` as ``write_csv`` does."""
    if Path(path).suffix.lower() != ".mat":
        write_csv(result, path, sidecar=sidecar)
        return
    meta = {"controller": result.controller, "sensor": result.sensor, "T_s": result.T_s,
            "steps": int(result.t.size), "stop_step": result.stop_step,
            "exit_reason": result.exit_reason, "scenario": result.scenario, **(sidecar or {})}
    write_mat(result.columns(), path, meta)
    if sidecar is not None:
        import json

        from lfjc.core.atomic import write_text_atomic
        write_text_atomic(f"{path}.json", json.dumps(meta, indent=2, sort_keys=True) + "\n")
