"""Bring-up on the rig: the [rig] section, the --rig profile, the calibration file, and
`lfjc rig check` / `lfjc rig home` through the harness built over the HIL test double
(firmware_harness/tests/hil_test_double), which can be wired wrongly on purpose."""

import json
import shutil
import subprocess

import pytest

from lfjc.hardware import harness, rig
from lfjc.cli import main
from lfjc.core.config import BOARD_DAC_BITS, ConfigError, load_config, parse_config

pytestmark = pytest.mark.usefixtures("rig_check_retried")  # tests/conftest.py

needs_build = pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("gcc") is None,
                                 reason="needs cmake and gcc")


@pytest.fixture(scope="module")
def double(harness_build_dir):
    """lfjc_fw linked with the HIL test double, of the session's harness build (conftest.py)."""
    return harness_build_dir / "tests" / "lfjc_fw_hil_double"


def _edit(text, key, value):
    out, in_rig = [], False
    for line in text.splitlines():
        if line.startswith("["):
            in_rig = line.strip() == "[rig]"
        if in_rig and line.split("=")[0].strip() == key:
            line = f"{key} = {value}"
        out.append(line)
    return "\n".join(out) + "\n"


def test_rig_section_is_checked(default_text):
    cfg = parse_config(default_text)
    assert cfg.rig.board == "q2_usb" and cfg.rig.amplifier_gain == 1.0
    with pytest.raises(ConfigError, match=r"\[rig\].motor_sign = 0: must be \+1 or -1"):
        parse_config(_edit(default_text, "motor_sign", "0"))
    with pytest.raises(ConfigError, match=r"\[rig\].encoder_channel_joint: must differ"):
        parse_config(_edit(default_text, "encoder_channel_joint", "0"))
    # gain 0.5: the +/-10 V DAC gives the motor only 5 V, below the 10 V voltage limit
    with pytest.raises(ConfigError, match=r"\[limits\].voltage_limit: 10 V exceeds .* \[rig\].amplifier_gain = 0.5"):
        parse_config(_edit(default_text, "amplifier_gain", "0.5"))
    missing = "\n".join(ln for ln in default_text.splitlines() if not ln.startswith("board ="))
    with pytest.raises(ConfigError, match=r"\[rig\].board: missing key"):
        parse_config(missing)


def test_profile_text_carries_the_wiring_and_the_offsets(default_text):
    cfg = parse_config(_edit(_edit(default_text, "motor_sign", "-1"), "amplifier_gain", "3.0"))
    text = rig.profile_text(cfg, {"encoder_offsets": [12, -34]}, board="q8_usb")
    keys = dict(line.split("=", 1) for line in text.splitlines() if not line.startswith("#"))
    assert keys["board"] == "q8_usb" and keys["motor_sign"] == "-1" and keys["amplifier_gain"] == "3.0"
    assert keys["encoder_offsets"] == "12,-34" and keys["encoder_channels"] == "0,1"
    assert "encoder_offsets" not in rig.profile_text(cfg)


def _calibration(tmp_path, **changes):
    cal = {"kind": "lfjc-rig-calibration", "version": 1, "date": "2026-01-01T00:00:00+00:00",
           "method": "centre", "board": "q2_usb", "card_id": "0", "encoder_channels": [0, 1],
           "encoder_signs": [1, 1], "encoder_offsets": [100, -200]}
    cal.update(changes)
    p = tmp_path / "cal.json"
    p.write_text(json.dumps(cal))
    return p


def test_calibration_must_match_the_rig(tmp_path):
    cfg = load_config()
    assert rig.load_calibration(_calibration(tmp_path), cfg)["encoder_offsets"] == [100, -200]
    with pytest.raises(rig.RigError, match="board = 'q8_usb'"):
        rig.load_calibration(_calibration(tmp_path, board="q8_usb"), cfg)
    with pytest.raises(rig.RigError, match="encoder_signs"):
        rig.load_calibration(_calibration(tmp_path, encoder_signs=[-1, 1]), cfg)
    with pytest.raises(rig.RigError, match="two 32-bit integers"):
        rig.load_calibration(_calibration(tmp_path, encoder_offsets=[1.5, 2]), cfg)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(rig.RigError, match="invalid JSON"):
        rig.load_calibration(bad, cfg)
    with pytest.raises(rig.RigError, match="no such calibration file"):
        rig.load_calibration(tmp_path / "none.json", cfg)


