"""The STM32F4 image in emulation, against a host-side virtual cart.

QEMU 7.2 ``netduinoplus2``: the image ``lfjc_stm32f4_emu.elf`` replaces the encoders and the
DAC by frames on USART3 to :func:`serve_cart` (``cart_main`` in a process of its own), which
steps the generated single-precision plant (``generated_c/single/lfjc_plant.c`` compiled with
the host's C compiler) and answers the encoder counts. QEMU runs with
``-icount shift=0,sleep=off``: virtual time advances 1 ns per instruction and jumps to the
next timer event while the core sleeps, so the loop's 1 kHz timer interrupt runs in virtual
time, time stamps count instructions, and the host's speed does not set the loop's rate.
While the image waits for the cart it writes padding into a one-page FIFO (io_emu.c): when
the cart does not read, QEMU's CPU blocks and virtual time stops, so a slow or descheduled
host costs at most a few tens of thousands of guest instructions of the 1,000,000 in a
sample period. The host link of an emulation is :class:`lfjc.hardware.board.Link`'s, as the
board's. :func:`report` gives the figures of ``firmware_harness/stm32f4/README.md``.
"""

from __future__ import annotations

import ctypes
import fcntl
import json
import math
import os
import re
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

from lfjc.hardware.board import (BUILD_DIR, CART_IN_ESTOP, CART_IN_NAN, CART_IN_SYNC, CART_OUT, CART_OUT_FAULT,
                                 CART_OUT_FINAL, CART_OUT_OPEN, CART_OUT_SYNC, CAUSES, EMU_IMAGE, GENERATED_DIR,
                                 ICOUNT_SHIFT, IMAGE, MACHINE, BoardError, Link, build_images, diag_names,
                                 end_frame, run_serial, stamps_to, write_run)
from lfjc.hardware.harness import image_size

# ---- the virtual cart (emulation) -----------------------------------------------------
class Plant:
    """``lfjc_plant_step`` of ``generated_c/single`` (float), compiled with the host's C compiler."""

    def __init__(self, generated_dir: Path | None = None, build_dir: Path | None = None):
        from lfjc.core.native import compile_sources
        single = Path(generated_dir or GENERATED_DIR).resolve() / "single"
        try:   # the hash-checked compile cache of lfjc.core.native (build_dir is not used)
            lib = compile_sources("lfjc_plant_single", [single / "lfjc_plant.c", single / "lfjc_plant_casadi.c"],
                                  [single], ["-O2", "-ffp-contract=off"])
        except (OSError, RuntimeError) as exc:
            raise BoardError(f"the virtual cart's plant: {exc}") from None
        self._lib = ctypes.CDLL(str(lib))
        self._step = self._lib.lfjc_plant_step
        self._step.argtypes = [ctypes.POINTER(ctypes.c_float), ctypes.c_float, ctypes.POINTER(ctypes.c_float)]
        self._step.restype = ctypes.c_int
        self.x = (ctypes.c_float * 4)()
        self._next = (ctypes.c_float * 4)()

    def reset(self):
        for i in range(4):
            self.x[i] = 0.0

    def step(self, u: float) -> None:
        if self._step(self.x, u, self._next) != 0:
            raise BoardError("lfjc_plant_step failed")
        ctypes.memmove(self.x, self._next, ctypes.sizeof(self.x))


def encoder_m_per_count(generated_dir: Path | None = None) -> float:
    """LFJC_ENCODER_M_PER_COUNT of ``generated_c/single`` as the C float it is there."""
    api = (Path(generated_dir or GENERATED_DIR) / "single" / "lfjc_api.h").read_text()
    m = re.search(r"#define\s+LFJC_ENCODER_M_PER_COUNT\s+([0-9.eE+-]+)f", api)
    if m is None:
        raise BoardError("LFJC_ENCODER_M_PER_COUNT not found in generated_c/single/lfjc_api.h")
    return struct.unpack("<f", struct.pack("<f", float(m.group(1))))[0]


