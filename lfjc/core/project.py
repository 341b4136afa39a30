"""Where lfjc reads its files and where it writes: the project directory and the packaged data.

The rule, for every command:

* The **project directory** is the nearest of the working directory and its parents that holds
  a project: a file ``lfjc.toml`` (written by ``lfjc init``), or both
  ``configs/lfjc_default.toml`` and ``generated_c/`` (a checkout of this repository).
* **Reading.** A command uses the config given by ``--config``, else the project's
  ``configs/lfjc_default.toml``; it reads generated code from the project's ``generated_c/`` and
  the firmware sources from the project's ``firmware_harness/``. Outside any project (or for a
  file the project lacks) it reads the copies that ship with the package (``configs/``,
  ``generated_c/``, ``firmware_harness/`` as package data, read-only), so ``lfjc simulate``
  works in any directory.
* **Writing.** Only where the user says (``--out``, ``--log``, ``lfjc init DIR``) or, by
  default, under the project directory: ``generated_c/`` (``lfjc codegen``), ``build/fw`` and
  ``build/mcu`` (``lfjc build``, ``lfjc pil``). Outside a project the build directories go
  under the working directory (``./build/``) and ``lfjc codegen`` needs ``--out``. Nothing is
  ever written into the installed package (:func:`check_writable`).

The paths below are resolved once, when this module is imported (in a command: the working
directory the command was started in).

Packaged data: a wheel holds the three folders under the ``lfjc`` package (``lfjc/configs``,
``lfjc/generated_c``, ``lfjc/firmware_harness``; the mapping is in ``pyproject.toml``) and they
are found with :mod:`importlib.resources`. An editable install (``make venv``) leaves them in
the source tree, whose location its metadata records (PEP 610 ``direct_url.json``).
"""

from __future__ import annotations

import json
from importlib import metadata, resources
from pathlib import Path
from urllib.parse import unquote, urlparse

DIST = "lfjc-agdi"
MARKER = "lfjc.toml"
CONFIG_NAME = "lfjc_default.toml"
DATA_DIRS = ("configs", "generated_c", "firmware_harness")


class ProjectError(RuntimeError):
    """A write would land in the installed package; the message is one line."""


def is_project(d: Path) -> bool:
    """``True`` when ``d`` holds a project (see the module docstring)."""
    d = Path(d)
    return (d / MARKER).is_file() or ((d / "configs" / CONFIG_NAME).is_file() and (d / "generated_c").is_dir())


def find_project(start: Path | None = None) -> Path | None:
    """The nearest of ``start`` (default: the working directory) and its parents that holds a
    project, or ``None``. Whether it may be used is :func:`project_untrusted`'s question."""
    here = Path.cwd() if start is None else Path(start)
    here = here.resolve()
    pkg = package_dir()
    for d in (here, *here.parents):
        if d != pkg and is_project(d):  # the installed package holds configs/ and generated_c/ too
            return d
    return None


def project_untrusted(d: Path | None) -> str | None:
    """Why the project directory ``d`` must not be used (``None``: it may): it, its marker or
    config, or its ``build/`` (where ``lfjc run`` executes the harness from) belongs to another
    user or is writable by others (:mod:`lfjc.core.trust`). A project planted in a shared
    directory would otherwise have its CMake files configured and its binaries run."""
    if d is None:
        return None
    from lfjc.core.trust import untrusted
    for p, what in ((d, "project directory"), (d / MARKER, "project marker"),
                    (d / "configs", "project directory"), (d / "generated_c", "project directory"),
                    (d / "firmware_harness", "project directory"), (d / "build", "build directory"),
                    (d / "build" / "fw", "build directory")):
        if p.exists() or p.is_symlink():
            why = untrusted(p, what)
            if why:
                return why
    return None


def _editable_source() -> Path | None:
    """The source tree of an editable install of the distribution, from its ``direct_url.json``
    (the first distribution of that name that has one: an ``*.egg-info`` of the source tree on
    ``sys.path`` has none)."""
    for dist in metadata.distributions(name=DIST):
        try:
            info = json.loads(dist.read_text("direct_url.json") or "{}")
        except ValueError:
            continue
        url = urlparse(info.get("url", ""))
        if info.get("dir_info", {}).get("editable") and url.scheme == "file":
            return Path(unquote(url.path))
    return None


