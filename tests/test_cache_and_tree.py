"""The compile cache refuses what it did not build, and the generated tree is swapped
atomically and recovered after an interrupted swap (issue: safe stop, cache integrity)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import casadi as ca
import pytest

from lfjc.core import native
from lfjc.codegen import tree


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("LFJC_CACHE_DIR", str(d))
    return d


def _tiny():
    x = ca.SX.sym("x")
    return ca.Function("lfjc_cache_probe", [x], [2 * x + 1])


def _call(so):
    import numpy as np
    f = native.NativeFunction(_tiny(), so)
    out = np.zeros(1)
    f.call([np.array([3.0])], [out])
    return out[0]


def test_cache_records_hash_and_rebuilds_a_corrupted_library(cache):
    so = native.compile_function(_tiny())
    rec = so.with_name(so.name + ".sha256")
    assert rec.read_text().strip() == native._digest(so)
    assert oct(cache.stat().st_mode & 0o777) == "0o700"
    assert _call(so) == 7.0
    data = so.read_bytes()
    so.unlink()                                       # (a new inode: the loaded one stays mapped)
    so.write_bytes(data + b"\0")                      # corrupted after the build
    assert not native.verified(so) and not so.exists() and not rec.exists()
    so2 = native.compile_function(_tiny())
    assert so2 == so and native.verified(so2) and _call(so2) == 7.0


def test_cache_rebuilds_a_library_without_its_record(cache):
    so = native.compile_function(_tiny())
    so.with_name(so.name + ".sha256").unlink()
    foreign = b"not a library"
    so.unlink()
    so.write_bytes(foreign)                           # dropped in by someone else
    so2 = native.compile_function(_tiny())
    assert so2.read_bytes() != foreign and _call(so2) == 7.0


def test_cache_builds_are_byte_identical_across_processes(cache):
    so = native.compile_function(_tiny())
    first = so.read_bytes()
    so.unlink()
    code = ("import casadi as ca; from lfjc.core import native; x = ca.SX.sym('x'); "
            "native.compile_function(ca.Function('lfjc_cache_probe', [x], [2 * x + 1]))")
    subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ, "LFJC_CACHE_DIR": str(cache)})
    assert so.read_bytes() == first


def test_cache_refuses_a_directory_others_can_write(cache):
    cache.mkdir(mode=0o700)
    os.chmod(cache, 0o777)
    with pytest.raises(native.CacheError, match="writable by all users"):
        native.compile_function(_tiny())


def test_object_cache_entries_are_verified(cache, tmp_path):
    from lfjc.codegen import build
    obj_dir = build.object_cache_dir()
    src = tmp_path / "a.c"
    src.write_text("int lfjc_probe(void) { return 4; }\n")
    obj = tmp_path / "a.o"
    cmd = [build.find_cc(), "-c", str(src), "-o", str(obj)]
    build._compile_cached(cmd, obj, "k1", obj_dir)
    good = obj.read_bytes()
    assert native.verified(obj_dir / "k1.o")
    (obj_dir / "k1.o").write_bytes(b"garbage")
    obj.unlink()
    build._compile_cached(cmd, obj, "k1", obj_dir)     # refused from the cache, recompiled
    assert obj.read_bytes() == good and native.verified(obj_dir / "k1.o")


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_tree_swap_is_one_exchange_on_linux(tmp_path):
    if not sys.platform.startswith("linux"):
        pytest.skip("renameat2 is Linux-only")
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    assert tree.exchange(a, b)
    assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"


def test_write_tree_without_exchange_still_replaces(tmp_path, monkeypatch):
    out = tmp_path / "gen"
    tree.write_tree({"a.c": b"1"}, out)
    monkeypatch.setattr(tree, "exchange", lambda a, b: False)
    tree.write_tree({"b.c": b"2"}, out)
    assert tree.read_tree(out) == {"b.c": b"2"}
    assert [p.name for p in tmp_path.iterdir()] == ["gen"]


def test_interrupted_swap_is_recovered_and_leftovers_removed(tmp_path):
    out = tmp_path / "gen"
    dead = _dead_pid()
    old = tmp_path / f".gen.old-{dead}-0123abcd"       # killed between the two renames
    old.mkdir()
    (old / "a.c").write_bytes(b"old")
    new = tmp_path / f".gen.new-{dead}-89abcdef"       # its half-written new tree
    new.mkdir()
    (new / "a.c").write_bytes(b"half")
    mine = tmp_path / f".gen.new-{os.getpid()}-00000000"   # a live writer's: left alone
    mine.mkdir()
    tree.recover(out)
    assert tree.read_tree(out) == {"a.c": b"old"}
    assert not old.exists() and not new.exists() and mine.exists()


def test_interrupt_while_writing_keeps_the_old_tree(tmp_path):
    out = tmp_path / "gen"
    tree.write_tree({"a.c": b"1"}, out)

    def interrupted(files, root):
        (root / "a.c").write_bytes(b"partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tree.write_tree({"a.c": b"2"}, out, write=interrupted)
    assert tree.read_tree(out) == {"a.c": b"1"}
    assert [p.name for p in tmp_path.iterdir()] == ["gen"]


def test_a_compile_is_announced_on_a_terminal_and_silent_elsewhere(cache, tmp_path):
    """The first simulation of a structure compiles for seconds: a terminal is told, with the
    time it took; stderr that is not a terminal gets nothing."""
    import pty
    import select

    code = ("import casadi as ca; from lfjc.core import native; x = ca.SX.sym('x'); "
            "native.compile_function(ca.Function('lfjc_notice_probe', [x], [3 * x + 1]))")
    env = {**os.environ, "LFJC_CACHE_DIR": str(cache)}
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert p.returncode == 0 and p.stderr == "", p.stderr
    shutil.rmtree(cache)
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    out = b""
    while True:
        r, _, _ = select.select([master], [], [], 60)
        try:
            chunk = os.read(master, 4096) if r else b""
        except OSError:  # the child closed its end
            chunk = b""
        if not chunk:
            break
        out += chunk
    assert proc.wait(timeout=60) == 0
    os.close(master)
    text = out.decode()
    assert text.startswith("lfjc: compiling lfjc_notice_probe (once: it is cached in ") and " done in " in text, text
    assert text.count("\n") == 1, text
