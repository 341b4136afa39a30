"""The STM32F4 image (firmware_harness/stm32f4/): it builds, and its emulation build runs the
generated loop in the 1 kHz timer interrupt on QEMU's netduinoplus2 against the host-side
virtual cart (lfjc.hardware.board), talking to ``lfjc run --daq serial`` as the board would.

"Missed" interrupt (fw.c): a timer interrupt of an active run at which the previous
sample's exchange was not complete (the cart's frame for this sample had not arrived, or
the previous interrupt had not returned before this update event). The trajectory is
compared with the host harness built against generated_c/single (``lfjc_fw --daq sim
--fast``, rig sensing): same plant (single precision), same encoder quantization; the
board's DAC is 12-bit where the harness models the config's 16 bits.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import time

import pytest

from lfjc.hardware import board, emulation
from lfjc.hardware.harness import image_size
from lfjc.cli import main
from lfjc.hardware.harness import GENERATED_DIR, SOURCE_DIR
from lfjc.io.logs import read_log
from lfjc.sim.metrics import compute_metrics

_why = board.missing_tools(board.TOOLS + ("qemu-system-arm", "cmake", "gcc"))
if _why:  # in CI (CI=true) a skip fails the run
    pytest.skip(_why, allow_module_level=True)

ZERO = 2048
IMAGES = ("lfjc_stm32f4", "lfjc_stm32f4_pwm", "lfjc_stm32f4_gains", "lfjc_stm32f4_emu", "lfjc_stm32f4_emu_gains",
          "lfjc_stm32f4_emu_nobrake", "lfjc_stm32f4_emu_rms")


@pytest.fixture(scope="module")
def build(stm32_images):
    """The session's STM32F4 images (conftest.py)."""
    return stm32_images


@pytest.fixture(scope="module")
def host_single(tmp_path_factory):
    """The host harness built against generated_c/single."""
    b = tmp_path_factory.mktemp("fw_single")
    for cmd in (["cmake", "-S", str(SOURCE_DIR), "-B", str(b), f"-DLFJC_GENERATED_DIR={GENERATED_DIR / 'single'}",
                 "-DCMAKE_BUILD_TYPE=Release", "-DLFJC_WITH_QUANSER=OFF"],
                ["cmake", "--build", str(b), "--target", "lfjc_fw", "-j2"]):
        subprocess.run(cmd, check=True, capture_output=True)
    return b / "lfjc_fw"


def _emulation(build, image=board.EMU_IMAGE, **kw):
    return emulation.Emulation(build / f"{image}.elf", build_dir=build, **kw)


def _last_write(record):
    seq, code, flags = record["writes"][-1]
    return code, flags


@pytest.mark.slow
def test_images_fit_the_board_and_start_in_flash(build):
    for name in IMAGES:
        elf = build / f"{name}.elf"
        size = image_size(elf)
        assert size["text"] + size["data"] <= 512 * 1024, (name, size)
        assert size["data"] + size["bss"] <= 128 * 1024 - 16 * 1024, (name, size)
        sp, reset = struct.unpack("<II", (build / f"{name}.bin").read_bytes()[:8])
        assert sp == 0x20020000, hex(sp)                       # top of the 128 KB SRAM
        assert reset & 1 and 0x08000000 <= reset < 0x08080000, hex(reset)  # Thumb, in flash