def serve_cart(path: str, record: Path, generated_dir: Path | None = None, build_dir: Path | None = None,
               mute_at: int = -1, nan_at: int = -1, ready=None, estop_at: int = -1, offset_at: int = -1,
               offset_v: float = 0.0) -> None:
    """The virtual cart on the emulation's cart link (QEMU's USART3 pipe chardev ``path``).

    Each output frame of sample k (a DAC code) is held for one period: the plant steps once
    under it and the encoder counts of sample k+1 go back, ``floor(x / K_enc + 0.5)`` as in
    the host harness's virtual cart. From sample ``mute_at`` on the cart stops answering;
    the counts of sample ``nan_at`` carry the NaN test flag, those from sample ``estop_at`` on
    the E-stop input open; from sample ``offset_at`` on the plant gets ``offset_v`` volts on
    top of the command (a matched disturbance, as a scenario's ``voltage`` or, divided by
    the force per volt, ``cart_force``). On EOF the frames received are
    written to ``record`` (JSON)."""
    plant = Plant(generated_dir, build_dir)
    k_enc = encoder_m_per_count(generated_dir)
    # QEMU's pipe chardev: it reads PATH.in and writes PATH.out (both opened read-write,
    # so neither open waits). One page of FIFO capacity bounds the padding the image can
    # write while this process does not read (see io_emu.c).
    rx = os.open(path + ".out", os.O_RDONLY)
    fcntl.fcntl(rx, 1031, 4096)            # F_SETPIPE_SZ
    tx = os.open(path + ".in", os.O_WRONLY)
    if ready is not None:
        ready()
    writes, buf = [], bytearray()
    k = -1              # sample of the next counts to send
    zero = 2048
    lsb = 20.0 / 4096.0
    running = False

    def counts_frame(kk: int) -> bytes:
        c = [int(math.floor(float(plant.x[i]) / k_enc + 0.5)) for i in (0, 1)]
        flags = (CART_IN_NAN if kk == nan_at else 0) | (CART_IN_ESTOP if 0 <= estop_at <= kk else 0)
        body = struct.pack("<BBiiB", CART_IN_SYNC, kk & 0xFF, c[0], c[1], flags)
        return body + bytes([sum(body) & 0xFF])

    def send(data: bytes) -> None:
        while data:
            data = data[os.write(tx, data):]

    try:
        while True:
            chunk = os.read(rx, 65536)
            if not chunk:
                break
            buf += chunk
            while True:
                i = buf.find(CART_OUT_SYNC)      # skips the padding (0x00)
                if i < 0:
                    buf.clear()
                    break
                del buf[:i]
                if len(buf) < CART_OUT.size:
                    break
                sync, seq, code, flags, chk = CART_OUT.unpack_from(buf)
                if sum(buf[:5]) & 0xFF != chk:
                    del buf[0]
                    continue
                del buf[:CART_OUT.size]
                writes.append((seq, code, flags))
                if flags & CART_OUT_OPEN:
                    plant.reset()
                    k = 0
                    running = True
                    send(counts_frame(0))
                elif flags & (CART_OUT_FINAL | CART_OUT_FAULT):
                    running = False
                elif running:
                    if mute_at >= 0 and k >= mute_at:
                        continue
                    plant.step((code - zero) * lsb + (offset_v if 0 <= offset_at <= k else 0.0))
                    k += 1
                    send(counts_frame(k))
    finally:
        os.close(rx)
        os.close(tx)
        tmp = Path(str(record) + ".tmp")
        tmp.write_text(json.dumps({"writes": writes}))
        tmp.replace(record)


