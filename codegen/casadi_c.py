"""CasADi's own C for a group of Functions, in double or in single precision.

CasADi writes the file; this module only reads it back (so nothing depends on where it was
written) and, for single precision, rewrites what CasADi leaves in double: with
``casadi_real=float`` it still prints constants as double literals and calls ``sin``,
``sqrt``, ``fmax``..., which would promote every expression to double and back. Constants
become the nearest float with an ``f`` suffix and math calls their ``...f`` forms, so the
result compiles clean under ``-Wdouble-promotion -Wfloat-conversion``.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

# Every option is recorded in the manifest. avoid_stack stays off: with it CasADi moves its
# temporaries into the caller's work array, which the wrappers (no global mutable state)
# would hold on their own stack anyway; it saved no stack (AGDI step on a Cortex-M4: 432 B
# with it, 280 B without) and cost ~25 % speed, because every temporary must then go through
# memory (the work array may alias the outputs). Either way every frame has a fixed size.
CASADI_OPTIONS = {"with_header": True, "verbose": False, "avoid_stack": False, "main": False}

REALS = ("double", "float")

# C99 <math.h> functions that have an f-suffixed float version.
_MATH = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
         "asinh", "acosh", "atanh", "exp", "expm1", "log", "log1p", "log10", "sqrt", "cbrt",
         "pow", "fabs", "floor", "ceil", "round", "trunc", "fmod", "remainder", "fmin", "fmax",
         "copysign", "hypot", "erf", "erfc")
_MATH_CALL = re.compile(r"\b(" + "|".join(_MATH) + r")\s*\(")
# A decimal floating literal not touching an identifier or another number.
_FLOAT_LITERAL = re.compile(
    r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")


def c_double(v: float) -> str:
    """Shortest C double literal that reads back as ``v`` exactly."""
    s = repr(float(v))
    if not np.isfinite(v):
        raise ValueError(f"cannot emit non-finite constant {v!r}")
    return s if any(c in s for c in ".e") else s + ".0"


def c_float(v: float) -> str:
    """Shortest C float literal (``f`` suffix) that reads back as ``float32(v)`` exactly."""
    if not np.isfinite(v):
        raise ValueError(f"cannot emit non-finite constant {v!r}")
    s = str(np.float32(v))
    if not any(c in s for c in ".e"):
        s += ".0"
    return s + "f"


def to_single(src: str) -> str:
    """CasADi C generated with ``casadi_real=float`` with its double literals and calls made float.

    Comment lines are left alone (they hold the CasADi version number).
    """
    out = []
    for line in src.splitlines(keepends=True):
        stripped = line.lstrip()
        if stripped.startswith(("/*", "*", "//")):
            out.append(line)
            continue
        line = _FLOAT_LITERAL.sub(lambda m: c_float(float(m.group(1))), line)
        line = _MATH_CALL.sub(lambda m: m.group(1) + "f(", line)
        out.append(line)
    return "".join(out)


# CasADi's fmax/fmin helpers call the C library (on a Cortex-M4F newlib's fmaxf/fminf: about
# 30 instructions a call). Replaced by a compare and select with the result CasADi's own
# evaluation gives (the reference the generated C is verified against) for every finite,
# infinite and quiet-NaN pair: x when x is not beyond y or y is NaN, else y (a NaN x gives y).
# A tie of -0 and +0 gives x; there IEEE 754 leaves the zero's sign open and the C libraries
# differ (glibc's and newlib's functions give y, gcc's inline expansion on x86-64 +0).
_MINMAX = re.compile(
    r"casadi_real casadi_(fmax|fmin)\(casadi_real x, casadi_real y\) \{\n"
    r"/\* Pre-c99 compatibility \*/\n#if __STDC_VERSION__ < 199901L\n  return x[<>]y \? x : y;\n"
    r"#else\n  return f(?:max|min)\(x, y\);\n#endif\n\}\n")


def _inline_minmax(src: str) -> str:
    def repl(m):
        op = ">=" if m.group(1) == "fmax" else "<="
        return (f"casadi_real casadi_{m.group(1)}(casadi_real x, casadi_real y) {{\n"
                f"/* lfjc: compare and select, {m.group(1)} as CasADi evaluates it (lfjc.codegen.casadi_c) */\n"
                f"  return (x {op} y || y != y) ? x : y;\n}}\n")
    out, n = _MINMAX.subn(repl, src)
    if ("casadi_fmax(casadi_real" in src or "casadi_fmin(casadi_real" in src) and n == 0:
        raise RuntimeError("CasADi's fmax/fmin helpers are not in the expected form: update _MINMAX")
    return out


def casadi_sources(stem: str, functions, real: str = "double") -> dict[str, str]:
    """``{stem.c: text, stem.h: text}``: CasADi's C for ``functions`` (all in one file).

    The Functions' names are the exported C symbols, so they must be unique across every
    file linked into one program; CasADi prefixes its internal symbols with ``stem``.
    """
    if real not in REALS:
        raise ValueError(f"real must be one of {', '.join(REALS)}, got {real!r}")
    cg = ca.CodeGenerator(f"{stem}.c", dict(CASADI_OPTIONS, casadi_real=real))
    for f in functions:
        cg.add(f)
    with tempfile.TemporaryDirectory(prefix="lfjc-casadi-") as tmp:
        cg.generate(tmp + os.sep)
        files = {name: Path(tmp, name).read_text(encoding="utf-8") for name in (f"{stem}.c", f"{stem}.h")}
    files[f"{stem}.c"] = _inline_minmax(files[f"{stem}.c"])
    if real == "float":
        files = {name: to_single(text) for name, text in files.items()}
    return files