@pytest.mark.slow
def test_one_reference_period_at_1khz_zero_missed_and_host_harness_itae(build, host_single, tmp_path, capsys):
    """5 s (one period of the 0.2 Hz square) in the emulation; `lfjc report board` runs 10 s of
    each reference for the README's figures."""
    log = tmp_path / "board.csv"
    with _emulation(build) as emu:
        rc = main(["run", "--daq", "serial", "--port", emu.port, "--controller", "agdi", "--reference", "square",
                   "--duration", "5", "--log", str(log)])
        record = emu.stop()
    err = capsys.readouterr().err
    assert rc == 0, err
    line = [ln for ln in err.splitlines() if ln.startswith("lfjc: board")][-1]
    assert "timer interrupts 5000, missed 0" in line, line
    side = json.loads((tmp_path / "board.csv.json").read_text())
    assert (side["exit_reason"], side["steps"], side["overruns"], side["last_voltage"]) == ("completed", 5000, 0, 0.0)
    # the painted stack's high-water mark: used, and inside the 16 KB the linker reserves
    assert side["stack_size_bytes"] == 16384 and 256 < side["stack_used_bytes"] < side["stack_size_bytes"], side
    assert side["board_reset_causes"] == []   # QEMU models no RCC: no reset flags to report
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)
    # every sample's output reached the cart: the open frame, 5000 codes, the final 0 V
    assert len(record["writes"]) == 5002

    ref = tmp_path / "host.csv"
    subprocess.run([str(host_single), "--daq", "sim", "--fast", "--controller", "agdi", "--reference", "square",
                    "--duration", "5", "--log", str(ref)], check=True, capture_output=True)
    a, b = read_log(ref), read_log(log)
    from lfjc.core.log_schema import HARNESS_TIMING
    # same columns, but for the host's per-sample timing (the board reports only its worst case)
    assert list(b) == [c for c in a if c not in HARNESS_TIMING]
    assert (a["t"] == b["t"]).all()
    itae = [compute_metrics(d["t"], d["r"], d["y_x_c"], d["y_x_jc"], d["u"])["itae_xc"] for d in (a, b)]
    assert abs(itae[1] / itae[0] - 1) < 0.01, itae


def test_stop_command_ends_the_run_at_the_zero_volt_code(build):
    with _emulation(build) as emu:
        res = board.run_serial(emu.port, "lqr", "sine", 0.5, 0.02, 5000, stop_after=300)
        record = emu.stop()
    e = res.end
    assert res.stops_sent == 1                                  # acknowledged at the first try
    assert board.CAUSES[e["cause"]][0] == "sigint" and e["exit_code"] == 130
    assert 300 <= e["stop_step"] < 5000 and e["steps"] == len(res.rows) == e["stop_step"]
    assert e["last_code"] == ZERO and e["last_voltage"] == 0.0 and e["missed"] == 0
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)


_KILLED_HOST = """
import sys
from lfjc.hardware import board
def on_row(n):
    if n == 600:   # past 250 rows: the board saw the host's heartbeats
        print("running", flush=True)
board.run_serial(sys.argv[1], "lqr", "sine", 0.5, 0.02, 1000000, on_row=on_row)
print("returned", flush=True)
"""


@pytest.mark.arm
@pytest.mark.slow
def test_a_killed_host_ends_the_run_at_the_zero_volt_code_within_the_host_timeout(build):
    """The host (run_serial in its own process, heartbeat and all) is SIGKILLed mid-run. A
    second session on the same serial socket, sending nothing, sees the rest of the run and
    its end frame; its status query then reports the stop: watchdog_expired, host silent,
    exactly host_timeout_ms after the last byte of the dead host, output at the 0 V code."""
    import sys
    with _emulation(build) as emu:
        host = subprocess.Popen([sys.executable, "-c", _KILLED_HOST, emu.port], stdout=subprocess.PIPE)
        e, st, h = emulation.kill_host_and_observe(emu, host)   # BoardError: not started, or no end frame
        record = emu.stop()
    assert board.CAUSES[e["cause"]][0] == "watchdog_expired" and e["detail"] == 4 and e["exit_code"] == 18
    assert (st["state"], st["code"], st["end"]) == ("idle", ZERO, e)
    assert h.host_timeout_ms == st["host_timeout_ms"] == 250
    # the dead host's heartbeats carried the run well past the first timeout, then 250 samples
    # (250 ms at 1 kHz) without a byte ended it
    assert st["last_rx_step"] > 250 and e["stop_step"] - st["last_rx_step"] == 250 and e["stop_step"] >= 600
    assert e["last_code"] == ZERO and e["last_voltage"] == 0.0 and e["steps"] == e["stop_step"]
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)


