"""Compiled CasADi Functions: a cache of shared libraries and objects, and ctypes calls.

The simulator (:mod:`lfjc.sim.simulate`) compiles each closed-loop structure once into
``$LFJC_CACHE_DIR`` (default ``~/.cache/lfjc-agdi``), keyed by the hash of its C source;
the code generator's compile helper (:mod:`lfjc.codegen.build`) caches its object files
there too. Both sit below the simulator and the code generator, so neither imports the other.

Integrity: a library or object enters the cache only through :func:`store`, which writes it
under a temporary name, records the SHA-256 of its bytes in a ``.sha256`` file beside it and
renames both into place. :func:`verified` checks that record before anything is loaded or
copied out of the cache: a truncated, corrupted or replaced file, or one without its record,
is removed and rebuilt instead of being loaded into the process. The cache directory is
created private (mode 0700) and refused when other users can write to it, since a library
loaded with ctypes runs with the user's rights.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from lfjc.core.trust import TrustError, untrusted

if TYPE_CHECKING:
    import casadi as ca


class CacheError(TrustError):
    """The compile cache cannot be used safely; the message is one line."""


def cache_dir() -> Path:
    d = os.environ.get("LFJC_CACHE_DIR")
    return Path(d) if d else Path.home() / ".cache" / "lfjc-agdi"


def private_dir(d: Path) -> Path:
    """Create ``d`` (mode 0700) if needed; refuse it unless it is a directory of the user's
    that no other user can write (:mod:`lfjc.core.trust`; a sticky world-writable directory
    is refused too: another user's library planted in it would be loaded)."""
    try:
        d.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as exc:
        raise CacheError(f"compile cache {str(d)!r} cannot be created: {exc.strerror or exc} "
                         f"(set LFJC_CACHE_DIR to a directory of yours)") from None
    if not d.is_dir():
        raise CacheError(f"compile cache {str(d)!r} is not a directory (set LFJC_CACHE_DIR to a directory of yours)")
    why = untrusted(d, "compile cache")
    if why:
        raise CacheError(f"{why}: chmod go-w it, or set LFJC_CACHE_DIR to a directory of yours")
    return d


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _record(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def verified(path: Path) -> bool:
    """True if ``path`` is in the cache with a matching hash record; a file that fails the
    check is removed (with its record), so the caller rebuilds it."""
    rec = _record(path)
    if not path.is_file():
        rec.unlink(missing_ok=True)
        return False
    try:
        ok = rec.read_text().strip() == _digest(path)
    except OSError:
        ok = False
    if not ok:
        path.unlink(missing_ok=True)
        rec.unlink(missing_ok=True)
    return ok


def store(built: Path, path: Path) -> None:
    """Move the freshly built file ``built`` to ``path`` in the cache, with its hash record.
    The record goes in first, so a reader never sees the file without it."""
    rec_tmp = path.with_name(f"{path.name}.{os.getpid()}.sha256.tmp")
    try:
        rec_tmp.write_text(_digest(built) + "\n")
        rec_tmp.replace(_record(path))
        built.replace(path)
    finally:
        rec_tmp.unlink(missing_ok=True)


class NativeFunction:
    """A CasADi Function compiled to a shared library and called through ctypes.

    Inputs and outputs are dense and passed as pointers into numpy arrays (column-major
    CasADi matrices = C-order arrays of the transposed shape), so a call copies nothing.
    """

    def __init__(self, fn: ca.Function, so_path: Path):
        self.fn = fn
        self.name = fn.name()
        lib = ctypes.CDLL(str(so_path))
        self._lib = lib  # keeps the library loaded
        self._f = getattr(lib, self.name)
        ptr = ctypes.POINTER(ctypes.c_double)
        self._f.argtypes = [ctypes.POINTER(ptr), ctypes.POINTER(ptr), ctypes.POINTER(ctypes.c_longlong), ptr,
                            ctypes.c_int]
        self._f.restype = ctypes.c_int
        sz = [ctypes.c_longlong() for _ in range(4)]
        getattr(lib, self.name + "_work")(*[ctypes.byref(v) for v in sz])
        n_arg, n_res, n_iw, n_w = (v.value for v in sz)
        self._arg = (ptr * max(n_arg, 1))()
        self._res = (ptr * max(n_res, 1))()
        self._iw = (ctypes.c_longlong * max(n_iw, 1))()
        import numpy as np
        self._w = np.zeros(max(n_w, 1))
        self._wp = self._w.ctypes.data_as(ptr)
        self._ptr = ptr

    def call(self, inputs, outputs) -> None:
        """Evaluate with C-contiguous float64 numpy ``inputs``; results land in ``outputs``."""
        for i, a in enumerate(inputs):
            self._arg[i] = a.ctypes.data_as(self._ptr)
        for i, a in enumerate(outputs):
            self._res[i] = a.ctypes.data_as(self._ptr)
        if self._f(self._arg, self._res, self._iw, self._wp, 0) != 0:
            raise RuntimeError(f"{self.name}: evaluation failed")


# -O3: the simulator's chunk loops (mapaccum over 1000 samples) run 1.1-2x faster than at -O2
# (benchmarks/bench_sim.py); no -ffast-math and no -march, so the results are the IEEE ones of
# -O2, bit for bit (x86-64's baseline has no FMA to contract into). Part of the cache key.
CFLAGS = ("-O3", "-std=c99", "-ffp-contract=off")


def _compiler():
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def compile_function(fn: ca.Function, also=(), suffix: str = "") -> Path:
    """Code-generate ``fn`` (and the Functions in ``also``, e.g. ``fn.reverse(1)``, into the
    same library) and compile it with the host C compiler into the cache, keyed by the hash
    of the C source; return the shared library's path (verified, see the module note)."""
    import casadi as ca   # here, not at import: the C-sources path (compile_sources) needs none
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "verbose": False})
        for f in (fn, *also):
            cg.add(f)
        cg.generate(tmp + os.sep)
        src = Path(tmp, f"{name}.c").read_text()
    key = hashlib.sha256((src + ca.__version__ + " ".join(CFLAGS)).encode()).hexdigest()[:20]

    def build(work: Path, stem: str) -> None:
        Path(work, f"{stem}.c").write_text(src)
        subprocess.run([_compiler(), *CFLAGS, "-fPIC", "-shared", f"{stem}.c", "-o", "lib.so", "-lm"], check=True,
                       capture_output=True, cwd=work)

    return _cached_library(name, f"{name}{suffix}_{key}", build)


