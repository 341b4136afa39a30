"""The promise of the README ("Usage") for every parser: bad input (arguments, configs,
overlays, scenarios, live gains, logs) ends with exit code 2, one line ``lfjc: error: ...`` on
stderr and nothing written. Stated once (:func:`_breaks_promise`) and tried on generated
inputs (Hypothesis) and on the cases an independent corpus found."""

from __future__ import annotations

import io
import os
import re
import signal
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lfjc.cli import main
from lfjc.core.config import DEFAULT_CONFIG, PROJECT_ROOT, load_config
from lfjc.core.errors import MAX_TOKEN, one_line
from lfjc.derive import build_controller
from lfjc.hardware import harness

sys.path.insert(0, os.path.dirname(__file__))
import malformed  # noqa: E402

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
SIM = ["simulate", "--controller", "lqr", "--reference", "sine", "--duration", "0.5"]
RUN = ["run", "--daq", "sim", "--controller", "lqr", "--reference", "square", "--duration", "1", "--fast"]


def _tree(d: Path):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def _breaks_promise(argv, d: Path, capsys) -> list[str]:
    """What is wrong with ``lfjc argv`` (run in-process) as bad input: anything but exit 2,
    exactly one stderr line ``lfjc: error: ...`` without control characters, no stdout and
    no new file in ``d``."""
    before = _tree(d)
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    why = []
    if rc != 2:
        why.append(f"exit {rc}")
    lines = err.split("\n")
    if len(lines) != 2 or lines[1] != "" or not lines[0].startswith("lfjc: error: "):
        why.append(f"stderr {err[:400]!r}")
    elif re.search(r"[\x00-\x1f\x7f]", lines[0]):
        why.append(f"control character in {lines[0][:200]!r}")
    if out:
        why.append(f"stdout {out[:200]!r}")
    if _tree(d) != before:
        why.append(f"files written: {sorted(set(_tree(d)) - set(before))}")
    return why


def _error_line(capsys) -> str:
    return capsys.readouterr().err.strip()


# --- generated bad values in every TOML input -----------------------------------------------

def _huge_int(n_digits):
    return "1" + "0" * (n_digits - 1)


BAD_VALUES = st.one_of(
    st.integers(310, 4300).map(_huge_int),                     # an integer beyond the double range
    st.integers(4301, 8000).map(_huge_int),                    # beyond Python's int-str limit
    st.integers(900, 3000).map(lambda n: "[" * n + "]" * n),   # arrays nested deep
    st.integers(900, 3000).map(lambda n: "{a = " * n + "1" + "}" * n),  # inline tables nested deep
    st.sampled_from(["nan", "inf", "-inf", '"x"', "true", "[1.0]", "{}"]),
)
TOML_INPUTS = {
    # kind: (file text with the bad value, argv with {f} the file and {d} the case's directory)
    "config": (lambda v: DEFAULT_CONFIG.read_text().replace("K_s = 363.0", f"K_s = {v}", 1),
               SIM + ["--config", "{f}", "--log", "{d}/o.csv"]),
    "scenario": (lambda v: f'[scenario]\nname = "s"\n[mismatch]\nK_s = {v}\n',
                 SIM + ["--scenario", "{f}", "--log", "{d}/o.csv"]),
    "twin_overlay": (lambda v: f"[twin]\ncoulomb_c = {v}\n",
                     ["montecarlo", "--twin", "{f}", "--runs", "2", "--out", "{d}/mc"]),
    "agdi_overlay": (lambda v: f"[agdi]\neta_o = {v}\n", ["ablation", "--overlay", "{f}", "--quick", "--out", "{d}/ab"]),
    "gains": (lambda v: f"K_xc = {v}\n", RUN + ["--gains", "{f}", "--log", "{d}/x.csv"]),
}


