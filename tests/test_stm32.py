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

import pytest

from lfjc.hardware import board
from lfjc.cli import main
from lfjc.hardware.harness import GENERATED_DIR, SOURCE_DIR
from lfjc.io.logs import read_log
from lfjc.sim.metrics import compute_metrics

_why = board.missing_tools(board.TOOLS + ("qemu-system-arm", "cmake", "gcc"))
if _why:  # in CI (CI=true) a skip fails the run
    pytest.skip(_why, allow_module_level=True)

ZERO = 2048
IMAGES = ("lfjc_stm32f4", "lfjc_stm32f4_pwm", "lfjc_stm32f4_gains", "lfjc_stm32f4_emu", "lfjc_stm32f4_emu_gains")


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    return board.build_images(tmp_path_factory.mktemp("stm32f4"))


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
    return board.Emulation(build / f"{image}.elf", build_dir=build, **kw)


def _last_write(record):
    seq, code, flags = record["writes"][-1]
    return code, flags


def test_images_fit_the_board_and_start_in_flash(build):
    for name in IMAGES:
        elf = build / f"{name}.elf"
        size = board.image_size(elf)
        assert size["text"] + size["data"] <= 512 * 1024, (name, size)
        assert size["data"] + size["bss"] <= 128 * 1024 - 16 * 1024, (name, size)
        sp, reset = struct.unpack("<II", (build / f"{name}.bin").read_bytes()[:8])
        assert sp == 0x20020000, hex(sp)                       # top of the 128 KB SRAM
        assert reset & 1 and 0x08000000 <= reset < 0x08080000, hex(reset)  # Thumb, in flash


def test_ten_seconds_at_1khz_zero_missed_and_host_harness_itae(build, host_single, tmp_path, capsys):
    log = tmp_path / "board.csv"
    with _emulation(build) as emu:
        try:
            rc = main(["run", "--daq", "serial", "--port", emu.port, "--controller", "agdi", "--reference", "square",
                       "--duration", "10", "--log", str(log)])
            record = emu.stop()
        finally:
            emu.cleanup()
    err = capsys.readouterr().err
    assert rc == 0, err
    line = [ln for ln in err.splitlines() if ln.startswith("lfjc: board")][-1]
    assert "timer interrupts 10000, missed 0" in line, line
    side = json.loads((tmp_path / "board.csv.json").read_text())
    assert (side["exit_reason"], side["steps"], side["overruns"], side["last_voltage"]) == ("completed", 10000, 0, 0.0)
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)
    # every sample's output reached the cart: the open frame, 10000 codes, the final 0 V
    assert len(record["writes"]) == 10002

    ref = tmp_path / "host.csv"
    subprocess.run([str(host_single), "--daq", "sim", "--fast", "--controller", "agdi", "--reference", "square",
                    "--duration", "10", "--log", str(ref)], check=True, capture_output=True)
    a, b = read_log(ref), read_log(log)
    from lfjc.core.log_schema import HARNESS_TIMING
    # same columns, but for the host's per-sample timing (the board reports only its worst case)
    assert list(b) == [c for c in a if c not in HARNESS_TIMING]
    assert (a["t"] == b["t"]).all()
    itae = [compute_metrics(d["t"], d["r"], d["y_x_c"], d["y_x_jc"], d["u"])["itae_xc"] for d in (a, b)]
    assert abs(itae[1] / itae[0] - 1) < 0.01, itae


def test_stop_command_ends_the_run_at_the_zero_volt_code(build):
    with _emulation(build) as emu:
        try:
            res = board.run_serial(emu.port, "lqr", "sine", 0.5, 0.02, 5000, stop_after=300)
            record = emu.stop()
        finally:
            emu.cleanup()
    e = res.end
    assert board.CAUSES[e["cause"]][0] == "sigint" and e["exit_code"] == 130
    assert 300 <= e["stop_step"] < 5000 and e["steps"] == len(res.rows) == e["stop_step"]
    assert e["last_code"] == ZERO and e["last_voltage"] == 0.0 and e["missed"] == 0
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)