def compile_sources(name: str, sources, include_dirs=(), cflags=CFLAGS) -> Path:
    """Compile C ``sources`` (with ``include_dirs``) into a shared library in the same cache
    as :func:`compile_function`, keyed by the hash of the sources, of every header in the
    include directories and of the flags; return its path (verified)."""
    h = hashlib.sha256()
    for f in [*map(Path, sources), *sorted(p for d in include_dirs for p in Path(d).glob("*.h"))]:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    h.update(" ".join(cflags).encode())

    def build(work: Path, stem: str) -> None:
        cc = _compiler()
        if cc is None:
            raise FileNotFoundError("no host C compiler (gcc)")
        p = subprocess.run([cc, *cflags, "-fPIC", "-shared", *(f"-I{i}" for i in include_dirs), *map(str, sources),
                            "-o", "lib.so", "-lm"], capture_output=True, text=True, cwd=work)
        if p.returncode != 0:
            raise RuntimeError(f"compiling {name} failed: {p.stderr.strip()[:200]}")

    return _cached_library(name, f"{name}_{h.hexdigest()[:20]}", build)


def _cached_library(name: str, stem: str, build) -> Path:
    """``<cache>/<stem>.so``, verified; built first if missing by ``build(work, stem)``, which
    leaves ``lib.so`` in the private temporary folder ``work``. Two processes that need the
    same library (two simulations started at once, the test suite's workers) build it once:
    the second waits for the first's lock and finds it. Built under a fixed relative name, so
    the library's bytes (its FILE symbol included) do not depend on the process."""
    d = private_dir(cache_dir())
    so = d / f"{stem}.so"
    if verified(so):
        return so
    with file_lock(d / f".{stem}.lock"):
        if not verified(so):
            with _notice(f"compiling {name} (once: it is cached in {d})"), \
                    tempfile.TemporaryDirectory(dir=d, prefix=".build-") as work:
                build(Path(work), stem)
                store(Path(work, "lib.so"), so)
    return so


class file_lock:
    """An exclusive lock on ``path`` (created if missing) for a ``with`` block; where the
    platform has no ``fcntl`` the block runs unlocked (a duplicate compile, still correct:
    :func:`store` replaces atomically)."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        try:
            import fcntl
        except ImportError:
            self.fh = None
            return self
        self.fh = open(self.path, "a")
        fcntl.flock(self.fh, fcntl.LOCK_EX)
        return self

    def __exit__(self, kind, exc, tb):
        if self.fh is not None:
            self.fh.close()
        return False


class _notice:
    """A one-line notice on a terminal's stderr for a wait that may take seconds (``lfjc:
    WHAT ...``, then ``done in N s`` on the same line); nothing when stderr is not a terminal,
    so that logs, pipes and the one-line error promise are untouched."""

    def __init__(self, what: str):
        import sys
        self.what, self.stream = what, sys.stderr
        self.on = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __enter__(self):
        import time
        self.t0 = time.monotonic()
        if self.on:
            self.stream.write(f"lfjc: {self.what} ...")
            self.stream.flush()
        return self

    def __exit__(self, kind, exc, tb):
        import time
        if self.on:
            self.stream.write(f" done in {time.monotonic() - self.t0:.1f} s\n" if kind is None else " failed\n")
            self.stream.flush()
        return False
