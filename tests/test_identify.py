"""Identification: parameters of simulated logs with known perturbed plants are recovered,
the reported uncertainty covers the error with noise, bad logs get a one-line error."""

import pytest

from lfjc.cli import main
from lfjc.core.config import load_config
from lfjc.derive.lqr import build_lqr
from lfjc.studies.identify import FIT_PARAMS, identify, read_log
from lfjc.io.logs import LogError
from lfjc.io.logs import write_csv
from lfjc.sim.twin import TwinLoop

TRUE_FACTORS = {"K_s": 1.15, "m_jc": 0.9, "B_eq": 1.1, "B_eqjc": 1.4}


def _twin_log(cfg, path, duration, **twin):
    c = cfg.replace("twin", **{f"mismatch_{k}": v for k, v in TRUE_FACTORS.items()}, **twin)
    res = TwinLoop(c, build_lqr(cfg)).run("chirp", duration)
    write_csv(res, path)
    truth = {n: getattr(cfg.plant, n) * f for n, f in TRUE_FACTORS.items()}
    truth.update(coulomb_c=c.twin.coulomb_c, coulomb_jc=c.twin.coulomb_jc)
    return truth


@pytest.fixture(scope="module")
def clean_log(cfg, tmp_path_factory):
    path = tmp_path_factory.mktemp("id") / "clean.csv"
    return path, _twin_log(cfg, path, 3.0)


@pytest.fixture(scope="module")
def noisy_log(cfg, tmp_path_factory):
    path = tmp_path_factory.mktemp("id") / "noisy.csv"
    return path, _twin_log(cfg, path, 4.0, noise_std=5e-5, noise_seed=7)


@pytest.mark.slow
def test_noisy_log_error_lies_within_the_reported_uncertainty(cfg, noisy_log):
    path, truth = noisy_log
    ident = identify(cfg, read_log(path))
    assert ident.success, ident.status
    assert ident.sigma == pytest.approx(5e-5, rel=0.1)  # residual std = the noise std
    for n, v, s in zip(ident.names, ident.values, ident.std):
        assert 0 < s < 0.02 * abs(v), f"{n}: uncertainty {s} not informative"
        assert abs(v - truth[n]) < 3.5 * s, f"{n}: error {v - truth[n]:.3g} vs 1-sigma {s:.3g}"


@pytest.mark.slow
def test_coulomb_friction_is_fitted_when_enabled(cfg, tmp_path):
    path = tmp_path / "friction.csv"
    truth = _twin_log(cfg, path, 1.0, coulomb_c=0.4, coulomb_jc=0.1)
    start = cfg.replace("twin", coulomb_c=0.1, coulomb_jc=0.1)
    ident = identify(start, read_log(path), friction=True)
    assert ident.names[-2:] == ("coulomb_c", "coulomb_jc")
    for n, v in zip(ident.names, ident.values):
        assert abs(v / truth[n] - 1) < 0.02, f"{n}: identified {v}, true {truth[n]}"