# The supervisor's stops, one table for the board (emulation) and the host harness (lfjc_fw
# --daq sim against generated_c/single, with a --rig profile of the image's rig checks and a
# --scenario carrying the same disturbance): cause, exit code, image, the image's [rig]
# values, the virtual cart's disturbance (volts on top of the command from a sample on; a
# cart force enters as force / force_per_volt volts), law, reference amplitude, samples.
_SHARED_STOPS = [
    # a 0.25 m step drives LQR at +10 V towards the 0.3 m limit: the braking zone (rig
    # defaults) stops it far inside the limit
    ("braking_zone", 22, board.EMU_IMAGE, (1, 1.5, 6.0, 10.0), None, "lqr", 0.25, 3000),
    # braking zone and RMS limit off: 40 N on the cart from 0.2 s, more than 10 V holds, pushes
    # it past the position limit
    ("position_limit", 10, "lfjc_stm32f4_emu_nobrake", (0, 1.5, 0.0, 10.0), ("cart_force", 40.0), "lqr", 0.02,
     3000),
    # the RMS limit over a 0.5 s window: an 8 V offset from 0.2 s, which the law holds with
    # -8 V, heats the motor past 6 V RMS
    ("voltage_rms", 23, "lfjc_stm32f4_emu_rms", (1, 1.5, 6.0, 0.5), ("voltage", 8.0), "lqr", 0.02, 3000),
]


@pytest.mark.arm
@pytest.mark.slow
@pytest.mark.parametrize("cause,code,image,rig,dist,law,amp,n", _SHARED_STOPS, ids=[r[0] for r in _SHARED_STOPS])
def test_each_rig_check_stops_the_board_where_it_stops_the_host_harness(build, host_single, tmp_path, cause, code,
                                                                       image, rig, dist, law, amp, n):
    from lfjc.core.config import load_config
    from lfjc.hardware.harness import scenario_file_text
    from lfjc.sim.scenario import load_scenario
    cfg = load_config()
    at = 200
    kw = {}
    if dist is not None:
        kind, value = dist
        kw = {"offset_at": at, "offset_v": value / cfg.plant.force_per_volt if kind == "cart_force" else value}
    with _emulation(build, image=image, **kw) as emu:
        res = board.run_serial(emu.port, law, "square", 0.2, amp, n)
        record = emu.stop()
    h, e = res.hello, res.end
    brake, margin, rms, window = rig
    assert (h.braking_margin, h.rms_limit_v, h.rms_window_s) == ((margin if brake else 0.0), rms, window)
    assert board.CAUSES[e["cause"]][0] == cause and e["exit_code"] == code
    assert e["last_code"] == ZERO and _last_write(record) == (ZERO, board.CART_OUT_FINAL)
    if cause == "braking_zone":
        assert max(abs(vals[1]) for _, vals in res.rows) < 0.2          # far inside the 0.3 m limit
    profile = tmp_path / "rig.txt"
    profile.write_text(f"braking_zone={brake}\nbraking_margin={margin}\nrms_limit={rms}\nrms_window={window}\n")
    args = []
    if dist is not None:
        toml = tmp_path / "d.toml"
        toml.write_text(f'[scenario]\nname = "d"\ndescription = "{cause}"\n\n[[disturbance]]\nkind = "{kind}"\n'
                        f'shape = "step"\namplitude = {value!r}\ntime = {at / 1000!r}\n')
        flat = tmp_path / "d.scn"
        flat.write_text(scenario_file_text(load_scenario(toml), cfg))
        args = ["--scenario", str(flat)]
    p = subprocess.run([str(host_single), "--daq", "sim", "--fast", "--controller", law, "--reference", "square",
                        "--frequency", "0.2", "--amplitude", repr(amp), "--duration", repr(n / 1000), "--rig",
                        str(profile), *args, "--log", str(tmp_path / "h.csv")], capture_output=True, text=True)
    side = json.loads((tmp_path / "h.csv.json").read_text())
    assert (p.returncode, side["exit_reason"]) == (code, cause), p.stderr
    print(f"{cause}: board stop_step {e['stop_step']}, host harness {side['stop_step']}")
    assert abs(e["stop_step"] - side["stop_step"]) <= 2, (e["stop_step"], side["stop_step"])


@pytest.mark.slow
def test_a_silent_cart_times_out_and_the_output_goes_to_zero_volts(build, tmp_path):
    """The host stops answering after sample 300: the next interrupt finds no frame."""
    with _emulation(build, mute_at=300) as emu:
        res = board.run_serial(emu.port, "agdi", "square", 0.2, 0.02, 2000)
        record = emu.stop()
    e = res.end
    assert board.CAUSES[e["cause"]][0] == "daq_read_error" and e["detail"] == 1
    assert e["stop_step"] == 301 and e["steps"] == 301 and e["missed"] == 1
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)
    code = board.write_run(res, tmp_path / "r.csv", "agdi", "square", 0.2, 0.02, 2.0, "", "",
                           board.diag_names("agdi"))
    side = json.loads((tmp_path / "r.csv.json").read_text())
    assert code == 16 and side["exit_reason"] == "daq_read_error" and side["last_voltage"] == 0.0
    assert "had not arrived" in side["detail"]


