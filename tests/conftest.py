"""Shared fixtures. In CI (``CI=true``) a skipped test fails the run: every part of the
suite is required there, and ``.ci/run`` installs what each part needs.

Tiers (markers registered in pyproject.toml, ``--strict-markers``): ``slow``, ``arm``,
``system``, ``docs``, ``exhaustive``; ``make check`` runs the tests with none of them,
``make test`` all but ``exhaustive``, ``make exhaustive`` those (CI runs both).

What is built is built once per session, into temporary directories, by the fixtures below
(``built_project`` and the ones beside it); no test writes into the checkout, and the
session fails when ``git status`` of the checkout differs after the run from before it
(:func:`checkout_state`)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lfjc.core.config import DEFAULT_CONFIG, load_config

CHECKOUT = Path(__file__).resolve().parent.parent
LFJC = Path(sys.executable).with_name("lfjc")  # the console script of this environment

# Left in the checkout by the tools that run the tests, not by the tests: not compared.
TOOL_CACHES = (".venv", ".pytest_cache", ".hypothesis", "__pycache__")  # directories
TOOL_SUFFIXES = (".egg-info",)                                           # pip install -e


@pytest.fixture(scope="session")
def cfg():
    return load_config()


@pytest.fixture(scope="session")
def default_text():
    return DEFAULT_CONFIG.read_text()


# ---- the checkout is left as it was ---------------------------------------------------------
def checkout_state(root: Path = CHECKOUT) -> dict[str, tuple] | None:
    """``{path: (status, size, mtime_ns)}`` of every path ``git status`` names in ``root``,
    ignored files included one by one (a write into an ignored ``build/`` counts), the tool
    caches of :data:`TOOL_CACHES` left out; ``None`` outside a git checkout."""
    if shutil.which("git") is None or not (root / ".git").exists():
        return None
    skip = [f":(exclude,glob)**/{d}/**" for d in TOOL_CACHES] + [f":(exclude,glob)**/*{s}/**" for s in TOOL_SUFFIXES]
    p = subprocess.run(["git", "-C", str(root), "status", "--porcelain=v1", "-z", "--ignored=matching",
                        "--untracked-files=all", "--", ".", *skip], capture_output=True, text=True)
    if p.returncode != 0:
        return None
    out = {}
    for entry in filter(None, p.stdout.split("\0")):
        status, path = entry[:2], entry[3:]
        if any(part in TOOL_CACHES or part.endswith(TOOL_SUFFIXES) for part in Path(path).parts):
            continue
        out[path] = (status, *_stamp(root / path))
    return out


def _stamp(path: Path) -> tuple:
    """(files, bytes, newest mtime_ns) of a file or of everything under a directory (git names
    an ignored directory, such as ``build/``, once)."""
    try:
        if not path.is_dir() or path.is_symlink():
            st = path.lstat()
            return 1, st.st_size, st.st_mtime_ns
        n = size = newest = 0
        for dirpath, dirnames, filenames in os.walk(path):
            for name in dirnames + filenames:
                st = os.lstat(os.path.join(dirpath, name))
                n, size, newest = n + 1, size + st.st_size, max(newest, st.st_mtime_ns)
        return n, size, newest
    except OSError:
        return None, None, None


def _is_controller(config) -> bool:
    return not hasattr(config, "workerinput")  # pytest-xdist workers have it


def pytest_sessionstart(session):
    if _is_controller(session.config):
        session.config._lfjc_checkout_before = checkout_state()


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    skipped = terminalreporter.stats.get("skipped", [])
    if os.environ.get("CI") == "true" and skipped:
        terminalreporter.write_line(
            f"CI: {len(skipped)} test(s) skipped; in CI every part of the suite must run", red=True)
    changed = getattr(config, "_lfjc_checkout_changed", None)
    if changed:
        terminalreporter.write_line(f"the run wrote into the checkout {CHECKOUT} ({len(changed)} paths): "
                                    + ", ".join(changed[:20]) + (" ..." if len(changed) > 20 else ""), red=True)


def pytest_sessionfinish(session, exitstatus):
    tr = session.config.pluginmanager.get_plugin("terminalreporter")
    if os.environ.get("CI") == "true" and tr is not None and tr.stats.get("skipped"):
        session.exitstatus = 1
    before = getattr(session.config, "_lfjc_checkout_before", None)
    if before is not None:
        after = checkout_state() or {}
        changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
        if changed:
            session.config._lfjc_checkout_changed = changed
            session.exitstatus = 1


# ---- tiers: a test that uses a session build is not in the fast tier -------------------------
BUILD_FIXTURES = {"project_root": "system", "built_project": "system", "harness_build_dir": "system",
                  "harness_binary": "system", "stm32_images": "arm", "pil_images": "arm"}


def pytest_collection_modifyitems(config, items):
    """Mark every test that needs one of the session's builds (directly or through another
    fixture) ``system`` or ``arm``, so that ``make check`` (the fast tier) never builds."""
    for item in items:
        for marker in sorted({BUILD_FIXTURES[f] for f in getattr(item, "fixturenames", ()) if f in BUILD_FIXTURES}):
            if item.get_closest_marker(marker) is None:
                item.add_marker(marker)


# ---- built once per session, in temporary directories --------------------------------------
def _need(*tools):
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.skip(f"needs {', '.join(missing)}")


def _lfjc(*args, cwd=None, timeout=900):
    p = subprocess.run([str(LFJC), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"lfjc {' '.join(args)}: {p.stderr}"
    return p


class _once:
    """Do a build once for the whole run, also when pytest-xdist runs the suite in several
    worker processes: the first to take the lock builds and leaves a stamp, the others wait
    and find it. ``where`` is shared by the workers (the parent of the session's base
    temporary directory under xdist)."""

    def __init__(self, where: Path, name: str):
        from lfjc.core.native import file_lock
        where.mkdir(parents=True, exist_ok=True)
        self.lock, self.stamp = file_lock(where / f".{name}.lock"), where / f".{name}.done"

    def __enter__(self):
        self.lock.__enter__()
        return self.stamp.exists()

    def __exit__(self, kind, exc, tb):
        if kind is None:
            self.stamp.touch()
        return self.lock.__exit__(kind, exc, tb)  # releases the lock


def _shared_dir(tmp_path_factory) -> Path:
    base = tmp_path_factory.getbasetemp()
    return base.parent / "shared" if os.environ.get("PYTEST_XDIST_WORKER") else base / "shared"


@pytest.fixture(scope="session")
def project_root(tmp_path_factory):
    """A project written by ``lfjc init`` in a temporary directory, nothing built yet; the
    fixtures below build into its ``build/`` (where ``lfjc build``, ``lfjc pil`` and
    ``lfjc flash`` run in it would build). One for the run, shared by xdist's workers."""
    shared = _shared_dir(tmp_path_factory)
    root = shared / "proj"
    with _once(shared, "init") as done:
        if not done:
            _lfjc("init", str(root))
    return root


