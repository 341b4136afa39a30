"""Writing a generated tree atomically, and comparing one on disk with what would be written.

A tree is ``{relative posix path: bytes}``. :func:`write_tree` fills a fresh temporary
directory beside the target and swaps it in with renames, so readers (a build, a running
``--check``) see either the old complete tree or the new one, and a failure at any point
leaves the old one as it was.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path


def _sibling(target: Path, tag: str) -> Path:
    return target.with_name(f".{target.name}.{tag}-{os.getpid()}-{uuid.uuid4().hex[:8]}")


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


def write_tree(files: dict[str, bytes], target, write=write_files) -> None:
    """Replace directory ``target`` by exactly ``files`` (atomic rename swap).

    ``write(files, tmpdir)`` fills the temporary directory (a parameter so tests can make it
    fail part-way). Unchanged files keep their modification time.
    """
    target = Path(target)
    if not target.parent.is_dir():
        raise FileNotFoundError(f"{target.parent} does not exist")
    tmp = _sibling(target, "new")
    old = _sibling(target, "old")
    tmp.mkdir()
    try:
        write(files, tmp)
        _keep_mtimes(tmp, target)
        if target.exists():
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