def test_run_on_the_rig_requires_a_calibration(tmp_path, capsys, monkeypatch):
    seen = {}

    def fake_run(args, *a, **k):
        i = args.index("--rig")
        seen["profile"] = open(args[i + 1]).read()
        return 0

    monkeypatch.setattr(harness, "run", fake_run)
    log = tmp_path / "x.csv"
    common = ["run", "--daq", "quanser", "--controller", "lqr", "--reference", "square", "--duration", "0.1",
              "--log", str(log)]
    assert main(common) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs --calibration" in err[0]
    assert main(common + ["--calibration", str(_calibration(tmp_path, board="qpid_e"))]) == 2
    assert "--calibration" in capsys.readouterr().err and not seen
    assert main(common + ["--calibration", str(_calibration(tmp_path))]) == 0
    assert "encoder_offsets=100,-200" in seen["profile"] and "board=q2_usb" in seen["profile"]
    assert not log.exists()
    sim = ["run", "--daq", "sim", "--controller", "lqr", "--reference", "square", "--duration", "0.1", "--log",
           str(log), "--calibration", str(_calibration(tmp_path))]
    assert main(sim) == 2 and "only with --daq quanser" in capsys.readouterr().err


@needs_build
@pytest.mark.slow
def test_rig_check_passes_on_a_correct_rig(double, tmp_path, capsys):
    out = tmp_path / "report.json"
    assert main(["rig", "check", "--out", str(out), "--harness", str(double)]) == 0
    report = json.loads(out.read_text())
    assert report["ok"] and report["watchdog_expired"] and report["last_voltage"] == 0
    assert abs(report["scale_ratio"] - 1) < 0.05
    assert {c["name"] for c in report["checks"]} == {"at_rest", "signs", "cart_scale", "amplifier_gain",
                                                     "joint_follows", "watchdog"}
    assert abs(report["gain_ratio"] - 1) < 0.02 and report["gain_pulse_volts"] == [1.0, 2.0]


@needs_build
@pytest.mark.parametrize("wiring, check", [("cart_sign=-1", "cart_encoder_sign"),
                                           ("joint_sign=-1", "joint_encoder_sign"),
                                           ("motor_sign=-1", "motor_sign"),
                                           ("scale=0.25", "cart_scale"), ("scale=4", "cart_scale")])
@pytest.mark.slow
def test_rig_check_catches_each_misconfiguration(double, tmp_path, capsys, monkeypatch, wiring, check):
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", wiring)
    out = tmp_path / "report.json"
    rc = main(["rig", "check", "--out", str(out), "--harness", str(double)])
    err = capsys.readouterr().err
    # an encoder scale also scales the measured gain (the gain check names the scale too)
    expected = [check, "amplifier_gain"] if check == "cart_scale" else [check]
    assert rc == rig.CHECK_FAILED
    assert f"rig check failed ({', '.join(expected)})" in err
    report = json.loads(out.read_text())
    assert not report["ok"] and [c["name"] for c in report["checks"] if not c["ok"]] == expected


@needs_build
@pytest.mark.parametrize("coulomb", ["0.5:0.25", "1.0:0.5"])
@pytest.mark.parametrize("gain, passes", [(1.0, True), (3.0, False), (0.5, False)])
@pytest.mark.slow
def test_rig_check_catches_the_amplifier_gain_switch_with_coulomb_friction(double, tmp_path, capsys,
                                                                           monkeypatch, coulomb, gain, passes):
    """A VoltPAQ's gain switch at x3 (or x0.5) against [rig].amplifier_gain = 1, on a cart with
    0.5-1 N of Coulomb friction: the friction-free single-pulse ratio cannot tell (it passes
    x3 within its factor 3 and fails a correct rig), the two-pulse difference can."""
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", f"coulomb={coulomb},amp_gain={gain}")
    out = tmp_path / "report.json"
    rc = main(["rig", "check", "--out", str(out), "--harness", str(double)])
    err = capsys.readouterr().err
    report = json.loads(out.read_text())
    failed = [c["name"] for c in report["checks"] if not c["ok"]]
    if passes:
        assert rc == 0 and report["ok"], err
        assert abs(report["gain_ratio"] - 1) < 0.1, report["gain_ratio"]
    else:
        # refused by the gain, or (x0.5 against 1 N: 0.86 N of motor force) by a cart that
        # friction holds still, which the motion check names with the gain among its causes
        assert rc == rig.CHECK_FAILED and failed in (["amplifier_gain"], ["motion"]), (failed, report.get("gain_ratio"))
        assert f"rig check failed ({', '.join(failed)})" in err
        if failed == ["motion"]:
            assert gain == 0.5 and coulomb == "1.0:0.5"


