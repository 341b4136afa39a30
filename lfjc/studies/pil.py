"""Processor in the loop: the generated controller on an emulated Cortex-M4F, the plant here.

The controller runs in a bare-metal image (``firmware_harness/mcu/``) on QEMU's
``mps2-an386`` machine; the plant (the CasADi ``plant_step`` Function, compiled, in double
precision) runs on the host. They exchange one frame each way per sample through two host
FIFOs that the image opens with ARM semihosting (one trap per frame, no serial framing):

    host -> MCU   y_k (4), ref_k (5)                in the image's lfjc_real
    MCU -> host   status, SysTick ticks, u_k, diag_k

Sensing is ideal: ``y_k`` is the true plant state ``x_k``, as in ``lfjc simulate --sensor
ideal``, so a double-precision PIL run must reproduce the host simulation. The references
are computed on the host (``reference_samples``) and sent with each frame. For the single
image, ``y_k`` and ``ref_k`` are rounded to float on the way and ``u_k`` (already clamped to
the voltage limit by the generated step) comes back as a float.

Timing: QEMU runs with ``-icount shift=10`` (every instruction advances virtual time by
exactly 1024 ns) and the image reads the SysTick counter around each ``lfjc_<name>_step``.
A calibration block of 65,537 instructions (a ``nop`` loop written in assembly), timed the
same way at start-up, converts ticks to instructions, so the per-step count is exact and
deterministic. It counts executed instructions, not Cortex-M4 cycles.
"""

from __future__ import annotations

import dataclasses
import os
import select
import shutil
import struct
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lfjc.core import project
from lfjc.hardware.harness import HarnessError, build_error_line, image_size, make_images, stop_signals_raise

if TYPE_CHECKING:
    from lfjc.sim.simulate import SimResult

# Where these are: lfjc.core.project (the project directory, else the packaged copies).
MCU_DIR = project.FIRMWARE_DIR / "mcu"
BUILD_DIR = project.BUILD_ROOT / "mcu"
GENERATED_DIR = project.GENERATED_DIR
PRECISIONS = ("double", "single")
MACHINE = "mps2-an386"
ICOUNT_SHIFT = 10
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm", "make")
INSTALL_HINT = "install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"

# Frame layouts of firmware_harness/mcu/pil_link.h (little-endian).
HELLO = struct.Struct("<8s6I8s64s")
REPLY_HEAD = struct.Struct("<II")
BYE = struct.Struct("<8sII")
MAGIC, BYE_MAGIC = b"LFJCPIL1", b"LFJCBYE1"
TO_MCU, FROM_MCU = "to_mcu.fifo", "from_mcu.fifo"


class PilError(HarnessError):
    """The PIL images could not be built or run; the message is one line."""


def missing_tools() -> str | None:
    """``None`` when the cross toolchain, newlib and QEMU are installed, else one line
    saying what to install."""
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if not missing:
        r = subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
                            "-print-file-name=libm.a"], capture_output=True, text=True)
        if not Path(r.stdout.strip()).is_absolute():
            missing.append("newlib for arm-none-eabi")
    if not missing:
        return None
    hint = INSTALL_HINT + (" make" if "make" in missing else "")
    return f"processor-in-the-loop needs {', '.join(missing)}: {hint} (Debian packages)"


def image_path(controller: str, precision: str, build_dir: Path | None = None) -> Path:
    return Path(build_dir or BUILD_DIR) / f"pil_{controller}_{precision}.elf"


def build_images(build_dir: Path | None = None, generated_dir: Path | None = None) -> Path:
    """Build (incrementally, with ``make``) the six PIL images into ``build_dir`` (default
    ``build/mcu/``) from ``generated_dir`` (default ``generated_c/``).

    The generated files are compiled with the flags their manifest records. A lock file
    serialises concurrent builds of the same directory.
    """
    why = missing_tools()
    if why:
        raise PilError(why)
    generated_dir = Path(generated_dir or GENERATED_DIR).resolve()
    if not (generated_dir / "lfjc_api.h").exists() or not (generated_dir / "single" / "lfjc_api.h").exists():
        raise PilError(f"{generated_dir} has no generated code (double and single/): run 'lfjc codegen' first")
    build_dir = Path(build_dir or BUILD_DIR).resolve()
    p = make_images(MCU_DIR, build_dir, generated_dir, generated_dir)
    if p.returncode != 0:
        raise PilError(f"building the PIL images failed: {build_error_line(p)}")
    return build_dir