@pytest.mark.parametrize("kind", sorted(TOML_INPUTS))
@SETTINGS
@given(value=BAD_VALUES)
@pytest.mark.slow
def test_a_bad_value_in_any_toml_input_gives_one_line_exit_2_and_writes_nothing(kind, value, tmp_path_factory,
                                                                                capsys):
    d = tmp_path_factory.mktemp(kind)
    text, argv = TOML_INPUTS[kind]
    f = d / "in.toml"
    f.write_text(text(value))
    why = _breaks_promise([a.replace("{f}", str(f)).replace("{d}", str(d)) for a in argv], d, capsys)
    assert not why, (kind, value[:60], why)


@SETTINGS
@given(name=st.text(st.characters(blacklist_characters="/\x00", blacklist_categories=("Cs",)), min_size=1,
                    max_size=300))
def test_a_path_of_any_characters_is_echoed_on_one_readable_line(name, tmp_path_factory, capsys):
    d = tmp_path_factory.mktemp("path")
    try:
        os.fsencode(name)
    except UnicodeEncodeError:
        return
    if len(os.fsencode(name)) > 255:
        return
    why = _breaks_promise(SIM + ["--config", d / name, "--log", d / "o.csv"], d, capsys)
    assert not why, (name[:60], why)


@given(st.text(max_size=3000))
@pytest.mark.slow
def test_one_line_escapes_control_characters_cuts_long_values_and_is_idempotent(text):
    s = one_line(text)
    assert not re.search(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]", s)
    assert all(len(tok) <= MAX_TOKEN for tok in s.split())
    assert one_line(s) == s


def test_a_line_feed_in_a_path_and_a_long_number_stay_on_one_line(tmp_path, capsys):
    assert not _breaks_promise(SIM + ["--config", tmp_path / "a\nb.toml", "--log", tmp_path / "o.csv"],
                               tmp_path, capsys)
    main(SIM + ["--config", str(tmp_path / "a\nb.toml"), "--log", str(tmp_path / "o.csv")])
    assert "a\\nb.toml: no such file" in _error_line(capsys)
    f = tmp_path / "c.toml"
    f.write_text(DEFAULT_CONFIG.read_text().replace("K_s = 363.0", "K_s = " + _huge_int(400), 1))
    main(SIM + ["--config", str(f), "--log", str(tmp_path / "o.csv")])
    line = _error_line(capsys)
    assert "[plant].K_s: beyond the double range" in line and "..." in line and len(line) < 2 * MAX_TOKEN + 100, line


# --- the corpus's tracebacks, one by one ----------------------------------------------------

@pytest.mark.parametrize("value,needle", [
    (_huge_int(400), "beyond the double range"),
    (_huge_int(5000), "more than 4300 digits"),
    ("[" * 3000 + "]" * 3000, "nested too deep"),
])
@pytest.mark.slow
def test_toml_values_that_raised_are_one_line_in_configs_overlays_scenarios_and_gains(tmp_path, capsys, value,
                                                                                      needle):
    for kind, (text, argv) in TOML_INPUTS.items():
        d = tmp_path / kind
        d.mkdir()
        f = d / "in.toml"
        f.write_text(text(value))
        argv = [a.replace("{f}", str(f)).replace("{d}", str(d)) for a in argv]
        assert not _breaks_promise(argv, d, capsys), kind
        main(argv)
        line = _error_line(capsys)
        assert needle in line or (kind == "gains" and "expected a finite number" in line), (kind, line)


def _mat(d: dict) -> bytes:
    import scipy.io as sio
    f = io.BytesIO()
    sio.savemat(f, d)
    return f.getvalue()


T = np.arange(50) * 1e-3
Z = np.zeros(50)


def _structure(signals) -> bytes:
    return _mat({"S": {"time": T[:, None], "signals": signals}})


