"""Writing output files so that a failure never leaves a half-written one behind:
write to a temporary file beside the target, then rename over it.

The temporary file is created by :func:`tempfile.mkstemp` in the target's directory: a random
name opened with ``O_CREAT | O_EXCL``, so a name planted in a shared writable directory (a
symbolic link to another file included) is never followed or reused. It gets the mode a plain
``open`` would have given (0666 less the umask) before it is renamed into place. A stop
signal raises (``lfjc.cli`` turns them into exceptions), so the temporary file is removed on
every way out but SIGKILL.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


@contextmanager
def atomic_path(path):
    """Yield a fresh temporary path beside ``path`` (same suffix, so writers that pick a
    format from it still work); on success it is renamed to ``path``, on failure removed."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                                dir=path.parent if str(path.parent) else ".")
    tmp = Path(name)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        os.close(fd)
        fd = -1
        yield tmp
        tmp.replace(path)
    finally:
        if fd >= 0:
            os.close(fd)
        tmp.unlink(missing_ok=True)


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