@pytest.mark.slow
def test_a_non_finite_measurement_stops_at_the_zero_volt_code(build):
    with _emulation(build, nan_at=200) as emu:
        res = board.run_serial(emu.port, "gdi", "square", 0.2, 0.02, 2000)
        record = emu.stop()
    e = res.end
    assert board.CAUSES[e["cause"]][0] == "sensor_nonfinite" and e["exit_code"] == 11
    assert e["stop_step"] == 200 and e["steps"] == 200          # the NaN sample logs no row
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)


@pytest.mark.slow
def test_the_board_image_with_no_clock_answers_and_refuses_runs_with_the_reason(build):
    """The board image itself (not the emulation's I/O) under QEMU, whose netduinoplus2 has no
    RCC: the HSE never becomes ready, which is a clock failure. The image stays up on the HSI
    (no watchdog started that nothing would reload) and answers: the hello frame reports 0 Hz,
    'start' is refused with the reason, and `lfjc run --daq serial` stops before any run with
    one line saying why."""
    with _emulation(build, image=board.IMAGE) as emu:
        with board.Link(emu.port, 5.0) as link:
            h = link.hello(5.0)
            assert h.cpu_hz == 0
            link.command("ctrl lqr", 5.0)
            with pytest.raises(board.BoardError, match="clock or the loop timer"):
                link.command("start 100", 5.0)
            time.sleep(0.3)
            assert link.status(5.0)["state"] == "idle"
        with pytest.raises(board.BoardError, match="clock did not start"):
            board.run_serial(emu.port, "lqr", "square", 0.2, 0.02, 100, timeout=5.0)


def test_an_open_estop_input_stops_the_run_at_the_zero_volt_code(build):
    """The board's E-stop input (the virtual cart's flag in emulation, PB5 on the board) is
    checked by the shared supervisor every sample, as the host harness checks its digital line."""
    with _emulation(build, estop_at=300) as emu:
        res = board.run_serial(emu.port, "agdi", "square", 0.2, 0.02, 2000)
        record = emu.stop()
    e = res.end
    assert res.hello.estop_input
    assert board.CAUSES[e["cause"]][0] == "estop" and e["exit_code"] == 24
    # as on the host: the stopping sample's row is logged, with the stop's 0 V
    assert e["stop_step"] == 300 and e["steps"] == 301 and res.rows[-1][0] == 300
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)


def test_a_cpu_fault_drives_the_zero_volt_code(build):
    with _emulation(build) as emu:
        res = board.run_serial(emu.port, "agdi", "square", 0.2, 0.02, 100000, commands=["crash"])
        record = emu.stop()
    assert res.fault is not None and res.end is None
    ipsr, cfsr, pc, zero = res.fault
    assert ipsr == 6 and cfsr & (1 << 16) and zero == ZERO     # UsageFault, UNDEFINSTR
    assert _last_write(record) == (ZERO, board.CART_OUT_FAULT)


def _itae(res):
    import numpy as np
    t = np.array([k for k, _ in res.rows]) * 1e-3
    v = np.array([vals for _, vals in res.rows])
    return compute_metrics(t, v[:, 0], v[:, 1], v[:, 2], v[:, 5])["itae_xc"]


@pytest.mark.slow
def test_runtime_gains_image_runs_the_p_functions_and_takes_gain_commands(build):
    """Default gains reproduce the baked law's run; a changed gain changes it."""
    runs = {}
    for name, image, gains in (("baked", board.EMU_IMAGE, None), ("p", "lfjc_stm32f4_emu_gains", None),
                               ("changed", "lfjc_stm32f4_emu_gains", {0: 5000.0})):
        with _emulation(build, image) as emu:
            runs[name] = board.run_serial(emu.port, "lqr", "square", 0.5, 0.02, 1500, gains=gains)
        assert runs[name].end["exit_code"] == 0 and len(runs[name].rows) == 1500
    assert runs["p"].hello.runtime_gains and not runs["baked"].hello.runtime_gains
    base, p, changed = (_itae(runs[n]) for n in ("baked", "p", "changed"))
    assert abs(p / base - 1) < 1e-3, (p, base)
    assert abs(changed / base - 1) > 0.01, (changed, base)