def packaged(name: str) -> Path:
    """The directory of the packaged data ``name`` (one of :data:`DATA_DIRS`), read-only."""
    if name not in DATA_DIRS:
        raise ValueError(f"packaged data is one of {', '.join(DATA_DIRS)}, got {name!r}")
    d = resources.files("lfjc") / name
    if isinstance(d, Path) and d.is_dir():  # a wheel installed on a file system
        return d
    src = _editable_source()
    if src is not None and (src / name).is_dir():
        return src / name
    # Not found (a broken install): the path a wheel would have; reading from it fails with
    # the usual one-line "no such file" of the command.
    return Path(str(d))


def package_dir() -> Path | None:
    """The directory of the installed ``lfjc`` package (``None`` when not on a file system)."""
    d = resources.files("lfjc")
    return d.resolve() if isinstance(d, Path) else None


def check_writable(path: Path) -> Path:
    """``path``, unless it lies inside the installed package or its packaged data (a wheel's
    ``site-packages/lfjc/...``); then :class:`ProjectError`."""
    import os
    p = Path(os.path.realpath(path))  # never raises, a symbolic link loop included
    pkg = package_dir()
    if pkg is not None and (p == pkg or pkg in p.parents):
        raise ProjectError(f"{path} is inside the installed package {pkg}: write elsewhere (e.g. "
                           "'lfjc init DIR' and run the command there, or pass --out)")
    return Path(path)


_FOUND: Path | None = find_project()
UNTRUSTED: str | None = project_untrusted(_FOUND)
"""Why the project found is not used (the command line refuses to run with it), else ``None``."""

PROJECT_DIR: Path | None = None if UNTRUSTED else _FOUND
"""The project directory, or ``None`` outside any project (or inside an untrusted one)."""

WORK_DIR: Path = PROJECT_DIR if PROJECT_DIR is not None else Path.cwd().resolve()
"""Where default outputs go: the project directory, else the working directory."""


def project_or_packaged(name: str) -> Path:
    """``name`` (one of :data:`DATA_DIRS`) of the project when it has it, else the packaged copy."""
    if PROJECT_DIR is not None and (PROJECT_DIR / name).is_dir():
        return PROJECT_DIR / name
    return packaged(name)


def config_file(filename: str) -> Path:
    """``configs/<filename>`` of the project when it has it, else the packaged one."""
    if PROJECT_DIR is not None and (PROJECT_DIR / "configs" / filename).is_file():
        return PROJECT_DIR / "configs" / filename
    return packaged("configs") / filename


DEFAULT_CONFIG: Path = config_file(CONFIG_NAME)
"""The config a command uses without ``--config``."""

GENERATED_DIR: Path = PROJECT_DIR / "generated_c" if PROJECT_DIR is not None else packaged("generated_c")
"""The generated code commands read (build, run, pil)."""

CODEGEN_OUT: Path | None = PROJECT_DIR / "generated_c" if PROJECT_DIR is not None else None
"""Where ``lfjc codegen`` writes without ``--out`` (``None`` outside a project: ``--out`` needed)."""

FIRMWARE_DIR: Path = project_or_packaged("firmware_harness")
"""The firmware harness sources (CMake project; ``mcu/`` for the PIL images)."""

BUILD_ROOT: Path = WORK_DIR / "build"
"""Build outputs: ``build/fw`` (harness), ``build/mcu`` (PIL images)."""


# --- lfjc init ------------------------------------------------------------------------------

class InitError(ValueError):
    """``lfjc init DIR`` cannot write there; the message is one line."""


# Build outputs and caches never copied into a new project (an editable install's source tree
# may hold some; a wheel holds none).
_NOT_SOURCES = ("build", "build-*", "__pycache__", "*.o", "*.a", "*.so", "*.elf", "*.d", "*.map",
                "CMakeCache.txt", "CMakeFiles", "*.tmp")

_KEPT = ("README.md", ".gitignore")  # not replaced by --force

