"""Writing a generated tree atomically, and comparing one on disk with what would be written.

A tree is ``{relative posix path: bytes}``. :func:`write_tree` fills a fresh temporary
directory beside the target and swaps it in with one atomic exchange of the two names
(Linux ``renameat2(RENAME_EXCHANGE)``), so readers (a build, a running ``--check``) see
either the old complete tree or the new one, and a failure or a signal at any point leaves
one of them complete under the target's name. Where the exchange is not available (another
OS or file system) two renames are used; a process killed between them leaves the old tree
under a hidden sibling name, which the next :func:`write_tree` puts back before it starts.
Temporary siblings left by processes that no longer run are removed at that point too.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import re
import shutil
import sys
import uuid
from pathlib import Path

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _sibling(target: Path, tag: str) -> Path:
    return target.with_name(f".{target.name}.{tag}-{os.getpid()}-{uuid.uuid4().hex[:8]}")


def _renameat2():
    if not sys.platform.startswith("linux"):
        return None
    try:
        fn = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_RENAMEAT2 = _renameat2()


def exchange(a: Path, b: Path) -> bool:
    """Swap the names ``a`` and ``b`` atomically; False where the OS or file system cannot."""
    if _RENAMEAT2 is None:
        return False
    if _RENAMEAT2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def recover(target) -> None:
    """Put back an old tree that an interrupted two-rename swap left under a hidden name,
    and remove the temporary siblings of ``target`` whose process no longer runs."""
    target = Path(target)
    pattern = re.compile(rf"^\.{re.escape(target.name)}\.(new|old)-(\d+)-[0-9a-f]{{8}}$")
    if not target.parent.is_dir():
        return
    stale = []
    for p in target.parent.iterdir():
        m = pattern.match(p.name)
        if m and not _alive(int(m.group(2))):
            stale.append((m.group(1), p))
    olds = sorted((p for tag, p in stale if tag == "old"), key=lambda p: p.stat().st_mtime)
    if olds and not target.exists():
        olds[-1].rename(target)
    for _, p in stale:
        if p.exists():
            shutil.rmtree(p, ignore_errors=True)


def write_files(files: dict[str, bytes], root: Path) -> None:
    """Write ``files`` under the existing directory ``root``."""
    for rel, data in sorted(files.items()):
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def _keep_mtimes(new_root: Path, old_root: Path) -> None:
    """Give files whose bytes did not change their previous modification time, so an
    incremental build (make) recompiles only what regeneration really changed."""
    if not old_root.is_dir():
        return
    for path in new_root.rglob("*"):
        old = old_root / path.relative_to(new_root)
        if path.is_file() and old.is_file() and old.read_bytes() == path.read_bytes():
            st = old.stat()
            os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def foreign_entries(target, owned) -> list[str]:
    """Relative posix paths under directory ``target`` that are not in ``owned`` (files,
    symbolic links and empty directories: what a user put there), sorted."""
    root = Path(target)
    if not root.is_dir():
        return []
    out = []
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if rel in owned:
            continue
        if p.is_symlink() or p.is_file() or (p.is_dir() and not any(p.iterdir())):
            out.append(rel)
    return out


def _carry(keep, old_root: Path, new_root: Path) -> None:
    """Copy the entries ``keep`` (relative paths) of the old tree into the new one as they are
    (a symbolic link stays a link, an empty directory a directory)."""
    for rel in keep:
        src, dst = old_root / rel, new_root / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        elif src.is_dir():
            dst.mkdir(exist_ok=True)
        else:
            shutil.copy2(src, dst)


def write_tree(files: dict[str, bytes], target, write=write_files, keep=()) -> None:
    """Replace directory ``target`` by exactly ``files`` (atomic rename swap), carrying over
    the entries ``keep`` of the old tree (relative paths: files the writer does not own).

    ``write(files, tmpdir)`` fills the temporary directory (a parameter so tests can make it
    fail part-way). Unchanged files keep their modification time.
    """
    target = Path(target)
    if not target.parent.is_dir():
        raise FileNotFoundError(f"{target.parent} does not exist")
    recover(target)
    tmp = _sibling(target, "new")
    old = _sibling(target, "old")
    tmp.mkdir()
    try:
        write(files, tmp)
        _carry(keep, target, tmp)
        _keep_mtimes(tmp, target)
        if target.exists() and exchange(tmp, target):
            pass  # tmp now holds the old tree; the finally removes it
        elif target.exists():
            target.rename(old)
            try:
                tmp.rename(target)
            except BaseException:
                old.rename(target)
                raise
        else:
            tmp.rename(target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)


def read_tree(root) -> dict[str, bytes]:
    """Every file under ``root`` (hidden files included) as ``{relative posix path: bytes}``."""
    root = Path(root)
    if not root.is_dir():
        return {}
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def diff_tree(files: dict[str, bytes], root) -> list[str]:
    """Relative paths that differ between ``files`` and the tree at ``root``, each prefixed
    ``changed:``, ``missing:`` (would be written, is not on disk) or ``extra:`` (on disk, would
    not be written)."""
    disk = read_tree(root)
    out = []
    for rel in sorted(set(files) | set(disk)):
        if rel not in disk:
            out.append(f"missing: {rel}")
        elif rel not in files:
            out.append(f"extra: {rel}")
        elif disk[rel] != files[rel]:
            out.append(f"changed: {rel}")
    return out
