"""Nothing a user runs by the README writes into the repository: ``make demo``'s job
(``lfjc demo --out DIR``) run in a fresh clone leaves its ``git status`` clean. (That the
test suite itself writes nothing into the checkout is checked at the end of every session,
tests/conftest.py: ``checkout_state``.)"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from conftest import CHECKOUT, checkout_state

needs = pytest.mark.skipif(shutil.which("git") is None or shutil.which("cmake") is None
                           or shutil.which("gcc") is None or not (CHECKOUT / ".git").exists(),
                           reason="needs git, cmake, gcc and a git checkout")


def _git(repo: Path, *args) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True).stdout


def test_checkout_state_sees_a_write_into_an_ignored_directory(tmp_path):
    """The session's check (conftest.py) is not blind to what git ignores."""
    if shutil.which("git") is None:
        pytest.skip("needs git")
    repo = tmp_path / "r"
    repo.mkdir()
    _git(repo, "init", "-q")
    (repo / ".gitignore").write_text("build/\n")
    (repo / "build").mkdir()
    (repo / "build" / "a.o").write_text("1")
    before = checkout_state(repo)
    assert checkout_state(repo) == before
    (repo / "build" / "b.o").write_text("2")
    assert checkout_state(repo) != before
    after = checkout_state(repo)
    (repo / ".pytest_cache").mkdir()
    (repo / ".pytest_cache" / "x").write_text("tool cache")
    assert checkout_state(repo) == after


def _editable_venv(clone: Path, root: Path) -> Path:
    """A fresh venv (no pip of its own) with ``clone`` installed editable, as ``make venv``
    installs a checkout; the third-party packages are the running environment's (a ``.pth``
    file appends its site-packages, whose own editable hook of the checkout then stays
    inactive: tests/test_wheel.py). Returns its ``lfjc``."""
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    deps = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (site / "_lfjc_test_deps.pth").write_text("".join(f"{d}\n" for d in deps))  # setuptools too, for the build
    p = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                        "--no-build-isolation", "-e", str(clone)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return venv / "bin" / "lfjc"


@pytest.mark.slow
@pytest.mark.system
@needs
def test_demo_in_a_fresh_clone_leaves_git_status_clean(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(CHECKOUT), str(clone)], check=True)
    assert _git(clone, "status", "--porcelain") == ""
    lfjc = _editable_venv(clone, tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = subprocess.run([str(lfjc.with_name("python")), "-c", "import lfjc.model; print(lfjc.model.__file__)"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where).resolve().is_relative_to(clone.resolve()), where  # the clone's sources run
    out = tmp_path / "demo"
    p = subprocess.run([str(lfjc), "demo", "--out", str(out)], cwd=clone, env=env, capture_output=True, text=True,
                       timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    assert (out / "report.md").is_file()
    status = _git(clone, "status", "--porcelain")
    assert status == "", f"lfjc demo changed the clone:\n{status}"