@pytest.fixture(scope="session")
def built_project(project_root):
    """A project written by ``lfjc init`` in a temporary directory with its harness built
    (``build/fw/lfjc_fw``) once per session: tests that run ``lfjc run`` as a user would run
    it there (``cwd=built_project``) and never write into the checkout."""
    _need("cmake", "gcc")
    with _once(project_root.parent, "build") as done:
        if not done:
            _lfjc("build", cwd=project_root)
    assert (project_root / "build" / "fw" / "lfjc_fw").is_file()
    return project_root


@pytest.fixture(scope="session")
def harness_build_dir(built_project):
    """The harness's CMake build directory (``lfjc build``: every target, the C unit tests
    and the HIL test double included), built from the project's copy of ``generated_c/``
    (the checkout's, byte for byte)."""
    return built_project / "build" / "fw"


@pytest.fixture(scope="session")
def harness_binary(harness_build_dir):
    """``lfjc_fw`` of :func:`harness_build_dir`."""
    return harness_build_dir / "lfjc_fw"


@pytest.fixture(scope="session")
def stm32_images(project_root):
    """Every STM32F4 image (``lfjc.hardware.board.build_images``) in the project's
    ``build/stm32f4``; returns that directory."""
    from lfjc.hardware import board
    why = board.missing_tools(board.TOOLS)
    if why:
        pytest.skip(why)
    with _once(project_root.parent, "stm32"):
        return board.build_images(project_root / "build" / "stm32f4", project_root / "generated_c")


@pytest.fixture(scope="session")
def pil_images(project_root):
    """The six PIL images (``lfjc.studies.pil.build_images``) in the project's ``build/mcu``,
    where ``lfjc pil`` run in the project finds them up to date; returns that directory."""
    from lfjc.studies import pil
    why = pil.missing_tools()
    if why:
        pytest.skip(why)
    with _once(project_root.parent, "pil"):
        return pil.build_images(project_root / "build" / "mcu", project_root / "generated_c")


# ---- paced rig checks on a shared machine ---------------------------------------------------
STALL = "watchdog expired, access refused"   # the HIL test double's refusal after a missed reload


@pytest.fixture
def rig_check_retried(monkeypatch):
    """``lfjc rig check`` over the HIL test double paces real 1 ms cycles under SCHED_FIFO with
    a 50 ms watchdog. On a shared virtual machine the whole VM is sometimes descheduled for
    longer, the double's watchdog expires mid-check and the check ends (exit 16, "watchdog
    expired, access refused"), as it must on a real rig. A test of the check's verdicts runs
    such a check once more; the note goes to stderr. Any other outcome is the test's."""
    from lfjc.hardware import rig
    real = rig.check

    def check(*args, **kw):
        rc, report, err = real(*args, **kw)
        if rc == 16 and STALL in err:
            sys.stderr.write(f"note: the machine stalled the paced check ({err.strip()}); run once more\n")
            rc, report, err = real(*args, **kw)
        return rc, report, err
    monkeypatch.setattr(rig, "check", check)


# ---- a logged run's controller inputs (the exported FMUs and MEX functions are driven by it) --
def logged_controller_inputs(cfg, log, controller: str, reference: str, duration: float):
    """``lfjc simulate --sensor rig --log LOG``, read back: ``(t, y[n, 4], ref[n, 5], r)``, the
    measured positions and velocities, the reference with its derivatives (recomputed from
    the config: the log holds r only, at its 9 digits) and the log's r."""
    import numpy as np

    from lfjc import cli
    from lfjc.io.logs import read_log
    from lfjc.signals.reference import reference_samples
    assert cli.main(["simulate", "--controller", controller, "--reference", reference, "--sensor", "rig",
                     "--duration", str(duration), "--log", str(log)]) == 0
    d = read_log(log)
    y = np.column_stack([d["y_x_c"], d["y_x_jc"], d["y_v_c"], d["y_v_jc"]])
    r = cfg.reference
    return d["t"], y, reference_samples(reference, d["t"], r.frequency, r.amplitude, r.offset), d["r"]