_README = """\
# lfjc project

Written by `lfjc init` (lfjc {version}). The `lfjc` commands run in this directory (or below it)
read and write its files:

| path | what |
|---|---|
| `lfjc.toml` | marks this directory as an lfjc project |
| `configs/lfjc_default.toml` | the config every command uses without `--config` |
| `configs/twin_rig.toml`, `configs/tuning/` | twin overlay and tuning start points |
| `generated_c/` | the C generated from the config (`lfjc codegen` rewrites it) |
| `firmware_harness/` | the C firmware harness (`lfjc build` builds it into `build/fw`) |

    lfjc simulate --controller agdi --reference sine --log sine.csv
    lfjc codegen            # after editing configs/lfjc_default.toml
    lfjc build
    lfjc run --daq sim --controller agdi --reference sine --duration 5 --fast --log run.csv
"""

_MARKER_TEXT = """\
# An lfjc project: lfjc commands run in this directory or below it use its configs/,
# generated_c/ and firmware_harness/ (see the lfjc.core.project module).
# Written by lfjc init (lfjc {version}).
"""


def _write_project(tmp: Path, version: str) -> None:
    import shutil

    import stat

    for name in DATA_DIRS:
        shutil.copytree(packaged(name), tmp / name, ignore=shutil.ignore_patterns(*_NOT_SOURCES))
    for p in tmp.rglob("*"):  # the user owns the copies (an installed package may be read-only)
        p.chmod(p.stat().st_mode | stat.S_IWUSR)
    (tmp / MARKER).write_text(_MARKER_TEXT.format(version=version), encoding="utf-8")
    (tmp / "README.md").write_text(_README.format(version=version), encoding="utf-8")
    (tmp / ".gitignore").write_text("build/\nout/\n", encoding="utf-8")


def init_project(directory, force: bool = False) -> int:
    """Write a working project into ``directory``: ``lfjc.toml``, ``README.md``, ``configs/``,
    ``generated_c/`` and ``firmware_harness/`` (copies of the packaged ones); return the number
    of files written.

    ``directory`` must be missing or empty, unless ``force``: then exactly the files ``init``
    writes are replaced, one rename each (an existing ``README.md`` and ``.gitignore`` are
    kept), and every other file is left alone, inside ``configs/``, ``generated_c/`` and
    ``firmware_harness/`` too. Before anything is replaced, every path is checked: a project
    file whose place holds a directory, or a project directory whose place holds a file or a
    symbolic link, is refused with nothing changed. The project is written to a temporary
    directory beside it first, so a failure while writing leaves nothing behind.
    """
    import os
    import shutil
    import tempfile

    from lfjc import __version__

    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise InitError(f"{directory}: exists and is not a directory")
    parent = d.absolute().parent
    if not parent.is_dir():
        raise InitError(f"{directory}: parent directory {str(parent)!r} does not exist")
    non_empty = d.is_dir() and any(d.iterdir())
    if non_empty and not force:
        raise InitError(f"{directory}: directory is not empty (use --force to write the project files into it)")
    try:
        check_writable(d)
    except ProjectError as exc:
        raise InitError(str(exc)) from None
    tmp = Path(tempfile.mkdtemp(prefix=f".{d.name}.lfjc-init-", dir=parent))
    try:
        _write_project(tmp, __version__)
        count = sum(1 for p in tmp.rglob("*") if p.is_file())
        if not non_empty:
            os.chmod(tmp, 0o777 & ~_umask())
            os.replace(tmp, d)  # onto a missing or empty directory: one rename
            return count
        files = sorted(q.relative_to(tmp) for q in tmp.rglob("*") if q.is_file())
        for rel in files:  # check every place first: nothing is replaced unless all fit
            for parent in reversed(rel.parents[:-1]):  # the directories, outermost first
                t = d / parent
                if t.is_symlink() or (t.exists() and not t.is_dir()):
                    raise InitError(f"{directory}: {parent.as_posix()} exists and is not a directory "
                                    f"(a project directory goes there); nothing was changed")
            t = d / rel
            if t.is_dir() and not t.is_symlink():
                raise InitError(f"{directory}: {rel.as_posix()} is a directory (a project file goes there); "
                                f"nothing was changed")
        for rel in files:
            target = d / rel
            if rel.as_posix() in _KEPT and (target.exists() or target.is_symlink()):
                count -= 1
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp / rel, target)
        return count
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _umask() -> int:
    import os
    m = os.umask(0)
    os.umask(m)
    return m
