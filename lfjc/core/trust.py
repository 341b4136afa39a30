"""What lfjc trusts enough to build from, run or load: directories only the user can write.

A project directory (its ``CMakeLists.txt`` is configured by ``lfjc build``, its
``build/fw/lfjc_fw`` is executed by ``lfjc run``) and the compile cache (its libraries are
loaded into the process) run code with the user's rights. So each is used only when it, and
the directories that hold what is run from it, are

* owned by the user (or by root, for a checkout or cache that root made for the user: root
  can change anything anyway), and
* writable by nobody else: no write bit for others (a sticky world-writable directory such as
  ``/tmp`` included: the sticky bit stops others from removing a file there, not from planting
  one), and a group write bit only when the group is the user's own private group (the group
  of that name and id, no other members: what ``umask 002`` systems give every new directory).

Otherwise :func:`untrusted` says why, in words for one error line.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path


class TrustError(RuntimeError):
    """A directory or file that others can write would be used; the message is one line."""


def _own_private_group(gid: int) -> bool:
    try:
        import grp
        import pwd
        me = pwd.getpwuid(os.geteuid()).pw_name
        g = grp.getgrgid(gid)
    except (ImportError, KeyError):
        return False
    return gid == os.getegid() and g.gr_name == me and set(g.gr_mem) <= {me}


def untrusted(path, what: str = "directory") -> str | None:
    """Why ``path`` must not be trusted (``None`` when it may be): owned by another user, or
    writable by others. Symbolic links are followed, and the link itself must be the user's too."""
    p = Path(path)
    if not hasattr(os, "geteuid"):
        return None
    me = os.geteuid()
    try:
        lst = os.lstat(p)
        st = os.stat(p)
    except OSError as exc:
        return f"{what} {str(p)!r} cannot be examined: {exc.strerror or exc}"
    for s in (lst, st) if stat.S_ISLNK(lst.st_mode) else (st,):
        if s.st_uid not in (me, 0):
            return f"{what} {str(p)!r} belongs to another user (uid {s.st_uid})"
    if st.st_mode & stat.S_IWOTH:
        return f"{what} {str(p)!r} is writable by all users (mode {stat.S_IMODE(st.st_mode):04o})"
    if st.st_mode & stat.S_IWGRP and not _own_private_group(st.st_gid):
        return f"{what} {str(p)!r} is writable by its group (mode {stat.S_IMODE(st.st_mode):04o}, gid {st.st_gid})"
    return None


def untrusted_chain(path, top, what: str = "directory") -> str | None:
    """:func:`untrusted` of ``path`` and of every directory from it up to ``top`` (both
    included; ``top`` an ancestor of ``path``, else only ``path`` is examined)."""
    p = Path(path).absolute()
    top = Path(top).absolute()
    chain = [p]
    if top == p or top in p.parents:
        for d in p.parents:
            chain.append(d)
            if d == top:
                break
    for d in chain:
        why = untrusted(d, what if d == p else "directory")
        if why:
            return why
    return None
