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
