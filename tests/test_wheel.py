"""The package installs and works outside the checkout: build the wheel, install it into a fresh
virtual environment and run the commands from a temporary directory, as a user would.

How the environment is made, offline and in a few seconds:

* the wheel is built from a copy of the sources (``pip wheel --no-deps --no-build-isolation``
  with the setuptools and wheel of the test environment): building in the checkout itself
  would write ``build/`` and ``*.egg-info`` into it;
* the venv is created ``--without-pip`` and the wheel is installed into it by the running
  pip (``pip --python VENV install --no-deps --no-index WHEEL``);
* the third-party dependencies (casadi, numpy, ...) are not installed again: a ``.pth`` file in
  the new venv's site-packages appends the running environment's site-packages to
  ``sys.path``. Entries of a ``.pth`` file are only appended, and ``.pth`` files inside them
  are not run, so the editable install of the checkout (a ``.pth`` hook there) stays inactive:
  the test checks that ``lfjc`` is imported from the new venv. ``pip install --no-index
  --find-links`` would need wheels of every dependency, which an offline machine lacks.

Then it checks that nothing was written into the checkout or into the new site-packages.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import casadi
import pytest

import lfjc

CHECKOUT = Path(__file__).resolve().parent.parent
SOURCES = ("pyproject.toml", "README.md", "lfjc", "model", "derive", "codegen", "configs", "generated_c",
           "firmware_harness")
DATA = ("configs", "generated_c", "firmware_harness")

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                reason="lfjc build needs cmake and gcc: apt-get install cmake gcc")


def _snapshot(root: Path, skip=()) -> dict[str, tuple[int, int]]:
    """``{relative path: (size, mtime_ns)}`` of every file and directory under ``root``."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        rel = Path(dirpath).relative_to(root)
        dirnames[:] = [d for d in dirnames if (rel / d).as_posix() not in skip]
        for name in dirnames + filenames:
            st = (Path(dirpath) / name).lstat()
            out[(rel / name).as_posix()] = (st.st_size, st.st_mtime_ns)
    return out


def _diff(before: dict, after: dict) -> list[str]:
    return sorted({k for k in before.keys() | after.keys() if before.get(k) != after.get(k)})


