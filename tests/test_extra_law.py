"""A law added through its card alone (derive/cards.py): a PD law on the cart position, in one
file outside the package (tests/data/pd_law.py), named by ``LFJC_EXTRA_LAWS``. Nothing else is
edited: the CLI offers it, the simulator runs it, ``lfjc codegen`` writes its C and the C list
of laws, the host harness built from that tree runs it and logs it, and the STM32 runtime-gain
image built from it reports and runs it (under QEMU)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

CHECKOUT = Path(__file__).resolve().parent.parent
PLUGIN = CHECKOUT / "tests" / "data" / "pd_law.py"

pytestmark = [pytest.mark.slow, pytest.mark.system]


def _env(tmp: Path) -> dict:
    plugin_dir = tmp / "plugin"
    plugin_dir.mkdir(exist_ok=True)
    shutil.copy(PLUGIN, plugin_dir / "pd_law.py")
    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(plugin_dir), os.environ.get("PYTHONPATH")])),
            "LFJC_EXTRA_LAWS": "pd_law:CARD"}


def _lfjc(env, *args):
    return subprocess.run([sys.executable, "-m", "lfjc.cli", *args], capture_output=True, text=True, env=env,
                          cwd=CHECKOUT)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pd")
    env = _env(tmp)
    p = _lfjc(env, "codegen", "--out", str(tmp / "gen"))
    assert p.returncode == 0, p.stderr
    return tmp, env


def test_the_cli_and_the_simulator_take_the_law(generated):
    tmp, env = generated
    p = _lfjc(env, "simulate", "--controller", "pd", "--reference", "square", "--duration", "2",
              "--log", str(tmp / "s.csv"))
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp / "s.csv.json").read_text())["controller"] == "pd"
    # without the card the law does not exist
    plain = {k: v for k, v in env.items() if k != "LFJC_EXTRA_LAWS"}
    p = _lfjc(plain, "simulate", "--controller", "pd", "--duration", "1", "--log", str(tmp / "t.csv"))
    assert p.returncode == 2 and "pd" in p.stderr and not (tmp / "t.csv").exists()


def test_codegen_writes_the_law_and_the_host_harness_runs_it(generated):
    tmp, env = generated
    gen = tmp / "gen"
    assert "X(pd, PD)" in (gen / "lfjc_laws.h").read_text()
    assert (gen / "lfjc_pd.c").exists() and (gen / "single" / "lfjc_pd.c").exists()
    fw = tmp / "fw"
    for cmd in (["cmake", "-S", str(CHECKOUT / "firmware_harness"), "-B", str(fw), f"-DLFJC_GENERATED_DIR={gen}",
                 "-DCMAKE_BUILD_TYPE=Release", "-DLFJC_WITH_QUANSER=OFF"],
                ["cmake", "--build", str(fw), "--target", "lfjc_fw", "-j2"]):
        p = subprocess.run(cmd, capture_output=True, text=True)
        assert p.returncode == 0, p.stdout[-2000:] + p.stderr
    p = subprocess.run([str(fw / "lfjc_fw"), "--daq", "sim", "--fast", "--controller", "pd", "--reference", "square",
                        "--duration", "2", "--log", str(tmp / "h.csv")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    side = json.loads((tmp / "h.csv.json").read_text())
    assert (side["controller"], side["exit_reason"], side["steps"]) == ("pd", "completed", 2000)


@pytest.mark.arm
def test_the_stm32_runtime_gain_image_reports_and_runs_the_law(generated):
    from lfjc.hardware import board
    why = board.missing_tools(board.TOOLS + ("qemu-system-arm",))
    if why:
        pytest.skip(why)
    tmp, env = generated
    script = f"""
from pathlib import Path
from lfjc.hardware import board, emulation
gen = Path({str(tmp / 'gen')!r})
b = board.build_images(Path({str(tmp / 'stm')!r}), gen, images=["lfjc_stm32f4_emu_gains"])
with emulation.Emulation(b / "lfjc_stm32f4_emu_gains.elf", generated_dir=gen, build_dir=b) as emu:
    res = board.run_serial(emu.port, "pd", "square", 0.2, 0.02, 300)
print(",".join(res.hello.controllers), res.end["exit_code"], len(res.rows))
"""
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=CHECKOUT)
    assert p.returncode == 0, p.stderr[-3000:]
    laws, code, rows = p.stdout.split()
    assert "pd" in laws.split(",") and (code, rows) == ("0", "300")
