"""The host killed mid-run, again and again: does the STM32F4 image (in QEMU) reach its 0 V
code within its host timeout every time?

Each try starts a host (``board.run_serial`` in its own process, with its heartbeats) on one
emulation, waits until 600 rows have arrived, kills it with SIGKILL, then a second session
reads the end frame and the status: the run must end as ``watchdog_expired`` (host silent)
with the 0 V code, at most ``host_timeout_ms`` of samples after the last byte of the dead host.

    .venv/bin/python benchmarks/host_kills.py [--kills 20] [--build DIR]
    .venv/bin/python benchmarks/host_kills.py --smoke      (2 kills)
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from timing import smoke_mode  # benchmarks/timing.py

HOST = """
import sys
from lfjc.hardware import board
def on_row(n):
    if n == 600:
        print("running", flush=True)
board.run_serial(sys.argv[1], "lqr", "sine", 0.5, 0.02, 1000000, on_row=on_row)
"""


def one_kill(board, emulation, emu) -> dict:
    host = subprocess.Popen([sys.executable, "-c", HOST, emu.port], stdout=subprocess.PIPE)
    try:
        e, st, h = emulation.kill_host_and_observe(emu, host)
    except board.BoardError as exc:
        raise SystemExit(str(exc)) from None
    return {"cause": board.CAUSES[e["cause"]][0], "detail": e["detail"], "code": e["last_code"],
            "zero": h.zero_code, "state_code": st["code"], "silent_samples": e["stop_step"] - st["last_rx_step"],
            "timeout_ms": st["host_timeout_ms"], "T_ms": 1000.0 / h.sample_rate_hz}


def main(argv=None) -> int:
    smoke = smoke_mode()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--build", help="STM32F4 image directory (default: build them in a temporary one)")
    args = ap.parse_args(argv)
    if smoke:
        args.kills = 2
    from lfjc.hardware import board, emulation
    why = board.missing_tools(board.TOOLS)
    if why:
        print(f"host_kills: {why}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="lfjc-kills-") as tmp:
        build = Path(args.build) if args.build else board.build_images(Path(tmp) / "stm32f4", board.GENERATED_DIR)
        results = []
        with emulation.Emulation(build / f"{board.EMU_IMAGE}.elf", build_dir=build) as emu:
            for _ in range(args.kills):
                results.append(one_kill(board, emulation, emu))
            emu.stop()
    ok = [r for r in results if r["cause"] == "watchdog_expired" and r["detail"] == 4 and r["code"] == r["zero"]
          and r["state_code"] == r["zero"] and r["silent_samples"] * r["T_ms"] <= r["timeout_ms"]]
    worst = max(r["silent_samples"] for r in results)
    print(f"host killed (SIGKILL) mid-run {len(results)} times: the board ended the run at its 0 V code "
          f"within its {results[0]['timeout_ms']} ms host timeout {len(ok)} of {len(results)} times "
          f"(at most {worst} samples after the dead host's last byte)")
    return 0 if len(ok) == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