class Emulation:
    """QEMU running the emulation image with the virtual cart on USART3; ``port`` is its host
    link (USART2) for :class:`Link` or ``lfjc run --daq serial --port``. QEMU and the cart
    are killed on leaving, whatever happened; ``cart_record()`` then gives the frames the
    cart received."""

    def __init__(self, elf: Path, generated_dir: Path | None = None, build_dir: Path | None = None,
                 mute_at: int = -1, nan_at: int = -1, icount_shift: int = ICOUNT_SHIFT, estop_at: int = -1,
                 offset_at: int = -1, offset_v: float = 0.0):
        qemu = shutil.which("qemu-system-arm")
        if qemu is None:
            raise BoardError("the emulation needs qemu-system-arm: install qemu-system-arm (Debian package)")
        self._tmp = tempfile.TemporaryDirectory(prefix="lfjc-stm32-")
        d = Path(self._tmp.name)
        self.port = f"unix:{d / 'link.sock'}"
        self.record = d / "cart.json"
        self.qemu = self.cart = None
        self._stderr = open(d / "qemu.stderr", "w+b")
        try:
            for end in ("in", "out"):
                os.mkfifo(d / f"cart.{end}")
            self.qemu = subprocess.Popen(
                [qemu, "-machine", MACHINE, "-nodefaults", "-display", "none", "-monitor", "none",
                 "-serial", "null", "-serial", f"unix:{d / 'link.sock'},server=on,wait=off",
                 "-chardev", f"pipe,id=cart,path={d / 'cart'}", "-serial", "chardev:cart",
                 "-icount", f"shift={icount_shift},align=off,sleep=off", "-kernel", str(Path(elf).resolve())],
                cwd=d, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr)
            spec = {"path": str(d / "cart"), "record": str(self.record),
                    "generated_dir": str(Path(generated_dir or GENERATED_DIR)),
                    "build_dir": str(Path(build_dir or BUILD_DIR)), "mute_at": int(mute_at), "nan_at": int(nan_at),
                    "estop_at": int(estop_at), "offset_at": int(offset_at), "offset_v": float(offset_v)}
            self.cart = subprocess.Popen(
                [sys.executable, "-c", "import sys; from lfjc.hardware.emulation import cart_main; sys.exit(cart_main())"],
                env={**os.environ, CART_SPEC_ENV: json.dumps(spec)}, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE)
            # The FIFO's capacity must be set before the image writes to it.
            ready, _, _ = select.select([self.cart.stdout], [], [], 60.0)
            if not ready or self.cart.stdout.readline().strip() != b"ready":
                raise BoardError("the virtual cart did not start")
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.cleanup()

    def close(self):
        for p in (self.qemu, self.cart):
            if p is not None and p.poll() is None:
                if p is self.cart:
                    try:
                        p.wait(timeout=0.2)
                        continue
                    except subprocess.TimeoutExpired:
                        pass
                p.kill()
            if p is not None:
                p.wait()
        self.qemu = None
        if self.cart is not None:
            self.cart.stdout.close()
            self.cart = None
        self._stderr.close()

    def stop(self) -> dict:
        """End QEMU, let the cart write its record, return it."""
        if self.qemu is not None and self.qemu.poll() is None:
            self.qemu.kill()
            self.qemu.wait()
        if self.cart is not None:
            try:
                self.cart.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.cart.kill()
                self.cart.wait()
        return json.loads(self.record.read_text()) if self.record.exists() else {"writes": []}

    def cleanup(self):
        """close() and remove the emulation's temporary files (what leaving ``with`` does)."""
        self.close()
        self._tmp.cleanup()


def kill_host_and_observe(emu: Emulation, host: subprocess.Popen, ready: bytes = b"running\n",
                          timeout: float = 30.0) -> tuple:
    """SIGKILL ``host`` (a process running a run on ``emu``'s host link, its stdout a pipe) once
    it printed ``ready``; then a second session on the same link, sending nothing, reads the rest
    of the orphaned run. Returns ``(end, status, hello)``: the run's end frame
    (:func:`lfjc.hardware.board.end_frame`), then the board's status and hello frame. A host that
    never got ready (or had ended before the kill) or a run without an end frame within
    ``timeout`` s is a :class:`lfjc.hardware.board.BoardError`."""
    try:
        if host.stdout.readline() != ready or host.poll() is not None:
            raise BoardError("the host did not start its run")
    finally:
        host.send_signal(signal.SIGKILL)
        host.wait()
        host.stdout.close()
    with Link(emu.port) as link:
        f = link.frame(timeout)
        while f is not None and f[0] != "E":
            f = link.frame(timeout)
        if f is None:
            raise BoardError("no end frame after the host died")
        return end_frame(f[1]), link.status(), link.hello()


