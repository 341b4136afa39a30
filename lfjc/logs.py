"""Run logs: the CSV written by ``lfjc simulate`` and by the firmware harness (``lfjc run``).

The header starts ``t,r,x_c,x_jc,v_c,v_jc,u`` (units s, m, m, m, m/s, m/s, V); more columns
may follow. :func:`read_log` validates while it reads and raises :class:`LogError` with one
line naming the file and the line.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

REQUIRED = ("t", "r", "x_c", "x_jc", "v_c", "v_jc", "u")


class LogError(ValueError):
    """A log file is unusable; the message is one line naming the file and line."""


def read_log(path) -> dict:
    """Columns of a run log as numpy arrays, keyed by the header's names."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LogError(f"{path}: cannot read: {exc}") from None
    lines = text.splitlines()
    if not lines:
        raise LogError(f"{path}: line 1: empty file, expected a header starting {','.join(REQUIRED)}")
    names = [n.strip() for n in lines[0].split(",")]
    if tuple(names[: len(REQUIRED)]) != REQUIRED:
        raise LogError(f"{path}: line 1: header must start with {','.join(REQUIRED)}, got {lines[0][:80]!r}")
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(names):
            raise LogError(f"{path}: line {i}: expected {len(names)} fields, got {len(cells)} (truncated?)")
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise LogError(f"{path}: line {i}: not a number in {line[:80]!r}") from None
        bad = [names[k] for k, v in enumerate(vals[: len(REQUIRED)]) if not math.isfinite(v)]
        if bad:
            raise LogError(f"{path}: line {i}: non-finite value in column {bad[0]}")
        rows.append(vals)
    if len(rows) < 2:
        raise LogError(f"{path}: line {len(lines) + 1}: fewer than two samples")
    data = np.array(rows)
    t = data[:, 0]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise LogError(f"{path}: line {k + 3}: time does not increase")
    return {n: data[:, k] for k, n in enumerate(names)}


def log_metrics(cols: dict, square: bool | None = None) -> dict:
    """The metrics of :func:`lfjc.metrics.compute_metrics` for a log; ``square=None`` detects
    a square reference from its jumps."""
    from lfjc.metrics import compute_metrics

    r = cols["r"]
    if square is None:
        d = np.abs(np.diff(r))
        square = bool(np.count_nonzero(d) > 0 and np.count_nonzero(d) <= 0.01 * d.size)
    return compute_metrics(cols["t"], r, cols["x_c"], cols["x_jc"], cols["u"], square=square)