@needs_build
def test_rig_home_writes_a_calibration_a_run_accepts(double, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", "start_counts=4321:-1234")
    cal = tmp_path / "cal.json"
    assert main(["rig", "home", "--out", str(cal), "--harness", str(double)]) == 0
    data = rig.load_calibration(cal, load_config())
    assert data["encoder_offsets"] == [4321, -1234] and data["method"] == "centre"
    # The harness run with that profile starts with both carts at 0.
    log = tmp_path / "run.csv"
    with rig.profile_file(load_config(), data) as profile:
        p = subprocess.run([str(double), "--daq", "quanser", "--controller", "lqr", "--reference", "square",
                            "--duration", "0.2", "--log", str(log), "--rig", str(profile)], capture_output=True,
                           text=True)
    assert p.returncode == 0, p.stderr
    first = log.read_text().splitlines()[1].split(",")
    assert float(first[2]) == 0.0 and float(first[3]) == 0.0


@needs_build
@pytest.mark.slow
def test_vendor_headers_are_system_includes(tmp_path):
    """lfjc_fw builds against an SDK whose headers break -pedantic (the HIL test double's
    headers plus a stray ';'): they are included as SYSTEM, so -Werror does not apply."""
    src = harness.SOURCE_DIR / "tests" / "hil_test_double"
    sdk = tmp_path / "sdk"
    (sdk / "include").mkdir(parents=True)
    (sdk / "lib").mkdir()
    for name in ("hil.h", "quanser_types.h", "quanser_errors.h", "quanser_messages.h"):
        shutil.copy(src / name, sdk / "include" / name)
    with open(sdk / "include" / "quanser_types.h", "a") as f:
        f.write("\n;\n")  # an empty declaration at file scope: -pedantic warns
    obj = tmp_path / "htd.o"
    subprocess.run(["gcc", "-std=c99", "-c", f"-I{sdk / 'include'}", f"-I{src}", f"-I{harness.GENERATED_DIR}",
                    str(src / "hil_test_double.c"), "-o", str(obj)], check=True, capture_output=True)
    subprocess.run(["ar", "rcs", str(sdk / "lib" / "libhil.a"), str(obj)], check=True)
    (tmp_path / "e.c").write_text("int lfjc_stub_library;\n")
    subprocess.run(["gcc", "-c", str(tmp_path / "e.c"), "-o", str(tmp_path / "e.o")], check=True)
    for lib in ("libquanser_runtime.a", "libquanser_common.a"):
        subprocess.run(["ar", "rcs", str(sdk / "lib" / lib), str(tmp_path / "e.o")], check=True)
    # the header really breaks the project's flags when included normally
    p = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{sdk / 'include'}",
                        f"-I{harness.GENERATED_DIR}", f"-I{harness.SOURCE_DIR / 'src'}", "-c",
                        str(harness.SOURCE_DIR / "src" / "daq_quanser.c"), "-o", str(tmp_path / "q.o")],
                       capture_output=True, text=True)
    assert p.returncode != 0 and "-Werror=pedantic" in p.stderr, p.stderr
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(harness.SOURCE_DIR), "-B", str(b), f"-DQUANSER_SDK_ROOT={sdk}",
                    "-DLFJC_WITH_QUANSER=ON", "-DBUILD_TESTING=OFF", f"-DLFJC_GENERATED_DIR={harness.GENERATED_DIR}"],
                   check=True, capture_output=True)
    p = subprocess.run(["cmake", "--build", str(b), "--target", "lfjc_fw", "-j2"], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-2000:]
    # and that binary is the Quanser backend over the stub: a bring-up check passes
    r = subprocess.run([str(b / "lfjc_fw"), "--check", "--daq", "quanser", "--report", str(tmp_path / "r.json")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@needs_build
@pytest.mark.slow
def test_rig_home_at_the_end_stop(double, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", "end_stop=0.3,start_counts=1000:2000")
    cal = tmp_path / "cal.json"
    assert main(["rig", "home", "--out", str(cal), "--harness", str(double)] +
                ["--method", "end-stop"]) == 2  # the half travel is required
    assert main(["rig", "home", "--out", str(cal), "--harness", str(double), "--method", "end-stop",
                 "--half-travel", "0.3"]) == 0
    data = rig.load_calibration(cal, load_config())
    # counters read 1000, 2000 with the carts at x = 0: the end stop plus 0.3 m finds them
    assert data["method"] == "end_stop" and data["half_travel_m"] == 0.3
    assert data["encoder_offsets"] == [1000, 2000]
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", "start_counts=1000:2000")  # no end stop
    assert main(["rig", "home", "--out", str(tmp_path / "none.json"), "--harness", str(double), "--method",
                 "end-stop", "--half-travel", "0.1"]) == 32
    assert "no end stop" in capsys.readouterr().err and not (tmp_path / "none.json").exists()


@needs_build
@pytest.mark.slow
def test_rig_out_is_a_directory_like_every_other_command(double, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", "start_counts=11:22")
    out = tmp_path / "bringup"  # created
    assert main(["rig", "check", "--out", str(out), "--harness", str(double)]) == 0
    assert json.loads((out / "rig_check.json").read_text())["ok"]
    assert main(["rig", "home", "--out", str(out), "--harness", str(double)]) == 0
    cal = rig.load_calibration(out / "rig_calibration.json", load_config())
    assert cal["encoder_offsets"] == [11, 22]
    assert sorted(p.name for p in out.iterdir()) == ["rig_calibration.json", "rig_check.json"]
    capsys.readouterr()
    # bad --out: one line, exit 2, nothing written
    for bad in (tmp_path / "none" / "deeper", tmp_path / "cal.json" / "x"):
        if bad.parent.name == "cal.json":
            bad.parent.write_text("{}")
        assert main(["rig", "check", "--out", str(bad), "--harness", str(double)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("lfjc: error:"), err
        assert not bad.exists()
    plain = tmp_path / "notes.txt"
    plain.write_text("x")
    assert main(["rig", "check", "--out", str(plain), "--harness", str(double)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err and plain.read_text() == "x"


def test_dac_bits_must_match_the_documented_board(default_text):
    q8 = _edit(default_text, "board", '"q8_usb"')
    assert parse_config(q8).rig.dac_bits == 16
    with pytest.raises(ConfigError, match=r"\[rig\].dac_bits.*q8_usb analog outputs are 16-bit .*q8_usb.html"):
        parse_config(_edit(q8, "dac_bits", "12"))
    # boards whose resolution the documentation searched does not give: taken as configured
    for board in ("q2_usb", "qpid_e"):
        assert BOARD_DAC_BITS[board][0] is None
        assert parse_config(_edit(_edit(default_text, "board", f'"{board}"'), "dac_bits", "12")).rig.dac_bits == 12


@needs_build
@pytest.mark.slow
def test_a_check_that_ends_before_its_verdicts_does_not_report_an_earlier_checks_results(double, tmp_path,
                                                                                         capsys, monkeypatch):
    out = tmp_path / "report.json"
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", "amp_gain=3")
    assert main(["rig", "check", "--out", str(out), "--harness", str(double)]) == rig.CHECK_FAILED
    first = out.read_text()
    capsys.readouterr()
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_RIG", "")
    monkeypatch.setenv("LFJC_HIL_TEST_DOUBLE_EXPIRE_AT", "100")   # the watchdog expires mid-check
    rc = main(["rig", "check", "--out", str(out), "--harness", str(double)])
    err = capsys.readouterr().err
    assert rc != 0 and "watchdog expired during the check" in err
    assert "amplifier_gain" not in err            # the earlier check's failure is not this one's
    assert out.read_text() == first               # and its report is left as it was