def report(duration: float = 10.0, build_dir: Path | None = None) -> str:
    """The numbers of firmware_harness/stm32f4/README.md: image sizes, and an emulated run of
    AGDI (square and sine references) with its timer-interrupt accounting and worst-case
    instruction counts."""
    from lfjc.hardware.harness import SOURCE_DIR
    from lfjc.io.logs import read_log
    from lfjc.sim.metrics import compute_metrics

    build = build_images(build_dir)
    host = Path(build) / "fw_single"
    for cmd in (["cmake", "-S", str(SOURCE_DIR), "-B", str(host), f"-DLFJC_GENERATED_DIR={GENERATED_DIR / 'single'}",
                 "-DCMAKE_BUILD_TYPE=Release", "-DLFJC_WITH_QUANSER=OFF"],
                ["cmake", "--build", str(host), "--target", "lfjc_fw", "-j2"]):
        subprocess.run(cmd, check=True, capture_output=True)
    lines = ["image                      text    data     bss"]
    for name in (IMAGE, f"{IMAGE}_pwm", f"{IMAGE}_gains", EMU_IMAGE):
        sz = image_size(build / f"{name}.elf")
        lines.append(f"{name:<24} {sz['text']:6d}  {sz['data']:6d}  {sz['bss']:6d}")
    n = int(round(duration * 1000))
    itaes = []
    lines.append("")
    lines.append("run (agdi, emulation)   interrupts  missed  worst: ISR  entry->output  agdi_step  "
                 "cart wait   [instructions]  stack used")
    for ref, freq in (("square", 0.2), ("sine", 0.2)):
        with Emulation(build / f"{EMU_IMAGE}.elf", build_dir=build) as emu:
            res = run_serial(emu.port, "agdi", ref, freq, 0.02, n, timeout=30)
        e, h = res.end, res.hello
        lines.append(f"{ref:<6} {n:6d} samples     {e['interrupts']:6d}  {e['missed']:6d}  "
                     f"{stamps_to(h, e['worst_isr']):10d}  {stamps_to(h, e['worst_output']):13d}  "
                     f"{stamps_to(h, e['worst_step']):9d}  "
                     f"{stamps_to(h, e['worst_wait']):9d}   {e['stack_used']:6d} B     exit {CAUSES[e['cause']][0]}")
        with tempfile.TemporaryDirectory() as d:
            write_run(res, Path(d) / "b.csv", "agdi", ref, freq, 0.02, duration, "", "", diag_names("agdi"))
            subprocess.run([str(host / "lfjc_fw"), "--daq", "sim", "--fast", "--controller", "agdi", "--reference",
                            ref, "--frequency", repr(freq), "--amplitude", "0.02", "--duration", repr(duration),
                            "--log", str(Path(d) / "h.csv")], check=True, capture_output=True)
            itae = [compute_metrics(c["t"], c["r"], c["y_x_c"], c["y_x_jc"], c["u"])["itae_xc"]
                    for c in (read_log(Path(d) / "b.csv"), read_log(Path(d) / "h.csv"))]
        itaes.append(f"{ref}: ITAE x_c board {itae[0]:.6g}, host harness (single) {itae[1]:.6g}, "
                     f"ratio - 1 = {itae[0] / itae[1] - 1:+.2e}")
    return "\n".join(lines + [""] + itaes)


CART_SPEC_ENV = "LFJC_CART_SPEC"


def cart_main() -> int:
    """The virtual cart process of :class:`Emulation` (``python -c``): its settings come as JSON
    in ``LFJC_CART_SPEC`` (the keyword arguments of :func:`serve_cart`, paths as strings)."""
    spec = json.loads(os.environ[CART_SPEC_ENV])
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        serve_cart(spec.pop("path"), Path(spec.pop("record")), Path(spec.pop("generated_dir")),
                   Path(spec.pop("build_dir")), ready=lambda: print("ready", flush=True), **spec)
    except (BoardError, OSError) as exc:
        print(f"lfjc.hardware.board cart: {exc}", file=sys.stderr)
        return 1
    return 0