def test_commands_with_bad_values_are_refused(build):
    with _emulation(build) as emu:
        with board.Link(emu.port) as link:
            h = link.hello()
            api = (GENERATED_DIR / "single" / "lfjc_api.h").read_text()
            assert (h.io, h.sample_rate_hz, h.zero_code, h.real_size) == ("emu", 1000, ZERO, 4)
            assert f'"{h.config_sha256}"' in api
            for bad in ("ref square nan 0.02", "ref square 0.2 -1", "ref triangle 1 1", "start 1",
                        "start 1e99", "ctrl pid", "stop", "gain 0 1"):
                with pytest.raises(board.BoardError, match="refused"):
                    link.command(bad)
            link.command("ref sine 0.5 0.01")
            # the braking zone needs room at rest: a reference beyond the limit is refused
            assert h.braking_margin == 1.5 and (h.rms_limit_v, h.rms_window_s) == (6.0, 10.0)
            link.command("ctrl lqr")
            link.command("ref square 0.2 0.31")
            with pytest.raises(board.BoardError, match="position limit"):
                link.command("start 10")
            for bad in ("host_timeout 5", "host_timeout 2.5", "host_timeout 1e6"):
                with pytest.raises(board.BoardError, match="refused"):
                    link.command(bad)
            link.command("host_timeout 100")
            assert link.hello().host_timeout_ms == link.status()["host_timeout_ms"] == 100
            assert link.status()["state"] == "idle"


