"""How a message of bad input is shown: one readable line.

``lfjc`` prints every refused input as one line ``lfjc: error: ...`` (README, "Usage"). The
messages echo what was given (a path, a value, a line of a file), and what was given can hold
a line feed, a terminal escape or a 5000-digit number. :func:`one_line` is the one place that
makes such a message one line a person can read; ``lfjc.cli.main`` passes every error through it.
"""

from __future__ import annotations

import re

MAX_TOKEN = 200      # characters of one echoed value (a run of non-blanks) kept: a long path stays whole
MAX_LINE = 1000      # characters of the whole message kept
ELLIPSIS = "..."

_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")
_TOKEN = re.compile(r"\S{%d,}" % (MAX_TOKEN + 1))


def _escape(ch: str) -> str:
    return {"\n": "\\n", "\r": "\\r", "\t": "\\t"}.get(ch) or (
        f"\\x{ord(ch):02x}" if ord(ch) < 0x100 else f"\\u{ord(ch):04x}")


def cut(text: str, limit: int = MAX_TOKEN) -> str:
    """``text`` cut to ``limit`` characters, the middle left out and marked with ``...``: the
    start and the end of a long path or number stay (the file's name is at its end)."""
    if len(text) <= limit:
        return text
    keep = limit - len(ELLIPSIS)
    head = (keep + 1) // 2
    return text[:head] + ELLIPSIS + text[len(text) - (keep - head):]


def one_line(text) -> str:
    """``str(text)`` as one readable line: control characters (line feeds, tabs, escapes,
    the Unicode line separators) escaped as ``\\n``, ``\\x1b``...; every run of non-blank
    characters longer than ``MAX_TOKEN`` (a long path or number echoed back) cut to that
    length in its middle (:func:`cut`); the whole at most ``MAX_LINE`` characters."""
    s = _CONTROL.sub(lambda m: _escape(m.group()), str(text))
    s = _TOKEN.sub(lambda m: cut(m.group()), s)
    return cut(s, MAX_LINE)
