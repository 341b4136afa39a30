"""Reliability: a generated corpus of malformed logs, configs and command lines
(``tests/malformed.py``). Every case must end with exit code 2, exactly one stderr line
starting ``lfjc: error:`` (containing the case's expected words), nothing on stdout, and no
file created. The CLI runs in-process (``lfjc.cli.main``); a sample runs as a subprocess."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import time

import pytest

from lfjc.cli import main
from lfjc.core.config import DEFAULT_CONFIG, MAX_DURATION_S, parse_config

sys.path.insert(0, os.path.dirname(__file__))
import malformed  # noqa: E402

MIN_CASES = 200


@pytest.fixture(scope="module")
def cases():
    return malformed.corpus(DEFAULT_CONFIG.read_text())


def _materialize(case, d):
    d.mkdir()
    for name, content in case.files.items():
        p = d / name
        if content is malformed.FIFO:
            os.mkfifo(p)
        elif content is malformed.DIR:
            p.mkdir()
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
    return [a.replace("{d}", str(d)) for a in case.argv]


def _tree(d):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def _run_inprocess(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse's own exits would be a failure of the promise
            rc = ("SystemExit", exc.code)
    return rc, out.getvalue(), err.getvalue()


def _problems(case, rc, out, err, before, after):
    lines = err.splitlines()
    why = []
    if rc != 2:
        why.append(f"exit {rc}")
    if len(lines) != 1 or not lines[0].startswith("lfjc: error: "):
        why.append(f"stderr {err[:300]!r}")
    elif case.needle and case.needle not in lines[0]:
        why.append(f"error line lacks {case.needle!r}: {lines[0][:300]!r}")
    if out:
        why.append(f"stdout {out[:200]!r}")
    if before != after:
        why.append(f"files created: {sorted(set(after) - set(before))}")
    return why


def test_corpus_is_large_and_names_are_unique(cases):
    names = [(c.kind, c.name) for c in cases]
    assert len(set(names)) == len(names), [n for n in names if names.count(n) > 1][:5]
    counts = {k: sum(c.kind == k for c in cases) for k in ("log", "config", "cli")}
    print(f"\nmalformed corpus: {len(cases)} cases ({counts})")
    assert len(cases) >= MIN_CASES and min(counts.values()) >= 40, counts


def test_the_undamaged_inputs_are_accepted(tmp_path, capsys):
    """The corpus damages valid inputs: the valid ones must pass, or the corpus proves nothing."""
    from lfjc.studies.identify import read_log as read_id_log
    from lfjc.io.logs import log_metrics, read_log

    text = DEFAULT_CONFIG.read_text()
    parse_config(text)
    for s, k, v, _ in malformed.bound_violations()[:4]:
        assert malformed.edit_config(text, s, k, None) != text
    log = tmp_path / "ok.csv"
    log.write_text("".join(malformed.valid_log_lines()))
    log_metrics(read_log(log))
    read_id_log(log)
    assert main(["analyze", str(log), "--json", "--plot", str(tmp_path / "ok.png")]) == 0
    capsys.readouterr()


@pytest.mark.slow
def test_every_malformed_input_gives_one_line_exit_2_and_writes_nothing(cases, tmp_path):
    t0 = time.perf_counter()
    failures = []
    for i, case in enumerate(cases):
        d = tmp_path / f"c{i:04d}"
        argv = _materialize(case, d)
        before = _tree(d)
        try:
            rc, out, err = _run_inprocess(argv)
        except Exception as exc:  # noqa: BLE001 - a traceback is the failure being tested for
            failures.append(f"{case.kind}/{case.name}: raised {type(exc).__name__}: {exc}")
            continue
        why = _problems(case, rc, out, err, before, _tree(d))
        if why:
            failures.append(f"{case.kind}/{case.name}: " + "; ".join(why))
    wall = time.perf_counter() - t0
    ok = len(cases) - len(failures)
    print(f"\nmalformed corpus: {ok} of {len(cases)} cases give exit 2, one line, no file ({wall:.1f} s)")
    assert not failures, f"{len(failures)} of {len(cases)} cases broke the promise:\n" + "\n".join(failures[:40])


SUBPROCESS_SAMPLE = ("analyze/fifo", "identify/dev_zero", "identify/period_2ms", "simulate/offset=1e300",
                     "codegen/rk4_substeps=1e9", "compare/out_proc", "identify/out_proc")


@pytest.mark.slow
def test_a_sample_behaves_the_same_in_a_real_process(cases, tmp_path):
    by_name = {c.name: c for c in cases}
    for i, name in enumerate(SUBPROCESS_SAMPLE):
        case = by_name[name]
        d = tmp_path / f"s{i}"
        argv = _materialize(case, d)
        before = _tree(d)
        p = subprocess.run([sys.executable, "-m", "lfjc.cli", *argv], capture_output=True, text=True,
                           timeout=120, stdin=subprocess.DEVNULL)
        assert not _problems(case, p.returncode, p.stdout, p.stderr, before, _tree(d)), (name, p.stderr)
        assert "Traceback" not in p.stderr


def test_duration_budget_matches_the_cli_limit():
    from lfjc.cli import MAX_DURATION_S as cli_max
    assert cli_max == MAX_DURATION_S
