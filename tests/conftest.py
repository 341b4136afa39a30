"""Shared fixtures. In CI (``CI=true``) a skipped test fails the run: every part of the
suite is required there, and ``.ci/run`` installs what each part needs."""

from __future__ import annotations

import os

import pytest

from lfjc.core.config import DEFAULT_CONFIG, load_config


@pytest.fixture(scope="session")
def cfg():
    return load_config()


@pytest.fixture(scope="session")
def default_text():
    return DEFAULT_CONFIG.read_text()


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    skipped = terminalreporter.stats.get("skipped", [])
    if os.environ.get("CI") == "true" and skipped:
        terminalreporter.write_line(
            f"CI: {len(skipped)} test(s) skipped; in CI every part of the suite must run", red=True)


def pytest_sessionfinish(session, exitstatus):
    tr = session.config.pluginmanager.get_plugin("terminalreporter")
    if os.environ.get("CI") == "true" and tr is not None and tr.stats.get("skipped"):
        session.exitstatus = 1


@pytest.fixture(scope="session")
def built_project(tmp_path_factory):
    """A project written by ``lfjc init`` in a temporary directory with its harness built
    (``build/fw/lfjc_fw``) once per session: tests that run ``lfjc run`` as a user would run
    it there (``cwd=built_project``) and never write into the checkout."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    if shutil.which("cmake") is None or shutil.which("gcc") is None:
        pytest.skip("the harness needs cmake and gcc")
    lfjc = Path(sys.executable).with_name("lfjc")
    root = tmp_path_factory.mktemp("project") / "proj"
    for cmd in ([str(lfjc), "init", str(root)], [str(lfjc), "build"]):
        p = subprocess.run(cmd, cwd=root if cmd[-1] == "build" else None, capture_output=True, text=True,
                           timeout=900)
        assert p.returncode == 0, f"{' '.join(cmd)}: {p.stderr}"
    assert (root / "build" / "fw" / "lfjc_fw").is_file()
    return root