@pytest.mark.slow
def test_noise_free_log_recovers_parameters_within_2_percent_into_a_loadable_config(cfg, clean_log, tmp_path,
                                                                                    capsys):
    path, truth = clean_log
    out = tmp_path / "identified.toml"
    assert main(["identify", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Solve_Succeeded" in text and "fit x_c  = 100.000 %" in text and "1-sigma" in text
    new = load_config(out)
    for n in FIT_PARAMS:
        v = getattr(new.plant, n)
        assert abs(v / truth[n] - 1) < 0.02, f"{n}: identified {v}, true {truth[n]}"
    # everything else is the starting config's
    assert new.lqr == cfg.lqr and new.two_loop == cfg.two_loop and new.agdi == cfg.agdi
    assert new.plant.M_c == cfg.plant.M_c and new.twin.mismatch_K_s == 1.0
    build_lqr(new)  # the controllers build from it


def _lines(path):
    return path.read_text().splitlines(keepends=True)


@pytest.mark.parametrize("damage, line, needle", [
    (lambda ls: ls[:500] + [ls[500].rstrip("\n")[:-3]], 501, "no line end"),  # cut in the last field
    (lambda ls: ls[:500] + [ls[500][:20] + "\n"], 501, "fields"),          # cut mid-line
    (lambda ls: ls[:10] + [ls[10].replace(",", ",abc", 1)] + ls[11:], 11, "not a number"),
    (lambda ls: ["time,r,x_c\n"] + ls[1:], 1, "header"),
    (lambda ls: ls[:300] + ls[301:], 301, "time step"),                     # a missing sample
    (lambda ls: ls[:50], 50, "samples"),                                    # too short
])
def test_bad_log_gets_one_line_naming_the_line_and_writes_nothing(clean_log, tmp_path, capsys, damage,
                                                                  line, needle):
    src, _ = clean_log
    bad = tmp_path / "bad.csv"
    bad.write_text("".join(damage(_lines(src))))
    out = tmp_path / "identified.toml"
    assert main(["identify", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"line {line}" in err and needle in err, err
    assert not out.exists()
    with pytest.raises(LogError):
        read_log(bad)


def _one_error_line(capsys):
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lfjc: error: "), cap.err
    return cap.out, lines[0]


@pytest.mark.slow
def test_non_convergence_is_one_line_exit_2_and_no_report(clean_log, tmp_path, capsys):
    path, _ = clean_log
    out = tmp_path / "identified.toml"
    assert main(["identify", str(path), "--out", str(out), "--max-iter", "1"]) == 2
    stdout, err = _one_error_line(capsys)
    assert "did not converge" in err and "Maximum_Iterations_Exceeded" in err, err
    assert stdout == "" and not out.exists()


def test_a_log_at_another_sample_period_than_the_config_is_refused(cfg, tmp_path, capsys):
    slow = cfg.replace("sampling", sample_rate=500.0)
    log = tmp_path / "slow.csv"
    write_csv(TwinLoop(slow, build_lqr(slow)).run("chirp", 0.6), log)
    out = tmp_path / "identified.toml"
    assert main(["identify", str(log), "--out", str(out)]) == 2
    _, err = _one_error_line(capsys)
    assert "T_s = 0.002 s" in err and "T_s = 0.001 s" in err, err
    assert not out.exists()


@pytest.mark.parametrize("out", ["", "/proc/lfjc-x.toml", "DIR", "x.csv"])
def test_the_output_path_is_checked_before_the_fit(clean_log, tmp_path, capsys, monkeypatch, out):
    import lfjc.studies.identify
    monkeypatch.setattr(lfjc.studies.identify, "identify", lambda *a, **k: pytest.fail("the fit ran"))
    path, _ = clean_log
    (tmp_path / "DIR").mkdir()
    target = str(tmp_path / out) if out in ("DIR", "x.csv") else out
    assert main(["identify", str(path), "--out", target]) == 2
    _one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["DIR"]


@pytest.mark.slow
def test_progress_is_reported_after_every_iteration_and_on_a_terminal_only(cfg, clean_log, tmp_path):
    import os
    import pty
    import subprocess
    import sys
    path, _ = clean_log
    seen = []
    ident = identify(cfg, read_log(path), progress=lambda k, cost: seen.append((k, cost)))
    assert [k for k, _ in seen] == list(range(ident.iterations + 1))  # iteration 0: the start
    assert seen[-1][1] < seen[0][1]
    # on a terminal: one line rewritten in place; through a pipe: nothing on stderr
    cmd = [sys.executable, "-m", "lfjc.cli", "identify", str(path), "--save-config"]
    master, slave = pty.openpty()
    p = subprocess.run(cmd + [str(tmp_path / "a.toml")], stdout=subprocess.DEVNULL, stderr=slave, timeout=300)
    os.close(slave)
    tty = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        tty += chunk
    os.close(master)
    assert p.returncode == 0
    text = tty.decode().replace("\r\n", "\n")  # the terminal's line end
    assert text.count("\n") == 1 and text.endswith("\n") and text.count("\r") == ident.iterations + 1, text
    assert f"iteration {ident.iterations} of at most 100" in text
    piped = subprocess.run(cmd + [str(tmp_path / "b.toml")], capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0 and piped.stderr == ""