MAT_CASES = {
    "empty_0x5_only": (_mat({"data": np.zeros((0, 5))}), "no variables"),
    "t_0x0": (_mat({"t": np.zeros((0, 0)), "r": Z, "x_c": Z, "x_jc": Z, "u": Z}), "no named t"),
    "signals_numeric": (_structure(np.zeros(3)), "S.signals is not a structure with values"),
    "signals_without_values": (_structure({"label": "r"}), "S.signals is not a structure with values"),
    "values_4d": (_structure({"values": np.zeros((50, 1, 1, 2)), "label": "r"}), "values is 4-D"),
    "values_empty": (_structure({"values": np.zeros((0, 0)), "label": "r"}), "values is empty"),
}


@pytest.mark.parametrize("name", sorted(MAT_CASES))
def test_damaged_mat_structures_give_one_line(tmp_path, capsys, name):
    content, needle = MAT_CASES[name]
    f = tmp_path / "in.mat"
    f.write_bytes(content)
    for argv in (["analyze", f], ["analyze", f, "--columns", "r=S:1,x_c=S:1,x_jc=S:1,u=S:1"],
                 ["identify", f, "--save-config", tmp_path / "id.toml"]):
        assert not _breaks_promise(argv, tmp_path, capsys), (name, argv)
    main(["analyze", str(f)])
    line = _error_line(capsys)
    assert needle in line or (name == "empty_0x5_only" and "no named" in line), line


def _zlib_bomb(n_doubles: int) -> bytes:
    """A MATLAB v7 file of one compressed double vector of ``n_doubles`` zeros (a few hundred
    kB that inflate to 8 bytes each)."""
    mat = struct.pack("<II", 6, 8) + struct.pack("<II", 6, 0)            # array flags: double
    mat += struct.pack("<II", 5, 8) + struct.pack("<ii", n_doubles, 1)   # dimensions
    mat += struct.pack("<HH", 1, 1) + b"x\0\0\0"                          # name "x" (small element)
    mat += struct.pack("<II", 9, 8 * n_doubles)                          # the real part
    head = struct.pack("<II", 14, len(mat) + 8 * n_doubles) + mat
    c = zlib.compressobj(9)
    body = c.compress(head)
    chunk = bytes(1 << 20)
    left = 8 * n_doubles
    while left:
        body += c.compress(chunk[:min(left, len(chunk))])
        left -= min(left, len(chunk))
    body += c.flush()
    header = b"MATLAB 5.0 MAT-file, written by a test".ljust(116, b" ") + bytes(8) + struct.pack("<H", 0x0100) + b"IM"
    return header + struct.pack("<II", 15, len(body)) + body


