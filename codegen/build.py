"""Compiling a generated tree with the host C compiler and calling it through ctypes.

Used by the equivalence tests and the benchmark; not needed to generate. Every file is
compiled with the flags recorded in the manifest (``CFLAGS``), so a warning fails the build.
``CFLAGS["exact"]`` (``-ffp-contract=off``) keeps the compiler from fusing multiply-adds, so
the C rounds exactly like the CasADi virtual machine and the compiled simulator.

Objects are cached by the SHA-256 of compiler, flags, source and the local headers it
includes (in ``$LFJC_CACHE_DIR``, as the simulator's): after a gain change only the files
whose text changed are recompiled, as an incremental firmware build would.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from lfjc.codegen import CFLAGS
from lfjc.derive import CONTROLLERS
from lfjc.core.native import cache_dir, private_dir, store, verified

VERIFY_DIR = Path(__file__).resolve().parent / "verify"
EXACT = CFLAGS["exact"]


class CompileError(RuntimeError):
    """The C compiler rejected a generated file; the message holds its output."""


def find_cc() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def tree_controllers(src_dir) -> list[str]:
    """The controllers whose API header is in ``src_dir``."""
    return [n for n in CONTROLLERS if (Path(src_dir) / f"lfjc_{n}.h").exists()]


def tree_real(src_dir) -> str:
    text = (Path(src_dir) / "lfjc_api.h").read_text()
    return "float" if "typedef float lfjc_real;" in text else "double"


_INCLUDE = re.compile(rb'^\s*#\s*include\s+"([^"]+)"', re.M)


def _source_key(src: Path, dirs, seen=None) -> bytes:
    """The bytes of ``src`` and, recursively, of the quoted headers it includes from ``dirs``."""
    seen = set() if seen is None else seen
    if src in seen:
        return b""
    seen.add(src)
    data = src.read_bytes()
    parts = [src.name.encode(), data]
    for inc in _INCLUDE.findall(data):
        for d in (src.parent, *dirs):
            h = Path(d) / inc.decode()
            if h.is_file():
                parts.append(_source_key(h, dirs, seen))
                break
    return b"\0".join(parts)


def _job_key(cmd, src: Path, dirs, cc_id: bytes, extra=()) -> str:
    """Cache key of one compile; ``extra``: headers included through a macro (not seen by
    the ``#include "..."`` scan)."""
    flags = [a for a in cmd[1:] if not a.startswith("-I") and a not in ("-c", "-o") and a != str(src)]
    flags = [a for a in flags if not a.endswith(".o")]
    h = hashlib.sha256(cc_id + b"\0" + "\0".join(flags).encode() + b"\0" + _source_key(src, dirs))
    for e in extra:
        h.update(b"\0" + _source_key(e, dirs))
    return h.hexdigest()[:32]


def _cc_id(cc: str) -> bytes:
    r = subprocess.run([cc, "--version"], capture_output=True)
    return cc.encode() + b"\0" + r.stdout


def object_cache_dir() -> Path:
    return private_dir(cache_dir() / "codegen-obj")


def compile_jobs(src_dir, build_dir, opt: str = "-O2", verify: bool = True):
    """``[(cmd, object path, source, macro-included headers)]`` compiling every ``.c`` of
    ``src_dir`` (and the drivers)."""
    src_dir, build_dir = Path(src_dir).resolve(), Path(build_dir).resolve()
    single = tree_real(src_dir) == "float"
    extra = CFLAGS["single_extra"] if single else []
    cc = find_cc()
    if cc is None:
        raise CompileError("no C compiler found (set $CC)")
    base = [cc, opt, "-fPIC", *EXACT, f"-I{src_dir}"]
    jobs = []
    for c in sorted(src_dir.glob("*.c")):
        flags = CFLAGS["casadi"] if c.name.endswith("_casadi.c") else CFLAGS["wrappers"]
        obj = build_dir / (c.stem + ".o")
        jobs.append(([*base, *flags, *extra, "-c", str(c), "-o", str(obj)], obj, c, ()))
    if verify:
        # The drivers are glue around the generated code: -O0 compiles them fastest and
        # does not change a single rounding (no contraction, SSE arithmetic either way).
        base = [cc, "-O0", "-fPIC", *EXACT, f"-I{src_dir}"]
        vflags = [*CFLAGS["wrappers"], *extra] + (["-DLFJC_SINGLE"] if single else [])
        obj = build_dir / "lfjc_verify_common.o"
        src = VERIFY_DIR / "lfjc_verify_common.c"
        jobs.append(([*base, *vflags, "-c", str(src), "-o", str(obj)], obj, src, ()))
        for n in tree_controllers(src_dir):
            obj = build_dir / f"lfjc_verify_{n}.o"
            src = VERIFY_DIR / "lfjc_verify.c"
            jobs.append(([*base, *vflags, f"-DLFJC_CTRL={n}", f'-DLFJC_CTRL_HEADER="lfjc_{n}.h"',
                          "-c", str(src), "-o", str(obj)], obj, src, (src_dir / f"lfjc_{n}.h",)))
    return jobs


def _run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip():
        raise CompileError(f"{' '.join(cmd)}\n{r.stderr}")


def _compile_cached(cmd, obj: Path, key: str | None, cache: Path | None):
    if cache is not None:
        hit = cache / f"{key}.o"
        if verified(hit):
            shutil.copyfile(hit, obj)
            return
    _run(cmd)
    if cache is not None:
        tmp = cache / f"{key}.{os.getpid()}.{obj.name}.tmp"
        try:
            shutil.copyfile(obj, tmp)
            store(tmp, cache / f"{key}.o")
        finally:
            tmp.unlink(missing_ok=True)


def compile_tree(src_dir, out_so, opt: str = "-O2", verify: bool = True, cache: bool = True) -> Path:
    """Compile the generated tree ``src_dir`` (plus the ctypes drivers) into ``out_so``.

    Any compiler output, warning or error, raises :class:`CompileError`. ``cache=False``
    recompiles everything.
    """
    out_so = Path(out_so).resolve()
    build_dir = out_so.parent / (out_so.stem + "_obj")
    build_dir.mkdir(parents=True, exist_ok=True)
    jobs = compile_jobs(src_dir, build_dir, opt, verify)
    cache_path = None
    keys = [None] * len(jobs)
    if cache:
        cache_path = object_cache_dir()
        cache_path.mkdir(parents=True, exist_ok=True)
        cc_id = _cc_id(find_cc())
        dirs = (Path(src_dir).resolve(), VERIFY_DIR)
        keys = [_job_key(cmd, src, dirs, cc_id, extra) for cmd, _, src, extra in jobs]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        list(pool.map(lambda jk: _compile_cached(jk[0][0], jk[0][1], jk[1], cache_path), zip(jobs, keys)))
    _run([find_cc(), "-shared", "-o", str(out_so), *[str(j[1]) for j in jobs], "-lm"])
    return out_so


class GeneratedLib:
    """ctypes access to a tree compiled by :func:`compile_tree` (with the drivers).

    Inputs are numpy arrays, one row per sample; results come back as numpy arrays in the
    tree's precision.
    """

    def __init__(self, so, real: str = "double"):
        self.lib = ctypes.CDLL(str(so))
        self.dtype = np.float64 if real == "double" else np.float32

    def _a(self, x, ncol=None):
        a = np.ascontiguousarray(x, dtype=self.dtype)
        if ncol is not None and a.ndim == 1:
            a = a.reshape(-1, ncol)
        return a

    def _p(self, a):
        return None if a is None else a.ctypes.data_as(ctypes.c_void_p)

    def _call(self, name, *args):
        rc = getattr(self.lib, name)(*args)
        if rc != 0:
            raise RuntimeError(f"{name} returned {rc}")

    def nz(self, ctrl: str) -> int:
        return getattr(self.lib, f"lfjc_verify_{ctrl}_nz")()

    def init_batch(self, ctrl, y0, r0, p=None):
        y0, r0 = self._a(y0, 4), self._a(r0, 5)
        n = y0.shape[0]
        p = None if p is None else self._a(p)
        np_ = 0 if p is None else p.shape[1]
        z0 = np.zeros((n, self.nz(ctrl)), self.dtype)
        self._call(f"lfjc_verify_{ctrl}_init_batch", n, np_, self._p(y0), self._p(r0), self._p(p), self._p(z0))
        return z0

    def step_batch(self, ctrl, y, r, z, nd, p=None):
        y, r, z = self._a(y, 4), self._a(r, 5), self._a(z)
        n = y.shape[0]
        p = None if p is None else self._a(p)
        np_ = 0 if p is None else p.shape[1]
        u = np.zeros(n, self.dtype)
        zn = np.zeros((n, self.nz(ctrl)), self.dtype)
        d = np.zeros((n, nd), self.dtype)
        self._call(f"lfjc_verify_{ctrl}_step_batch", n, np_, nd, self._p(y), self._p(r), self._p(z),
                   self._p(p), self._p(u), self._p(zn), self._p(d))
        return u, zn, d

    def loop(self, ctrl, refs, nd, x0=None, rig=False, p=None):
        refs = self._a(refs, 5)
        n = refs.shape[0]
        x0 = self._a(np.zeros(4) if x0 is None else x0)
        p = None if p is None else self._a(p)
        xs = np.zeros((n, 4), self.dtype)
        us = np.zeros(n, self.dtype)
        d = np.zeros((n, max(nd, 1)), self.dtype)
        self._call(f"lfjc_verify_{ctrl}_loop", n, nd, self._p(refs), self._p(x0), int(rig), self._p(p),
                   self._p(xs), self._p(us), self._p(d))
        return xs, us, d[:, :nd]

    def plant_batch(self, x, u, theta=None):
        x, u = self._a(x, 4), self._a(u)
        theta = None if theta is None else self._a(theta)
        xn = np.zeros_like(x)
        self._call("lfjc_verify_plant_batch", x.shape[0], self._p(x), self._p(u), self._p(theta), self._p(xn))
        return xn

    def vfilter_init_batch(self, pos):
        pos = self._a(pos, 2)
        z = np.zeros((pos.shape[0], 4), self.dtype)
        self._call("lfjc_verify_vfilter_init_batch", pos.shape[0], self._p(pos), self._p(z))
        return z

    def vfilter_step_batch(self, pos, z):
        pos, z = self._a(pos, 2), self._a(z, 4)
        vel = np.zeros((pos.shape[0], 2), self.dtype)
        zn = np.zeros_like(z)
        self._call("lfjc_verify_vfilter_step_batch", pos.shape[0], self._p(pos), self._p(z), self._p(vel), self._p(zn))
        return vel, zn