def test_a_silent_cart_times_out_and_the_output_goes_to_zero_volts(build, tmp_path):
    """The host stops answering after sample 300: the next interrupt finds no frame."""
    with _emulation(build, mute_at=300) as emu:
        try:
            res = board.run_serial(emu.port, "agdi", "square", 0.2, 0.02, 2000)
            record = emu.stop()
        finally:
            emu.cleanup()
    e = res.end
    assert board.CAUSES[e["cause"]][0] == "daq_read_error" and e["detail"] == 1
    assert e["stop_step"] == 301 and e["steps"] == 301 and e["missed"] == 1
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)
    code = board.write_run(res, tmp_path / "r.csv", "agdi", "square", 0.2, 0.02, 2.0, "", "",
                           board.diag_names("agdi"))
    side = json.loads((tmp_path / "r.csv.json").read_text())
    assert code == 16 and side["exit_reason"] == "daq_read_error" and side["last_voltage"] == 0.0
    assert "had not arrived" in side["detail"]


def test_a_non_finite_measurement_stops_at_the_zero_volt_code(build):
    with _emulation(build, nan_at=200) as emu:
        try:
            res = board.run_serial(emu.port, "gdi", "square", 0.2, 0.02, 2000)
            record = emu.stop()
        finally:
            emu.cleanup()
    e = res.end
    assert board.CAUSES[e["cause"]][0] == "sensor_nonfinite" and e["exit_code"] == 11
    assert e["stop_step"] == 200 and e["steps"] == 200          # the NaN sample logs no row
    assert _last_write(record) == (ZERO, board.CART_OUT_FINAL)


def test_a_cpu_fault_drives_the_zero_volt_code(build):
    with _emulation(build) as emu:
        try:
            res = board.run_serial(emu.port, "agdi", "square", 0.2, 0.02, 100000, commands=["crash"])
            record = emu.stop()
        finally:
            emu.cleanup()
    assert res.fault is not None and res.end is None
    ipsr, cfsr, pc, zero = res.fault
    assert ipsr == 6 and cfsr & (1 << 16) and zero == ZERO     # UsageFault, UNDEFINSTR
    assert _last_write(record) == (ZERO, board.CART_OUT_FAULT)


def _itae(res):
    import numpy as np
    t = np.array([k for k, _ in res.rows]) * 1e-3
    v = np.array([vals for _, vals in res.rows])
    return compute_metrics(t, v[:, 0], v[:, 1], v[:, 2], v[:, 5])["itae_xc"]


def test_runtime_gains_image_runs_the_p_functions_and_takes_gain_commands(build):
    """Default gains reproduce the baked law's run; a changed gain changes it."""
    runs = {}
    for name, image, gains in (("baked", board.EMU_IMAGE, None), ("p", "lfjc_stm32f4_emu_gains", None),
                               ("changed", "lfjc_stm32f4_emu_gains", {0: 5000.0})):
        with _emulation(build, image) as emu:
            try:
                runs[name] = board.run_serial(emu.port, "lqr", "square", 0.5, 0.02, 1500, gains=gains)
            finally:
                emu.cleanup()
        assert runs[name].end["exit_code"] == 0 and len(runs[name].rows) == 1500
    assert runs["p"].hello.runtime_gains and not runs["baked"].hello.runtime_gains
    base, p, changed = (_itae(runs[n]) for n in ("baked", "p", "changed"))
    assert abs(p / base - 1) < 1e-3, (p, base)
    assert abs(changed / base - 1) > 0.01, (changed, base)


def test_commands_with_bad_values_are_refused(build):
    with _emulation(build) as emu:
        try:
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
        finally:
            emu.cleanup()


def test_flash_without_a_probe_prints_the_openocd_command(build, monkeypatch, capsys):
    monkeypatch.setattr(board, "stlink_present", lambda: False)
    monkeypatch.setattr(board, "build_images", lambda *a, **k: build)
    rc = main(["flash", "--board", "stm32f4"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1
    want = "openocd" if shutil.which("openocd") else "openocd not found"
    assert want in err[0] and "program" in err[0] and "lfjc_stm32f4.elf" in err[0], err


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