def _tracked(folder: str) -> list[str]:
    """Files of ``folder`` under version control (a fresh clone: all of them)."""
    p = subprocess.run(["git", "-C", str(CHECKOUT), "ls-files", "--", folder], capture_output=True, text=True)
    if p.returncode != 0 or not p.stdout.strip():
        pytest.skip("the checkout is not a git work tree: the list of packaged files is unknown")
    return [f for f in p.stdout.splitlines() if (CHECKOUT / f).is_file()]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """``(lfjc executable, site-packages)`` of a fresh venv holding the wheel of the checkout."""
    pytest.importorskip("setuptools.build_meta")
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "build", "*.egg-info")
    for name in SOURCES:
        s = CHECKOUT / name
        if s.is_dir():
            shutil.copytree(s, src / name, ignore=ignore)
        else:
            shutil.copy2(s, src / name)
    pip = [sys.executable, "-m", "pip"]
    p = subprocess.run([*pip, "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(root / "dist"),
                        str(src)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    (wheel,) = (root / "dist").glob("lfjc_agdi-*.whl")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    p = subprocess.run([*pip, "--python", str(py), "install", "-q", "--no-deps", "--no-index", str(wheel)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    deps = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (site / "_lfjc_test_deps.pth").write_text("".join(f"{d}\n" for d in deps))
    return venv / "bin" / "lfjc", site


def _env():
    # Python may write its caches as it would for a user: none may land in site-packages.
    drop = ("PYTHONPATH", "VIRTUAL_ENV", "MPLBACKEND", "PYTHONDONTWRITEBYTECODE")
    return {k: v for k, v in os.environ.items() if k not in drop}


@pytest.mark.slow
def test_the_wheel_works_outside_the_checkout(installed, tmp_path):
    lfjc_exe, site = installed
    assert CHECKOUT not in tmp_path.resolve().parents
    py = lfjc_exe.parent / "python"
    where = subprocess.run([str(py), "-c", "import lfjc; print(lfjc.__file__)"], capture_output=True, text=True,
                           cwd=tmp_path, env=_env(), check=True).stdout.strip()
    assert Path(where).resolve().is_relative_to(site.resolve()), where

    # The packaged data is the checkout's, file for file.
    for folder in DATA:
        for rel in _tracked(folder):
            packaged = site / "lfjc" / rel
            assert packaged.is_file(), f"{rel} is not in the wheel"
            assert packaged.read_bytes() == (CHECKOUT / rel).read_bytes(), rel

    # Every module of every (sub)package is in the wheel (pyproject.toml lists the packages).
    for folder in ("lfjc", "model", "derive", "codegen"):
        for rel in _tracked(folder):
            if rel.endswith(".py"):
                installed_py = site / rel if folder == "lfjc" else site / "lfjc" / rel
                assert installed_py.is_file(), f"{rel} is not in the wheel: list its package in pyproject.toml"

    checkout_before = _snapshot(CHECKOUT, skip={".git", ".venv", ".pytest_cache"})
    site_before = _snapshot(site)

    def lfjc_cmd(*args, cwd, rc=0):
        p = subprocess.run([str(lfjc_exe), *args], capture_output=True, text=True, cwd=cwd, env=_env(),
                           timeout=600)
        assert p.returncode == rc, f"lfjc {' '.join(args)} exited {p.returncode}:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}"
        return p

    out = lfjc_cmd("--version", cwd=tmp_path).stdout
    assert out.strip() == f"lfjc {lfjc.__version__} (CasADi {casadi.__version__})"

    # No project here: the packaged config, read-only; codegen needs --out.
    lfjc_cmd("simulate", "--controller", "agdi", "--reference", "sine", "--duration", "0.3", "--out", "s.csv",
             cwd=tmp_path)
    assert len((tmp_path / "s.csv").read_text().splitlines()) > 100
    p = lfjc_cmd("codegen", cwd=tmp_path, rc=2)
    assert p.stderr.startswith("lfjc: error: no lfjc project here") and p.stderr.count("\n") == 1, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.csv", "s.csv.json"]

    # lfjc init writes a project; a second init into it is refused.
    lfjc_cmd("init", "proj", cwd=tmp_path)
    proj = tmp_path / "proj"
    assert {x.name for x in proj.iterdir()} == {"lfjc.toml", "README.md", ".gitignore", "configs", "generated_c",
                                                "firmware_harness"}
    p = lfjc_cmd("init", "proj", cwd=tmp_path, rc=2)
    assert "not empty" in p.stderr and p.stderr.count("\n") == 1, p.stderr

    # In the project: its own config and generated code.
    lfjc_cmd("simulate", "--controller", "lqr", "--reference", "square", "--duration", "0.3", "--out", "q.csv",
             cwd=proj)
    lfjc_cmd("codegen", "--check", cwd=proj)
    cfg = proj / "configs" / "lfjc_default.toml"
    cfg.write_text(cfg.read_text() + "# edited in the project\n")
    out = lfjc_cmd("codegen", cwd=proj).stdout
    assert str(proj / "generated_c") in out, out
    sha = hashlib.sha256(cfg.read_bytes()).hexdigest()
    api = (proj / "generated_c" / "lfjc_api.h").read_text()
    assert re.search(rf'LFJC_CONFIG_SHA256\s+"{sha}"', api), "codegen did not write the project's generated_c/"
    lfjc_cmd("build", cwd=proj)
    assert (proj / "build" / "fw" / "lfjc_fw").is_file()
    lfjc_cmd("run", "--daq", "sim", "--controller", "agdi", "--reference", "sine", "--duration", "0.3", "--fast",
             "--log", "r.csv", cwd=proj)
    assert len((proj / "r.csv").read_text().splitlines()) > 100

    assert _diff(checkout_before, _snapshot(CHECKOUT, skip={".git", ".venv", ".pytest_cache"})) == []
    assert _diff(site_before, _snapshot(site)) == []