def test_flash_without_a_probe_prints_the_openocd_command(build, monkeypatch, capsys):
    monkeypatch.setattr(board, "stlink_present", lambda: False)
    monkeypatch.setattr(board, "build_images", lambda *a, **k: build)
    rc = main(["flash", "--board", "stm32f4"])
    err = capsys.readouterr().err.strip().splitlines()
    # the default law saturates at 10 V, above the DAC stage's +/-8.78 V: refused, one line
    assert rc == 2 and len(err) == 1 and "[stm32].output_range" in err[0] and "voltage_limit" in err[0], err
    rc = main(["flash", "--board", "stm32f4", "--allow-clipping"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 2 and "note" in err[0]
    err = err[1:]
    want = "openocd" if shutil.which("openocd") else "openocd not found"
    assert want in err[0] and "program" in err[0] and "lfjc_stm32f4.elf" in err[0], err


def test_the_output_stage_limits_follow_the_config(default_text):
    """The board's clamp is the smaller of the law's saturation and the stage's reach, per build;
    a config that keeps the law within the stage flashes without a note."""
    from lfjc.codegen import wrappers
    from lfjc.core.config import parse_config
    cfg = parse_config(default_text)
    text = wrappers.board_header(cfg)
    assert "LFJC_BOARD_DAC_VOLTAGE_LIMIT 8.78 " in text and "LFJC_BOARD_PWM_VOLTAGE_LIMIT 9.5 " in text
    assert "LFJC_BOARD_DAC_VOLTAGE_LIMIT 8.78f " in wrappers.board_header(cfg, "float")
    assert board.output_stage_problem(cfg, "_pwm") and board.output_stage_problem(cfg, "")
    low = cfg.replace("limits", voltage_limit=8.5)
    assert board.output_stage_problem(low, "") is None and board.output_stage_problem(low, "_pwm") is None
    hv = cfg.replace("stm32", pwm_supply=24.0)   # a 24 V bridge: the 10 V limit stays the clamp
    assert "LFJC_BOARD_PWM_VOLTAGE_LIMIT 10.0 " in wrappers.board_header(hv)
    assert board.output_stage_problem(hv, "_pwm") is None
    old = parse_config(default_text.split("\n[stm32]")[0])   # a config from before [stm32]
    assert old.stm32 == cfg.stm32


@pytest.mark.parametrize("extra, what", [([], "--port"), (["--port", "unix:/nonexistent", "--fast"], "--fast"),
                                         (["--port", "unix:/nonexistent", "--sensor", "ideal"], "--sensor"),
                                         (["--port", "/dev/nonexistent-tty"], "--port")])
def test_serial_usage_errors_write_nothing(tmp_path, capsys, extra, what):
    log = tmp_path / "x.csv"
    rc = main(["run", "--daq", "serial", "--controller", "agdi", "--reference", "square", "--duration", "1",
               "--log", str(log), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and what in err[0], err
    assert list(tmp_path.iterdir()) == []


# ---- every law of lfjc.derive.CONTROLLERS runs itself, on both images ------------------------
N_LAW = 300            # samples a law: 0.3 s, the 2 Hz square's step at k = 0 and its switch at k = 250
EMU_IMAGES = {"fixed": board.EMU_IMAGE, "runtime": "lfjc_stm32f4_emu_gains"}


@pytest.fixture(scope="module")
def single_lib(tmp_path_factory):
    """generated_c/single compiled for the host: the generated API called by its names
    (lfjc_<law>_init/_step/_init_p/_step_p), not through the firmware's controller table."""
    from lfjc.codegen.build import GeneratedLib, compile_tree
    so = compile_tree(GENERATED_DIR / "single", tmp_path_factory.mktemp("single") / "lfjc_single.so")
    return GeneratedLib(so, "float")


def _p_default(law):
    """LFJC_<LAW>_P_DEFAULT of generated_c/single/lfjc_<law>.h: the gains the runtime-gain
    image starts a law with."""
    import re
    import numpy as np
    text = (GENERATED_DIR / "single" / f"lfjc_{law}.h").read_text()
    m = re.search(r"#define LFJC_%s_P_DEFAULT \{(.*?)\}" % law.upper(), text, re.S)
    return np.array([float(v.strip().rstrip("f")) for v in m.group(1).replace("\\", " ").split(",")], np.float32)


def _replay(lib, law, rows, p=None):
    """u and diag of the generated law on the host, fed the board's logged measurements and
    reference sample by sample (square reference: its derivatives are 0), initialised at
    k = 0 with zero velocities as fw.c does; ``p`` given: the _p functions with those gains."""
    import numpy as np
    nd = len(board.diag_names(law))
    v = np.array([vals for _, vals in rows], np.float32)
    y, r = v[:, 1:5], np.zeros((len(rows), 5), np.float32)
    r[:, 0] = v[:, 0]
    pp = None if p is None else p[None, :]
    y0 = y[:1].copy()
    y0[:, 2:] = 0
    z = lib.init_batch(law, y0, r[:1], pp)
    us, ds = np.zeros(len(rows), np.float32), np.zeros((len(rows), nd), np.float32)
    for k in range(len(rows)):
        u, z, d = lib.step_batch(law, y[k:k + 1], r[k:k + 1], z, nd, pp)
        us[k], ds[k] = u[0], d[0]
    return us, ds


def _code(u: float, hello) -> int:
    """io_volts_to_code of io_emu.c: the output code the board writes for u volts."""
    c = min(max(float(u) / float(hello.volts_per_code), -2048.0), 2047.0)
    return hello.zero_code + int(c + 0.5 if c >= 0.0 else c - 0.5)


def _law_runs(build, image, laws):
    """One emulation, one run a law (the cart restarts the plant at each run's open frame);
    returns ``{law: SerialRun}`` and ``{law: output codes the cart received}``."""
    runs = {}
    with _emulation(build, image) as emu:
        for law in laws:
            runs[law] = board.run_serial(emu.port, law, "square", 2.0, 0.02, N_LAW)
        record = emu.stop()
    writes = record["writes"]
    opens = [i for i, (_, _, flags) in enumerate(writes) if flags & board.CART_OUT_OPEN]
    assert len(opens) == len(laws), opens
    codes = {law: [c for _, c, _ in writes[i + 1:i + 1 + N_LAW]] for law, i in zip(laws, opens)}
    return runs, codes


@pytest.mark.arm
@pytest.mark.slow
@pytest.mark.parametrize("gains", ["fixed", "runtime"])
def test_every_law_runs_itself_and_commands_what_the_law_computes(build, single_lib, gains):
    """For every law lfjc knows, on the fixed-gain and the runtime-gain image: the board
    acknowledges that law, and every logged u and diagnostic, and every output code the cart
    received, is what the generated law (baked gains, or the _p functions with the default
    gains) computes on the host from the same measurements, bit for bit."""
    import numpy as np
    from lfjc.derive import CONTROLLERS
    runs, codes = _law_runs(build, EMU_IMAGES[gains], CONTROLLERS)
    for law in CONTROLLERS:
        res = runs[law]
        nd = len(board.diag_names(law))
        assert res.hello.runtime_gains == (gains == "runtime")
        assert res.controller == law
        assert res.end["exit_code"] == 0 and len(res.rows) == N_LAW, (law, res.end)
        assert all(len(vals) == 6 + nd for _, vals in res.rows), law
        v = np.array([vals for _, vals in res.rows], np.float32)
        u, d = _replay(single_lib, law, res.rows, _p_default(law) if gains == "runtime" else None)
        assert np.abs(u).max() > 0.1, law     # the law acted: a wrong law cannot agree by accident
        np.testing.assert_array_equal(v[:, 5], u, err_msg=f"u of {law} on {EMU_IMAGES[gains]}")
        np.testing.assert_array_equal(v[:, 6:], d, err_msg=f"diag of {law} on {EMU_IMAGES[gains]}")
        assert codes[law] == [_code(x, res.hello) for x in u], law


@pytest.mark.arm
def test_the_board_reports_every_law_and_refuses_any_other(build):
    """The hello frame lists exactly the laws lfjc knows, with the diagnostic row of the
    largest; on the runtime-gain image an unknown law is refused, and without an accepted
    'ctrl' no law runs: 'start' is refused and nothing reaches the cart."""
    from lfjc.derive import CONTROLLERS
    for image in EMU_IMAGES.values():
        with _emulation(build, image) as emu:
            with board.Link(emu.port) as link:
                h = link.hello()
                assert sorted(h.controllers) == sorted(CONTROLLERS), (image, h.controllers)
                assert h.ndiag_max == max(len(board.diag_names(c)) for c in CONTROLLERS)
                for bad in ("ctrl pid", "ctrl LQI", "ctrl lqi2", "start 10"):
                    with pytest.raises(board.BoardError, match="refused"):
                        link.command(bad)
                if h.runtime_gains:
                    with pytest.raises(board.BoardError, match="refused"):
                        link.command("gain 0 1")     # no law chosen: no gains to set
                assert link.command("ctrl lqi") == b"ctrl lqi"
            record = emu.stop()
        assert record["writes"] == [], image


def test_the_host_runs_only_a_law_it_knows_and_the_board_reports():
    from dataclasses import replace
    from lfjc.derive import CONTROLLERS
    h = board.Hello("emu", "dac", 4, 20, True, 1000, 1e-3, 10 ** 9, 0, 2048, 20 / 4096, 0.0,
                    tuple(sorted(CONTROLLERS)), "0" * 64)
    for law in CONTROLLERS:
        board.check_controller(h, law)
    for hello, law, what in ((h, "pid", "unknown controller"),
                             (replace(h, controllers=("agdi", "gdi", "lqr")), "lqi", "has no lqi"),
                             (replace(h, controllers=()), "agdi", "has no agdi"),
                             (replace(h, controllers=(*CONTROLLERS, "pid")), "agdi", "another tree"),
                             (replace(h, controllers=("agdi", "agdi")), "agdi", "another tree")):
        with pytest.raises(board.BoardError, match=what):
            board.check_controller(hello, law)


def test_numbers_sent_to_the_board_are_ones_its_parser_takes(cfg):
    """The gains and reference values ``run_serial`` sends: at most 15 significant digits
    (``link_parse_number``) and every digit of the board's single precision."""
    import numpy as np

    from lfjc.derive import CONTROLLERS, build_controller
    values = [float(v) for c in CONTROLLERS for v in build_controller(c, cfg).p] + [0.30000000000000004, 0.02]
    for v in values:
        text = board.board_number(v)
        assert len(text.split("e")[0].lstrip("-").replace(".", "").lstrip("0")) <= 15, text
        assert np.float32(float(text)) == np.float32(v), (v, text)
    with pytest.raises(board.BoardError):
        board.board_number(float("nan"))
