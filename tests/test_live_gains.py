"""Live gains (issue 15.6): ``lfjc run --gains FILE.toml`` runs the generated law's runtime-gain
entry points; a run with gains equals a rebuild whose config gives the same gains, and gains
for another controller or structure are refused."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lfjc.hardware import harness
from lfjc.codegen import generate
from lfjc.codegen.tree import write_tree
from lfjc.core.config import load_config
from lfjc.derive import build_controller
from lfjc.io.logs import read_log

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                reason="firmware tests need cmake and gcc")

EDITS = (("position_budget = 0.0091743 ", "position_budget = 0.012 "),  # [lqr]: other Bryson gains
         ("w = 1.9229 ", "w = 1.5 "))                              # [two_loop]: gdi/agdi weight


@pytest.fixture(scope="module")
def builds(tmp_path_factory, default_text, harness_binary):
    """``base``: the session's harness (conftest.py); ``rebuilt``: the harness built here from a
    tree generated from the edited config (only what these tests run: no C unit tests)."""
    root = tmp_path_factory.mktemp("gains")
    text = default_text
    for a, b in EDITS:
        assert a in text, a
        text = text.replace(a, b)
    cfg_path = root / "edited.toml"
    cfg_path.write_text(text)
    edited = load_config(cfg_path)
    write_tree(generate(edited), root / "gen")
    return {"base": harness_binary,
            "rebuilt": harness.build(build_dir=root / "fw_rebuilt", generated_dir=root / "gen",
                                     extra_args=("-DBUILD_TESTING=OFF",)),
            "edited": edited, "root": root, "project": harness_binary.parent.parent.parent}


def _run(binary, log, ctrl, *extra):
    p = subprocess.run([str(binary), "--daq", "sim", "--controller", ctrl, "--reference", "square",
                        "--duration", "5", "--log", str(log), "--fast", "--log-precision", "full", *extra],
                       capture_output=True, text=True, timeout=120)
    return p


def _gains_toml(path, law, **extra):
    lines = [f"{k} = {v!r}" for k, v in extra.items()]
    lines += [f"{n} = {float(v)!r}" for n, v in zip(law.param_names, law.p)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("ctrl", ("lqr", "agdi"))
@pytest.mark.slow
def test_run_with_gains_equals_a_rebuild_with_those_gains(cfg, builds, tmp_path, ctrl):
    law_new = build_controller(ctrl, builds["edited"])
    law_old = build_controller(ctrl, cfg)
    assert not np.allclose(law_new.p, law_old.p)  # the edit changes the gains
    toml = _gains_toml(tmp_path / "g.toml", law_new)
    text, values = harness.gains_file_text(toml, law_old, harness.structure_sha256(ctrl))
    flat = tmp_path / "g.txt"
    flat.write_text(text)
    a, b, c = tmp_path / "gains.csv", tmp_path / "rebuilt.csv", tmp_path / "base.csv"
    for binary, log, extra in ((builds["base"], a, ("--gains", str(flat))), (builds["rebuilt"], b, ()),
                               (builds["base"], c, ())):
        p = _run(binary, log, ctrl, *extra)
        assert p.returncode == 0, p.stderr
    ra, rb, rc = read_log(a), read_log(b), read_log(c)
    for k in ("y_x_c", "y_x_jc", "y_v_c", "y_v_jc", "u"):
        d = np.abs(ra[k] - rb[k]).max()
        assert d <= 1e-12 * max(1.0, np.abs(rb[k]).max()), f"{ctrl} {k}: gains vs rebuild differ by {d:.3g}"
    assert np.abs(ra["u"] - rc["u"]).max() > 1e-3  # and the gains did change the run
    side = json.loads((tmp_path / "gains.csv.json").read_text())
    assert side["gains"] == pytest.approx(values, rel=0, abs=0) and list(side["gains"]) == list(law_old.param_names)
    assert side["structure_sha256"] == harness.structure_sha256(ctrl)
    assert json.loads((tmp_path / "base.csv.json").read_text())["gains"] is None


def test_structure_hash_ignores_gains_and_names_the_structure(cfg, builds):
    root = builds["root"]
    for ctrl in ("lqr", "gdi", "agdi", "lqi"):
        # the edit changed gains only: same structure
        assert harness.structure_sha256(ctrl, root / "gen") == harness.structure_sha256(ctrl)
    assert len({harness.structure_sha256(c) for c in ("lqr", "gdi", "agdi", "lqi")}) == 4


def _lfjc(*args, cwd):
    """``lfjc`` run in a project (``cwd``), as a user runs it."""
    return subprocess.run([sys.executable, "-m", "lfjc.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("content,needle", [
    ('controller = "gdi"\nK_xc = 1.0\n', "gains for controller 'gdi'"),
    ('structure_sha256 = "' + "0" * 64 + '"\nK_xc = 1.0\n', "another structure"),
    ("c1 = 1.0\n", "'c1' is not a gain of lqr"),
    ('K_xc = "a"\n', "expected a finite number"),
    ("K_xc = nan\n", "expected a finite number"),
    ("K_xc = \n", "not valid TOML"),
])
@pytest.mark.slow
def test_lfjc_run_refuses_gains_of_another_law(built_project, tmp_path, content, needle):
    g = tmp_path / "g.toml"
    g.write_text(content)
    log = tmp_path / "x.csv"
    p = _lfjc("run", "--daq", "sim", "--controller", "lqr", "--reference", "square", "--duration", "1",
              "--log", str(log), "--fast", "--gains", str(g), cwd=built_project)
    assert p.returncode == 2 and needle in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not log.exists()


def test_lfjc_fw_refuses_a_gains_file_for_another_structure(builds, tmp_path):
    law = build_controller("lqr", builds["edited"])
    good, _ = harness.gains_file_text(_gains_toml(tmp_path / "g.toml", law), law, harness.structure_sha256("lqr"))
    for text, needle in ((good.replace(harness.structure_sha256("lqr"), "f" * 64), "another structure"),
                         (good.replace("controller lqr", "controller gdi"), "gains for controller"),
                         (good.replace("gain K_xjc", "gain K_xi"), "gain 2 is 'K_xi'"),
                         ("\n".join(good.splitlines()[:-1]) + "\n", f"{law.n_p - 1} gains, lqr has {law.n_p}"),
                         (good + "gain K_vjc 1.0\n", f"more than the {law.n_p} gains")):
        f = tmp_path / "g.txt"
        f.write_text(text)
        log = tmp_path / "x.csv"
        p = _run(builds["base"], log, "lqr", "--gains", str(f))
        assert p.returncode == 2 and needle in p.stderr, (needle, p.stderr)
        assert not log.exists()


def _wait_started(log, proc, timeout=60):
    """Until the harness has created its temporary log (its SIGUSR1 handler is installed
    before that), then half a second more."""
    import time
    deadline = time.monotonic() + timeout
    while not list(log.parent.glob(log.name + ".tmp.*")):
        assert proc.poll() is None and time.monotonic() < deadline, "the harness did not start"
        time.sleep(0.01)
    time.sleep(0.5)


def _start_lqr_with_gains(binary, log, gains, duration):
    """A paced LQR square run of ``binary`` with the gains file ``gains`` (overrun limits off: a
    loaded machine skips periods instead of stopping), its stderr a pipe."""
    return subprocess.Popen([str(binary), "--daq", "sim", "--controller", "lqr", "--reference", "square",
                             "--duration", str(duration), "--log", str(log), "--gains", str(gains),
                             "--max-consecutive-overruns", "0", "--max-overruns", "0"],
                            stderr=subprocess.PIPE, text=True)


def _wait_json(path, proc, timeout=60):
    proc.wait(timeout=timeout)
    return json.loads(path.read_text())


@pytest.mark.slow
def test_sigusr1_reloads_the_gains_between_samples_and_a_bad_file_keeps_them(builds, tmp_path):
    import signal
    import time
    law = build_controller("lqr", builds["edited"])
    old = build_controller("lqr", load_config())
    s = harness.structure_sha256("lqr")
    text_a, _ = harness.gains_file_text(_gains_toml(tmp_path / "a.toml", old), old, s)
    text_b, values_b = harness.gains_file_text(_gains_toml(tmp_path / "b.toml", law), old, s)
    flat = tmp_path / "g.txt"
    flat.write_text(text_a)
    log = tmp_path / "r.csv"
    proc = _start_lqr_with_gains(builds["base"], log, flat, 3)
    _wait_started(log, proc)
    (tmp_path / "g.new").write_text(text_b)
    (tmp_path / "g.new").rename(flat)
    proc.send_signal(signal.SIGUSR1)
    time.sleep(0.5)
    flat.write_text("lfjc_fw_gains 1\ncontroller gdi\n")
    proc.send_signal(signal.SIGUSR1)
    side = _wait_json(tmp_path / "r.csv.json", proc)
    err = proc.stderr.read()
    assert proc.returncode == 0, err
    assert side["gains_reloads"] == 1 and side["gains_reload_errors"] == 1 and "reload" in err
    assert side["gains"] == values_b
    k = side["last_reload_step"]
    assert 0 < k < 2700
    # before the reload the gains are the config's: the rows are those of a run without
    # --gains (compared when neither paced run skipped a period, so that the rows align)
    p = _run(builds["base"], tmp_path / "plain.csv", "lqr")
    assert p.returncode == 0, p.stderr
    plain, run = read_log(tmp_path / "plain.csv"), read_log(log)
    if side["skipped_periods"] == 0:
        # The runtime-gain step (gains as parameters) and the fixed one (gains folded into the
        # expressions by CasADi) evaluate the same sums in another order: they agree to
        # rounding in a sample (n eps sum|K_i x_i| < 1e-12 V), which the closed loop carries
        # on (5e-9 V measured after 2.7 s); 1e-6 V bounds that with a wide margin and stays far
        # below the change the reloaded gains make (above 1e-3 V).
        n = min(k, run["t"].size)
        assert np.max(np.abs(run["u"][:n] - plain["u"][:n])) <= 1e-6
        assert np.max(np.abs(run["u"][k:k + 500] - plain["u"][k:k + 500])) > 1e-3


@pytest.mark.slow
def test_a_reload_that_blocks_never_stalls_the_loop(builds, tmp_path):
    """The file is read outside the loop thread: a gains file that blocks its reader (a FIFO
    nobody writes, as a hung network mount would) leaves the run sampling to its end at its
    own pace; the abandoned read is reported as a refusal and the first gains stay. Read in
    the loop thread, this run would never end."""
    import os
    import signal
    law = build_controller("lqr", load_config())
    text, values = harness.gains_file_text(_gains_toml(tmp_path / "a.toml", law), law,
                                           harness.structure_sha256("lqr"))
    flat = tmp_path / "g.txt"
    flat.write_text(text)
    log = tmp_path / "r.csv"
    proc = _start_lqr_with_gains(builds["base"], log, flat, 2)
    try:
        _wait_started(log, proc)
        flat.unlink()
        os.mkfifo(flat)
        proc.send_signal(signal.SIGUSR1)
        side = _wait_json(tmp_path / "r.csv.json", proc, timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert proc.returncode == 0, err
    assert side["gains_reloads"] == 0 and side["gains_reload_errors"] == 1, side
    assert "had not ended when the run did" in err
    assert side["gains"] == values
    # every period of the 2 s ran: sampled, or skipped after an overrun of a loaded machine
    assert read_log(log)["t"].size + side["skipped_periods"] == 2000, side


@pytest.mark.slow
def test_lfjc_run_forwards_sigusr1_after_reading_the_toml_again(builds, tmp_path):
    import signal
    p = _lfjc("build", cwd=builds["project"])
    assert p.returncode == 0, p.stderr
    law = build_controller("lqr", builds["edited"])
    toml = tmp_path / "g.toml"
    toml.write_text("K_xc = 6000.0\n")
    log = tmp_path / "r.csv"
    proc = subprocess.Popen([sys.executable, "-m", "lfjc.cli", "run", "--daq", "sim", "--controller", "lqr",
                             "--reference", "square", "--duration", "3", "--log", str(log), "--gains", str(toml),
                             "--max-consecutive-overruns", "0", "--max-overruns", "0"],
                            stderr=subprocess.PIPE, text=True, cwd=builds["project"])
    _wait_started(log, proc)
    _gains_toml(toml, law)
    proc.send_signal(signal.SIGUSR1)
    side = _wait_json(tmp_path / "r.csv.json", proc)
    assert proc.returncode == 0, proc.stderr.read()
    assert side["gains_reloads"] == 1
    assert side["gains"] == dict(zip(law.param_names, (float(v) for v in law.p)))