@dataclass
class Hello:
    real_size: int
    nz: int
    ndiag: int
    ticks_empty: int
    ticks_cal: int
    cal_instructions: int
    controller: str
    config_sha256: str

    @property
    def ticks_per_instruction(self) -> float:
        return (self.ticks_cal - self.ticks_empty) / self.cal_instructions

    def instructions(self, ticks) -> np.ndarray:
        """Instructions executed across a measurement of ``ticks`` SysTick ticks."""
        return np.rint((np.asarray(ticks, float) - self.ticks_empty) / self.ticks_per_instruction).astype(np.int64)


class McuSession:
    """One QEMU process serving one controller image over the PIL link.

    Use as a context manager: QEMU is killed on leaving it, whatever happened.
    ``step(y, ref) -> (u, diag, ticks)`` runs one sample; ``finish()`` closes the link and
    returns the image's ``(samples, stack_used_bytes)``.
    """

    def __init__(self, elf: Path, timeout: float = 30.0):
        qemu = shutil.which("qemu-system-arm")
        if qemu is None:
            raise PilError(missing_tools() or f"qemu-system-arm not found: {INSTALL_HINT}")
        self.elf = Path(elf).resolve()
        if not self.elf.exists():
            raise PilError(f"{self.elf} not found: build the PIL images first")
        self.timeout = timeout
        self.proc = None
        self._rx = self._tx = -1
        self._tmp = tempfile.TemporaryDirectory(prefix="lfjc-pil-")
        d = Path(self._tmp.name)
        self._stderr = open(d / "qemu.stderr", "w+b")
        try:
            os.mkfifo(d / TO_MCU)
            os.mkfifo(d / FROM_MCU)
            # The reader end first, non-blocking: it neither waits for QEMU nor makes QEMU wait.
            self._rx = os.open(d / FROM_MCU, os.O_RDONLY | os.O_NONBLOCK)
            self.proc = subprocess.Popen(
                [qemu, "-machine", MACHINE, "-nodefaults", "-display", "none", "-monitor", "none",
                 "-serial", "null", "-net", "none", "-semihosting-config", "enable=on,target=native",
                 "-icount", f"shift={ICOUNT_SHIFT},align=off,sleep=off", "-kernel", str(self.elf)],
                cwd=d, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr,
                # Its own process group: a Ctrl-C in the terminal reaches lfjc only, which
                # then stops QEMU itself (close()), instead of QEMU dying under a running
                # exchange and the run failing with a misleading link error.
                process_group=0)
            self._tx = self._open_writer(d / TO_MCU)
            self.hello = self._read_hello()
        except BaseException:
            self.close()
            raise
        self._real = np.dtype("<f8" if self.hello.real_size == 8 else "<f4")
        self._reply_len = REPLY_HEAD.size + (1 + self.hello.ndiag) * self.hello.real_size

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _qemu_said(self) -> str:
        try:
            self._stderr.seek(0)
            lines = [ln for ln in self._stderr.read().decode(errors="replace").splitlines() if ln.strip()]
        except (OSError, ValueError):
            lines = []
        return f" (qemu: {lines[-1].strip()})" if lines else ""

    def _check_alive(self, what: str) -> None:
        rc = self.proc.poll()
        if rc is not None:
            raise PilError(f"QEMU exited with status {rc} while {what}{self._qemu_said()}")

    def _open_writer(self, path: Path) -> int:
        # O_NONBLOCK open of a FIFO's write end fails (ENXIO) until the image opens the
        # read end: poll for it rather than block on a QEMU that may have died.
        deadline = time.monotonic() + self.timeout
        while True:
            try:
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
                os.set_blocking(fd, True)
                return fd
            except OSError as exc:
                if exc.errno != 6:  # ENXIO
                    raise
            self._check_alive("waiting for the image to open the link")
            if time.monotonic() > deadline:
                raise PilError(f"the image did not open the link within {self.timeout:g} s{self._qemu_said()}")
            time.sleep(0.002)

    def _read_exact(self, n: int, what: str) -> bytes:
        buf = bytearray()
        deadline = time.monotonic() + self.timeout
        while len(buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise PilError(f"no answer from the image within {self.timeout:g} s while {what}{self._qemu_said()}")
            ready, _, _ = select.select([self._rx], [], [], min(left, 0.5))
            if not ready:
                self._check_alive(what)
                continue
            try:
                chunk = os.read(self._rx, n - len(buf))
            except BlockingIOError:
                continue
            if not chunk:
                self.proc.wait(timeout=2)
                self._check_alive(what)
                raise PilError(f"the image closed the link while {what}{self._qemu_said()}")
            buf += chunk
        return bytes(buf)

    def _read_hello(self) -> Hello:
        raw = HELLO.unpack(self._read_exact(HELLO.size, "waiting for its hello"))
        if raw[0] != MAGIC:
            raise PilError(f"{self.elf.name} speaks another PIL protocol ({raw[0]!r}, expected {MAGIC!r}): rebuild it")
        return Hello(*raw[1:7], raw[7].rstrip(b"\0").decode(), raw[8].decode(errors="replace"))

    def step(self, y, ref):
        """One sample: send ``y`` (4) and ``ref`` (5), return ``(u, diag, ticks)``."""
        frame = np.concatenate([np.asarray(y, float), np.asarray(ref, float)]).astype(self._real)
        os.write(self._tx, frame.tobytes())
        data = self._read_exact(self._reply_len, "serving a sample")
        status, ticks = REPLY_HEAD.unpack_from(data)
        vals = np.frombuffer(data, self._real, offset=REPLY_HEAD.size).astype(float)
        if status != 0:
            raise PilError(f"{self.hello.controller}_step on the MCU returned {status}")
        return vals[0], vals[1:], ticks

    def finish(self):
        """Close the link; return ``(samples, stack_used_bytes)`` reported by the image."""
        os.close(self._tx)
        self._tx = -1
        magic, samples, stack = BYE.unpack(self._read_exact(BYE.size, "closing the link"))
        if magic != BYE_MAGIC:
            raise PilError(f"bad closing frame {magic!r} from the image")
        try:
            rc = self.proc.wait(timeout=self.timeout)
        except subprocess.TimeoutExpired:
            raise PilError(f"QEMU did not exit within {self.timeout:g} s after the run") from None
        if rc != 0:
            raise PilError(f"QEMU exited with status {rc} after the run{self._qemu_said()}")
        return samples, stack

    def close(self) -> None:
        """Kill QEMU if it still runs and remove the link; safe to call more than once."""
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
        for fd in (self._tx, self._rx):
            if fd >= 0:
                os.close(fd)
        self._tx = self._rx = -1
        self._stderr.close()
        self._tmp.cleanup()


@dataclass
class PilResult:
    sim: SimResult                 # the run; u and diag as the MCU computed them
    step_instructions: np.ndarray  # (N,) instructions per lfjc_<name>_step on the MCU
    precision: str
    image: Path
    stack_used: int                # bytes, high-water mark on the MCU
    ticks_per_instruction: float


def run_pil(cfg, controller: str, reference: str, duration: float, precision: str = "double",
            build_dir: Path | None = None, generated_dir: Path | None = None, frequency=None,
            amplitude=None, timeout: float = 30.0, build: bool = True) -> PilResult:
    """A closed-loop run with the controller on the emulated MCU and the plant on the host.

    The images are (re)built first unless ``build=False`` (``build_dir``, ``generated_dir``:
    see :func:`build_images`). ``timeout`` bounds every wait on QEMU (s); QEMU is killed
    whatever happens.
    """
    from lfjc.derive import build_controller
    from lfjc.model import plant_step
    from lfjc.signals.reference import reference_samples
    from lfjc.sim.simulate import SimResult, native

    if precision not in PRECISIONS:
        raise PilError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    law = build_controller(controller, cfg)
    if build:
        with stop_signals_raise():  # make is killed on the way out
            build_images(build_dir, generated_dir)
    elf = image_path(controller, precision, build_dir)
    T_s = cfg.sampling.T_s
    n = int(round(duration / T_s))
    if n < 1:
        raise PilError(f"duration {duration!r} s is shorter than one sample")
    rc = cfg.reference
    t = np.arange(n) * T_s
    refs = reference_samples(reference, t, rc.frequency if frequency is None else frequency,
                             rc.amplitude if amplitude is None else amplitude, rc.offset)
    plant = native(plant_step(cfg, T_s, cfg.sampling.rk4_substeps))
    nd = len(law.diag_names)
    xs, us = np.empty((n, 4)), np.empty(n)
    diag, ticks = np.empty((n, nd)), np.empty(n, np.int64)
    x = np.zeros(4)
    x_next, u_in = np.empty(4), np.empty(1)
    # A stop signal (SIGINT, SIGTERM, SIGHUP) raises Stopped here. QEMU holds no state
    # worth saving (the plant is here, no log is written until the run is complete), so it
    # is killed at once when the block unwinds, and its link and temporary folder removed.
    with stop_signals_raise(), McuSession(elf, timeout) as mcu:
        h = mcu.hello
        if h.controller != controller or h.real_size != (8 if precision == "double" else 4):
            raise PilError(f"{elf.name} holds {h.controller} in {h.real_size * 8}-bit reals: rebuild it")
        if h.config_sha256 != cfg.sha256:
            raise PilError(f"{generated_dir or GENERATED_DIR} was not generated from {cfg.path}: "
                           f"run 'lfjc codegen --config {cfg.path}'")
        if h.ndiag != nd or h.nz != law.nz:
            raise PilError(f"{elf.name} was built from another {controller} law (nz {h.nz}, ndiag {h.ndiag}; "
                           f"expected {law.nz}, {nd}): run 'lfjc codegen'")
        if h.ticks_per_instruction < 2:
            raise PilError(f"timer resolution too coarse to count instructions ({h.ticks_per_instruction:.3g} "
                           f"ticks per instruction)")
        for k in range(n):
            xs[k] = x
            us[k], diag[k], ticks[k] = mcu.step(x, refs[k])  # ideal sensing: y_k = x_k
            u_in[0] = us[k]
            plant.call([x, u_in], [x_next])
            x = x_next.copy()
        samples, stack = mcu.finish()
    if samples != n:
        raise PilError(f"the image served {samples} samples, expected {n}")
    sim = SimResult(t, refs, xs, xs.copy(), us, diag, tuple(law.diag_names), controller, "ideal", T_s)
    return PilResult(sim, h.instructions(ticks), precision, elf, stack, h.ticks_per_instruction)


def csv_result(res: PilResult):
    """The run as a SimResult whose last column is ``mcu_step_instructions``, for ``lfjc.io.logs.write_csv``
    (same columns as ``lfjc simulate`` before it)."""
    s = res.sim
    return dataclasses.replace(s, diag=np.column_stack([s.diag, res.step_instructions]),
                               diag_names=(*s.diag_names, "mcu_step_instructions"))


def report(cfg, duration: float, build_dir: Path | None = None, generated_dir: Path | None = None) -> str:
    """The table of docs/performance.md: per controller and precision, the image size, the
    instructions per step on the MCU (square and sine runs together), the stack high-water
    mark, and the agreement with the host (double) or with double (single)."""
    from lfjc.derive import CONTROLLERS, build_controller
    from lfjc.sim.metrics import compute_metrics
    from lfjc.sim.simulate import ClosedLoop

    build_dir = build_images(build_dir, generated_dir)
    rows = ["controller precision   text   data    bss  instr/step mean    max  stack B  check",
            "---------- ---------  -----  -----  -----  ---------------  -----  -------  -----"]
    for c in CONTROLLERS:
        law = build_controller(c, cfg)
        runs = {(p, ref): run_pil(cfg, c, ref, duration, p, build_dir, generated_dir, build=False)
                for p in PRECISIONS for ref in ("square", "sine")}
        for p in PRECISIONS:
            sz = image_size(image_path(c, p, build_dir))
            n = np.concatenate([runs[(p, ref)].step_instructions for ref in ("square", "sine")])
            stack = max(runs[(p, ref)].stack_used for ref in ("square", "sine"))
            checks = []
            for ref in ("square", "sine"):
                s = runs[(p, ref)].sim
                if p == "double":
                    h = ClosedLoop(cfg, law, "ideal").run_refs(s.ref)
                    err = max(np.abs(s.x - h.x).max(), np.abs(s.u - h.u).max())
                    checks.append(f"{ref} max|PIL-sim| {err:.1e}")
                else:
                    d = runs[("double", ref)].sim
                    itae = [compute_metrics(r.t, r.ref[:, 0], r.x[:, 0], r.x[:, 1], r.u)["itae_xc"] for r in (s, d)]
                    checks.append(f"{ref} ITAE dev {abs(itae[0] / itae[1] - 1):.1e}")
            rows.append(f"{c:<10} {p:<9}  {sz['text']:5d}  {sz['data']:5d}  {sz['bss']:5d}  {n.mean():15.0f}  "
                        f"{n.max():5d}  {stack:7d}  {', '.join(checks)}")
    return "\n".join(rows)


if __name__ == "__main__":  # the older spelling of `lfjc report pil`: the command line parses the arguments
    import os
    import sys
    os.execv(sys.executable, [sys.executable, "-m", "lfjc.cli", "report", "pil", *sys.argv[1:]])