@pytest.mark.slow
def test_a_mat_zlib_bomb_is_refused_before_it_is_inflated(tmp_path, capsys):
    import tracemalloc

    from lfjc.io.logs import MAX_MAT_BYTES
    f = tmp_path / "bomb.mat"
    f.write_bytes(_zlib_bomb(MAX_MAT_BYTES // 8 + (1 << 20)))   # 264 MiB inflated
    assert f.stat().st_size < 2 << 20
    tracemalloc.start()
    try:
        assert not _breaks_promise(["analyze", f], tmp_path, capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    main(["analyze", str(f)])
    assert "MiB once inflated" in _error_line(capsys)
    assert peak < 64 << 20, f"{peak / 2**20:.0f} MiB allocated"
    small = tmp_path / "small.mat"   # the walk reads a compressed element it does not refuse as scipy does
    small.write_bytes(_zlib_bomb(1000))
    main(["analyze", str(small)])
    assert "no named" in _error_line(capsys)


@pytest.mark.parametrize("argv", [
    ["montecarlo", "--seed", "-1", "--runs", "2", "--out", "{d}/mc"],
    ["tune", "--controller", "lqr", "--robust", "2", "--seed", "-1", "--save-config", "{d}/t.toml"],
    ["montecarlo", "--seed", "1" + "0" * 30, "--runs", "2", "--out", "{d}/mc"],
])
def test_a_negative_or_huge_seed_is_refused(tmp_path, capsys, argv):
    argv = [a.replace("{d}", str(tmp_path)) for a in argv]
    assert not _breaks_promise(argv, tmp_path, capsys)
    main(argv)
    assert "--seed must be a whole number" in _error_line(capsys)


def test_amplitude_is_reported_with_all_its_digits(tmp_path, capsys):
    main(SIM + ["--amplitude", "0.3000001", "--log", str(tmp_path / "o.csv")])
    assert "--amplitude 0.3000001:" in _error_line(capsys)
    main(SIM + ["--duration", "3601", "--log", str(tmp_path / "o.csv")])
    assert "--duration" in _error_line(capsys)


# --- live gains: the config's bounds and rules ----------------------------------------------

@pytest.fixture(scope="module")
def laws(cfg):
    return {c: build_controller(c, cfg) for c in ("lqr", "lqi", "gdi", "agdi")}


GAINS_REFUSED = [
    ("gdi", "c1 = -100\n", "[two_loop].c1 = -100.0: at or below 0"),
    ("agdi", "C_hat_max_o = 1e300\n", "[agdi].C_hat_max_o = 1e+300: above 1000"),
    ("agdi", "C_hat0_o = 3.0\n", "[agdi].C_hat0_o: must not exceed C_hat_max_o = 2.5141, got 3.0"),
    ("gdi", "prefilter_position_factor = 7\n", "[two_loop].prefilter_position_factor = 7.0: must be in (0, 5)"),
    ("lqr", "K_xc = -1e6\n", "K_xc = -1000000.0: the lqr loop on the sampled plant with one sample of delay"),
    ("lqi", "K_xi = -1e4\n", "K_xi = -10000.0: the lqi loop"),
    ("lqr", "K_xc = 1e300\n", "K_xc = 1e+300: the lqr loop on the sampled plant"),
]


@pytest.mark.parametrize("ctrl,text,needle", GAINS_REFUSED)
def test_live_gains_obey_the_configs_bounds_and_rules(cfg, laws, tmp_path, ctrl, text, needle):
    g = tmp_path / "g.toml"
    g.write_text(text)
    with pytest.raises(ValueError) as exc:
        harness.gains_file_text(g, laws[ctrl], harness.structure_sha256(ctrl), cfg)
    assert needle in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_live_gains_within_the_rules_are_taken(cfg, laws, tmp_path):
    g = tmp_path / "g.toml"
    for ctrl, text in (("lqr", "K_xc = 6000.0\n"), ("gdi", "c1 = 150.0\n"), ("agdi", "C_hat0_o = 1.0\n")):
        g.write_text(text)
        _, values = harness.gains_file_text(g, laws[ctrl], harness.structure_sha256(ctrl), cfg)
        name, value = text.split(" = ")
        assert values[name] == float(value)


@pytest.mark.parametrize("ctrl,text,needle", GAINS_REFUSED[:1] + GAINS_REFUSED[4:5])
def test_lfjc_run_refuses_gains_outside_the_rules_with_one_line(tmp_path, capsys, ctrl, text, needle):
    g = tmp_path / "g.toml"
    g.write_text(text)
    argv = ["run", "--daq", "sim", "--controller", ctrl, "--reference", "square", "--duration", "1", "--fast",
            "--gains", g, "--log", tmp_path / "x.csv"]
    assert not _breaks_promise(argv, tmp_path, capsys)
    main([str(a) for a in argv])
    assert needle in _error_line(capsys)


def _with_alarm(fn, seconds=20):
    def fail(signum, frame):
        raise TimeoutError("blocked")
    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        return fn()
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_the_gains_file_is_a_capped_regular_file_and_every_error_is_one_value_error(cfg, laws, tmp_path):
    import time
    law, s = laws["lqr"], harness.structure_sha256("lqr")
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    (tmp_path / "zero.toml").symlink_to("/dev/zero")
    big = tmp_path / "big.toml"
    big.write_text("K_xc = 1.0\n" + "# padding\n" * 7000)
    deep = tmp_path / "deep.toml"
    deep.write_text("K_xc = " + "[" * 3000 + "]" * 3000 + "\n")
    digits = tmp_path / "digits.toml"
    digits.write_text("K_xc = " + _huge_int(400) + "\n")
    cases = [(fifo, "not a regular file"), (tmp_path / "zero.toml", "not a regular file"),
             (big, f"more than a gains file's {harness.MAX_GAINS_BYTES} bytes"), (deep, "nested too deep"),
             (digits, "expected a finite number"), (tmp_path / "none.toml", "no such file"), (tmp_path, "directory")]
    for path, needle in cases:
        t0 = time.perf_counter()
        with pytest.raises(ValueError) as exc:
            _with_alarm(lambda: harness.gains_file_text(path, law, s, cfg))
        msg = str(exc.value)
        assert needle in msg and "\n" not in msg and msg.startswith("--gains: "), msg
        assert time.perf_counter() - t0 < 5.0


def test_a_bad_reload_keeps_the_old_gains_with_one_note(cfg, laws, tmp_path, capfd):
    law, s = laws["lqr"], harness.structure_sha256("lqr")
    g = tmp_path / "g.toml"
    flat = []

    def on_reload():
        flat.append(harness.gains_file_text(g, law, s, cfg)[0])
    for content in ("K_xc = " + _huge_int(400) + "\n", "K_xc = " + "[" * 3000 + "]" * 3000 + "\n", None):
        if g.exists() or g.is_symlink():
            g.unlink()
        if content is None:
            g.symlink_to("/dev/zero")
        else:
            g.write_text(content)
        capfd.readouterr()
        with harness.reload_signal_handler(on_reload, lambda: None):
            _with_alarm(lambda: (os.kill(os.getpid(), signal.SIGUSR1), __import__("time").sleep(0.05)))
        err = capfd.readouterr().err
        assert flat == [] and err.count("\n") == 1 and "the harness keeps its gains" in err, err


# --- other inputs: regular files, size caps -------------------------------------------------

@pytest.mark.parametrize("option", ["--config", "--scenario", "--twin"])
def test_configs_overlays_and_scenarios_are_capped_regular_files(tmp_path, capsys, option):
    from lfjc.core.config import MAX_CONFIG_BYTES
    argv = {"--config": SIM + ["--log", tmp_path / "o.csv"], "--scenario": SIM + ["--log", tmp_path / "o.csv"],
            "--twin": ["montecarlo", "--runs", "2", "--out", tmp_path / "mc"]}[option]
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (MAX_CONFIG_BYTES + 1))
    for path, needle in ((fifo, "not a regular file"), ("/dev/zero", "not a regular file"), (big, "bytes")):
        assert not _with_alarm(lambda: _breaks_promise(argv + [option, path], tmp_path, capsys)), path
        main([str(a) for a in argv + [option, path]])
        assert needle in _error_line(capsys)


# --- scenarios: physically meaningful, within the run, within the harness's limits ----------

SCENARIO_REFUSED = [
    ("[mismatch]\nm_jc = 1e-9\n",
     "[plant].m_jc as the scenario simulates it ([mismatch].m_jc) = 4.0000000000000007e-10: below 0.01 kg"),
    ("[friction]\ncoulomb_velocity = 1e-12\n", "[friction].coulomb_velocity: must be >= 1e-06"),
    ("[friction]\ncoulomb_c = 101.0\n", "[friction].coulomb_c: must be <= 100"),
    ("[friction]\ncoulomb_c = 100.0\ncoulomb_velocity = 1e-6\n", "[sampling].rk4_substeps"),
    ('[[disturbance]]\nkind = "cart_force"\nshape = "step"\namplitude = 1.0\ntime = 5000.0\n',
     "[[disturbance]] 1.time = 5000.0 s: at or after the end of the 0.5 s run"),
    ("[sensor]\nnoise_seed = 4100000000\n", "noise_seed: expected an integer from 0 to 4000000000"),
    ("[mismatch]\nK_s = " + _huge_int(400) + "\n", "beyond the double range"),
    ("[[disturbance]]\nkind = \"voltage\"\nshape = \"step\"\namplitude = 0.1\ntime = 0.1\n" * 33,
     "33 of them, more than the 32"),
]


@pytest.mark.parametrize("body,needle", SCENARIO_REFUSED)
def test_scenarios_are_checked_like_the_config(tmp_path, capsys, body, needle):
    f = tmp_path / "s.toml"
    f.write_text('[scenario]\nname = "s"\n' + body)
    argv = SIM + ["--scenario", f, "--log", tmp_path / "o.csv"]
    assert not _breaks_promise(argv, tmp_path, capsys)
    main([str(a) for a in argv])
    assert needle in _error_line(capsys)


def test_a_scenario_plant_above_nyquist_is_refused_as_in_a_config(cfg):
    from lfjc.core.config import ConfigError
    from lfjc.sim.scenario import check_scenario, parse_scenario
    sc = parse_scenario('[scenario]\nname = "stiff"\n[mismatch]\nK_s = 100.0\nm_jc = 0.025\n', "stiff.toml")
    check_scenario(sc, cfg)   # a 303 Hz spring mode at 1 kHz
    with pytest.raises(ConfigError, match=r"^stiff.toml: \[plant\].K_s = 36300.0: the spring mode as the scenario "
                                          r"simulates it \(\[mismatch\].K_s, \[mismatch\].m_jc\), 30\d.* Hz .* "
                                          r"above the Nyquist frequency 100 Hz"):
        check_scenario(sc, cfg.replace("sampling", sample_rate=200.0))


def test_a_long_scenario_name_is_refused(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(f'[scenario]\nname = "{"n" * 64}"\n')
    assert not _breaks_promise(SIM + ["--scenario", f, "--log", tmp_path / "o.csv"], tmp_path, capsys)


def test_a_disturbance_outside_the_run_is_refused_where_the_run_is_known(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('[scenario]\nname = "late"\n[[disturbance]]\nkind = "cart_force"\nshape = "step"\n'
                 'amplitude = 1.0\ntime = 5000.0\n')
    for argv in (SIM + ["--scenario", f, "--log", tmp_path / "o.csv"],
                 RUN + ["--scenario", f, "--log", tmp_path / "x.csv"],
                 ["twin-compare", "--scenario", f, "--duration", "2", "--out", tmp_path / "tc"],
                 ["montecarlo", "--scenario", f, "--twin", "none", "--runs", "2", "--out", tmp_path / "mc"]):
        assert not _breaks_promise(argv, tmp_path, capsys), argv[0]
        main([str(a) for a in argv])
        assert "at or after the end of the" in _error_line(capsys), argv[0]
    f.write_text(f.read_text().replace("5000.0", "0.2"))   # inside: the check lets it through
    from lfjc.sim.scenario import check_scenario, load_scenario
    check_scenario(load_scenario(f), load_config(), duration=0.5)


def test_the_virtual_cart_needs_every_plant_parameter_positive(cfg):
    from lfjc.sim.scenario import parse_scenario
    sc = parse_scenario('[scenario]\nname = "s"\n')
    assert harness.scenario_harness_problem(sc, cfg) is None
    undamped = cfg.replace("plant", B_eqjc=0.0)
    why = harness.scenario_harness_problem(sc, undamped)
    assert "[plant].B_eqjc as the scenario simulates it = 0.0" in why and "viscous_jc" in why
    assert harness.scenario_harness_problem(sc.replace(viscous_jc=0.1), undamped) is None


FAULTS_REFUSED = [
    ("bogus@1", "unknown kind 'bogus'"),
    ("sensor-nan", "not KIND@STEP"),
    ("sensor-nan@-1", "is not a sample index"),
    ("sensor-nan@1000", "step 1000 is past the last sample (999)"),
    ("velocity-huge@5", "velocity-huge needs --sensor ideal"),
    ("latency@1:0", "not latency@STEP:US"),
    ("latency@1:20000000", "not latency@STEP:US"),
    ("latency@5000:10", "past the last sample"),
]


@pytest.mark.parametrize("fault,needle", FAULTS_REFUSED)
def test_a_fault_the_harness_refuses_is_refused_in_python_first(tmp_path, capsys, fault, needle):
    argv = RUN + ["--fault", fault, "--log", tmp_path / "x.csv"]
    assert not _breaks_promise(argv, tmp_path, capsys)
    main([str(a) for a in argv])
    assert needle in _error_line(capsys)
    assert harness.fault_problem("sensor-nan@999", 1000, "rig") is None
    assert harness.fault_problem("velocity-huge@5", 1000, "ideal") is None
    assert harness.fault_problem("latency@5:100:3", 1000, "rig") is None


def test_the_fault_kinds_are_those_of_the_harness():
    text = (PROJECT_ROOT / "firmware_harness" / "src" / "cli.c").read_text()
    table = text[text.index("fault_kinds[] = {"):]
    table = table[:table.index("};")]
    assert tuple(re.findall(r'\{"([a-z-]+)", DAQ_FAULT_', table)) == harness.FAULT_KINDS


@pytest.mark.slow
def test_the_harness_takes_what_python_takes_and_refuses_what_it_refuses(built_project, tmp_path):
    """The Python checks of --fault and of a scenario are the harness's, run against the
    built harness: what Python refuses the harness refuses (exit 2), what it takes, it runs."""
    import subprocess
    binary = built_project / "build" / "fw" / "lfjc_fw"
    base = [str(binary), "--daq", "sim", "--controller", "lqr", "--reference", "square", "--duration", "0.2",
            "--fast"]
    n = 200
    for k, (fault, sensor) in enumerate([("sensor-nan@199", "rig"), ("sensor-nan@200", "rig"),
                                         ("velocity-huge@3", "rig"), ("velocity-huge@3", "ideal"),
                                         ("latency@3:0", "rig"), ("latency@3:10:2", "rig"), ("nope@1", "rig")]):
        log = tmp_path / f"f{k}.csv"
        p = subprocess.run(base + ["--sensor", sensor, "--fault", fault, "--log", str(log)], capture_output=True,
                           text=True, timeout=120)
        refused = harness.fault_problem(fault, n, sensor) is not None
        assert (p.returncode == 2) == refused, (fault, sensor, p.returncode, p.stderr)
    from lfjc.sim.scenario import parse_scenario
    cfg = load_config(built_project / "configs" / "lfjc_default.toml")  # the project's config (lfjc.toml marks it)
    sc = parse_scenario('[scenario]\nname = "' + "n" * 63 + '"\n[sensor]\npath = "rig"\nquantization = true\n'
                        'noise_seed = 4000000000\n' + '[[disturbance]]\nkind = "voltage"\nshape = "pulse"\n'
                        'amplitude = 0.1\ntime = 0.1\nduration = 0.05\n' * 32, "edge.toml")
    flat = tmp_path / "sc.txt"
    flat.write_text(harness.scenario_file_text(sc, cfg))
    p = subprocess.run(base + ["--sensor", "rig", "--scenario", str(flat), "--log", str(tmp_path / "s.csv")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


# --- identification needs an excited log ----------------------------------------------------

def _log_text(f):
    base = malformed.valid_log_lines()
    out = [base[0]]
    for k, line in enumerate(base[1:]):
        out.append(",".join(f(k, line.rstrip("\n").split(","))) + "\n")
    return "".join(out)


@pytest.mark.parametrize("name,edit,needle", [
    ("all_zero", lambda k, c: [c[0]] + ["0"] * 8, "no excitation to identify from: the carts move by 0 m"),
    ("held_cart", lambda k, c: c[:6] + [repr(3.0 * (k % 2)), "0", "0"], "the voltage varies by 3 V"),
    ("huge", lambda k, c: c[:6] + [repr(1e250 * (k % 2)), repr(1e200 * (k % 2)), "0"], "beyond 10 m"),
])
@pytest.mark.slow
def test_identify_refuses_a_log_that_identifies_nothing(tmp_path, capfd, name, edit, needle):
    """In a subprocess: IPOPT's and CasADi's warnings are written by C++ to the process's
    stderr, which an in-process capture would not see."""
    import subprocess
    f = tmp_path / "in.csv"
    f.write_text(_log_text(edit))
    before = _tree(tmp_path)
    p = subprocess.run([sys.executable, "-m", "lfjc.cli", "identify", str(f), "--save-config",
                        str(tmp_path / "id.toml")], capture_output=True, text=True, timeout=300,
                       stdin=subprocess.DEVNULL)
    assert p.returncode == 2 and p.stdout == "" and _tree(tmp_path) == before, (p.returncode, p.stdout)
    assert p.stderr.count("\n") == 1 and needle in p.stderr, p.stderr


# --- found by an independent corpus (456 cases from the README's promises) ---------------------

@pytest.mark.parametrize("text,needle", [("c1 = 1e308\n", "[two_loop].c1 = 1e+308: above"),
                                         ("c3 = 1e200\n", "[two_loop].c3 = 1e+200: above")])
def test_a_gain_whose_square_overflows_is_refused_by_its_bound(tmp_path, capsys, text, needle):
    """c2 = c1^2/4 (critical damping) used to overflow into a traceback beyond 1.3e154."""
    g = tmp_path / "g.toml"
    g.write_text(text)
    argv = RUN[:4] + ["agdi"] + RUN[5:] + ["--gains", g, "--log", tmp_path / "o.csv"]
    assert not _breaks_promise(argv, tmp_path, capsys)
    main([str(a) for a in argv])
    assert needle in _error_line(capsys)


def test_a_config_gain_whose_square_overflows_is_refused_by_its_bound(tmp_path, capsys, default_text):
    import re
    cfg = tmp_path / "c.toml"
    cfg.write_text(re.sub(r"(?m)^c1 = \S+", "c1 = 1e200", default_text, count=1))
    argv = SIM + ["--config", cfg, "--log", tmp_path / "o.csv"]
    assert not _breaks_promise(argv, tmp_path, capsys)
    main([str(a) for a in argv])
    assert "[two_loop].c1 = 1e+200: above" in _error_line(capsys)


def test_board_is_for_the_quanser_backend_only(tmp_path, capsys):
    argv = RUN + ["--board", "q8_usb", "--log", tmp_path / "o.csv"]
    assert not _breaks_promise(argv, tmp_path, capsys)
    main([str(a) for a in argv])
    assert "--board is for --daq quanser only" in _error_line(capsys)


@pytest.mark.parametrize("command", ["identify", "tune"])
def test_save_config_over_the_config_read_by_default_is_refused(tmp_path, capsys, monkeypatch, command):
    """Without --config the default config is the input: --save-config must not replace it."""
    from lfjc.core import config
    default = tmp_path / "lfjc_default.toml"
    default.write_text(config.DEFAULT_CONFIG.read_text())
    monkeypatch.setattr(config, "DEFAULT_CONFIG", default)
    log = tmp_path / "in.csv"
    log.write_text("".join(malformed.valid_log_lines()))
    argv = ({"identify": ["identify", log], "tune": ["tune", "--controller", "lqr"]}[command]
            + ["--save-config", default])
    before = default.read_bytes()
    assert not _breaks_promise(argv, tmp_path, capsys)
    main([str(a) for a in argv])
    assert "is also the input --config (the default)" in _error_line(capsys)
    assert default.read_bytes() == before
