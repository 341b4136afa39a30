"""The STM32F4 board: build and flash its image and talk to it over the serial link.

``firmware_harness/stm32f4/`` holds the firmware (README.md there: pins, wiring, bring-up).
Its host link (``link.h``, generated from :mod:`lfjc.core.link_schema`) is text commands one
way and checksummed binary frames the other; :func:`run_serial` starts a run, receives the
log rows and writes the CSV and sidecar of the host harness (``firmware_harness/src/runlog.c``).
The emulation build and its virtual cart are :mod:`lfjc.hardware.emulation`.
"""

from __future__ import annotations

import json
import math
import os
import select
import shutil
import signal
import socket
import struct
import sys
import termios
import time
from dataclasses import dataclass, field
from pathlib import Path

from lfjc.core import link_schema, project, stop_causes
from lfjc.hardware.harness import HarnessError, build_error_line, make_images

# Where these are: lfjc.core.project (the project directory, else the packaged copies).
FW_DIR = project.FIRMWARE_DIR / "stm32f4"
BUILD_DIR = project.BUILD_ROOT / "stm32f4"
GENERATED_DIR = project.GENERATED_DIR
BOARDS = ("stm32f4",)
PROBES = ("stlink",)
IMAGE = "lfjc_stm32f4"
EMU_IMAGE = "lfjc_stm32f4_emu"
MACHINE = "netduinoplus2"
ICOUNT_SHIFT = 0
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-objcopy", "make")
INSTALL_HINT = "install gcc-arm-none-eabi libnewlib-arm-none-eabi (Debian packages)"
BAUD = 2_000_000
FLASH_ADDRESS = 0x08000000

# ---- link.h ---------------------------------------------------------------------------
SYNC = b"\xa5\x5a"
# The frames to the host: one definition, lfjc.core.link_schema (emitted as lfjc_link_frames.h).
LINK_MAGIC = link_schema.MAGIC.encode()
HELLO = struct.Struct(link_schema.fmt("hello"))
END = struct.Struct(link_schema.fmt("end"))
STATUS = struct.Struct(link_schema.fmt("status"))
# RCC_CSR's reset flags (RM0390 6.3.22), as the hello frame reports them.
RESET_FLAGS = {25: "brown-out", 26: "reset pin", 27: "power-on", 28: "software", 29: "independent watchdog",
               30: "window watchdog", 31: "low-power"}
STATES = {0: "idle", 1: "armed", 2: "active", 3: "ended"}
# During a run the board ends it (watchdog_expired, detail 4) after the hello frame's
# host_timeout_ms without a byte from the host: the host sends an empty line (the
# heartbeat: no answer) at most this often, and more often for a shorter timeout.
HEARTBEAT_S = 0.05
# 'stop' is sent until the board acknowledges it: STOP_TRIES times, STOP_ACK_S apart.
STOP_TRIES = 8
STOP_ACK_S = 0.25
FAULT = struct.Struct(link_schema.fmt("fault"))
IO_NAMES = {1: "board", 2: "emu"}
OUTPUT_NAMES = {1: "dac", 2: "pwm"}
DETAILS = {0: None, 1: "the virtual cart's frame had not arrived by the next timer interrupt",
           2: "a virtual cart frame failed its checksum or sequence",
           3: "the board's transmit buffer overflowed: rows were lost",
           4: "no byte from the host within the board's host timeout: the host stopped or hung"}
CART_OUT = struct.Struct("<BBHBB")
CART_IN = struct.Struct("<BBiiBB")
CART_OUT_SYNC, CART_IN_SYNC = 0xC5, 0x3C
CART_OUT_OPEN, CART_OUT_FINAL, CART_OUT_FAULT = 1, 2, 4
CART_IN_NAN = 1
CART_IN_ESTOP = 2


# fw_cause (the board sends its index): (exit_reason, exit code) in enum order, from the one
# definition the image is built from (lfjc.core.stop_causes, emitted as lfjc_stop_causes.h).
CAUSES = tuple((c.name, c.exit_code) for c in stop_causes.CAUSES)
CAUSE_INDEX = {name: i for i, (name, _) in enumerate(CAUSES)}


class BoardError(HarnessError):
    """The board image could not be built, flashed or talked to; the message is one line."""


class PortError(BoardError):
    """The --port given cannot be opened (bad input rather than a board fault)."""


def fletcher16(data: bytes) -> int:
    s1 = s2 = 0
    for b in data:
        s1 = (s1 + b) % 255
        s2 = (s2 + s1) % 255
    return s1 | (s2 << 8)


# ---- building and flashing --------------------------------------------------------------
def missing_tools(tools=TOOLS) -> str | None:
    missing = [t for t in tools if shutil.which(t) is None]
    if not missing:
        return None
    return f"the STM32F4 image needs {', '.join(missing)}: {INSTALL_HINT}" + (" make" if "make" in missing else "")


def build_images(build_dir: Path | None = None, generated_dir: Path | None = None, images=None) -> Path:
    """Build the images (``make``, incremental) from ``generated_dir/single`` into ``build_dir``
    (default ``build/stm32f4``); return the build directory."""
    why = missing_tools()
    if why:
        raise BoardError(why)
    generated_dir = Path(generated_dir or GENERATED_DIR).resolve()
    single = generated_dir / "single"
    if not (single / "lfjc_api.h").exists():
        raise BoardError(f"{single} has no generated code: run 'lfjc codegen' first")
    build_dir = Path(build_dir or BUILD_DIR).resolve()
    p = make_images(FW_DIR, build_dir, generated_dir, single, [f"IMAGES={' '.join(images)}"] if images else [])
    if p.returncode != 0:
        raise BoardError(f"building the STM32F4 image failed: {build_error_line(p)}")
    return build_dir



def output_stage_problem(cfg, variant: str = "") -> str | None:
    """Why the image ``variant`` ("" DAC or "_gains": the DAC stage; "_pwm": the bridge) would
    clamp the law's command below the law's own saturation, or None. The board clamps to the
    smaller of ``[limits].voltage_limit`` and what its stage reaches (``lfjc_board.h``); a law
    whose saturation is above that counts on volts that never arrive (anti-windup, AGDI's
    adaptation freeze)."""
    lim, st = cfg.limits.voltage_limit, cfg.stm32
    reach, what = ((st.pwm_range(), f"[stm32].pwm_supply x pwm_max_duty = {st.pwm_range():g} V")
                   if variant == "_pwm" else (st.output_range, f"[stm32].output_range = +/-{st.output_range:g} V"))
    if lim <= reach:
        return None
    return (f"[limits].voltage_limit = {lim:g} V exceeds what the board's output stage reaches ({what}): "
            f"set [limits].voltage_limit <= {reach:g} and run 'lfjc codegen'")


def openocd_command(elf: Path, probe: str = "stlink") -> list[str]:
    """The OpenOCD call that writes ``elf`` to the NUCLEO-F446RE's flash over its ST-LINK,
    verifies it and resets the board."""
    if probe not in PROBES:
        raise BoardError(f"unknown probe {probe!r} (known: {', '.join(PROBES)})")
    return ["openocd", "-f", "interface/stlink.cfg", "-f", "target/stm32f4x.cfg",
            "-c", f"program {elf} verify reset exit"]


def stlink_present() -> bool:
    """Whether an ST-LINK (USB vendor 0483, products 3748/374b/374e/374f/3752/3753) is attached."""
    products = {"3748", "374b", "374e", "374f", "3752", "3753"}
    for dev in Path("/sys/bus/usb/devices").glob("*"):
        try:
            vendor = (dev / "idVendor").read_text().strip().lower()
            product = (dev / "idProduct").read_text().strip().lower()
        except OSError:
            continue
        if vendor == "0483" and product in products:
            return True
    return False


# ---- the host link -----------------------------------------------------------------------
class Link:
    """The board's host link over a tty (``/dev/ttyACM0``: raw, 8N1, :data:`BAUD`) or a
    socket (``unix:PATH`` or ``tcp:HOST:PORT``, as QEMU's ``-serial`` chardevs give it)."""

    def __init__(self, port: str, timeout: float = 5.0):
        self.port = port
        self.fd = -1
        self._sock = None
        self._buf = bytearray()
        self._last_send = 0.0
        self.last_frame_at = time.monotonic()
        deadline = time.monotonic() + timeout
        try:
            if port.startswith("unix:") or port.startswith("tcp:"):
                while True:
                    try:
                        if port.startswith("unix:"):
                            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                            s.connect(port[5:])
                        else:
                            host, _, p = port[4:].rpartition(":")
                            s = socket.create_connection((host or "localhost", int(p)), timeout=timeout)
                        break
                    except (FileNotFoundError, ConnectionRefusedError):
                        s.close()
                        if time.monotonic() > deadline:
                            raise
                        time.sleep(0.02)
                s.setblocking(False)
                self._sock = s
                self.fd = s.fileno()
            else:
                self.fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
                if not os.isatty(self.fd):
                    raise ValueError("not a terminal (a serial port such as /dev/ttyACM0, or unix:PATH)")
                self._raw_tty(self.fd)
        except (OSError, ValueError, termios.error) as exc:
            self.close()
            why = exc.args[-1] if isinstance(exc, termios.error) and exc.args else exc
            raise PortError(f"--port {port}: cannot open: {why}") from None

    @staticmethod
    def _raw_tty(fd):
        attrs = termios.tcgetattr(fd)
        attrs[0] = 0                                           # iflag
        attrs[1] = 0                                           # oflag
        attrs[2] = termios.CS8 | termios.CREAD | termios.CLOCAL  # cflag: 8N1
        attrs[3] = 0                                           # lflag
        speed = getattr(termios, f"B{BAUD}")
        attrs[4] = attrs[5] = speed
        attrs[6][termios.VMIN] = 0
        attrs[6][termios.VTIME] = 0
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
        termios.tcflush(fd, termios.TCIOFLUSH)

    def close(self):
        if self._sock is not None:
            self._sock.close()
        elif self.fd >= 0:
            os.close(self.fd)
        self._sock = None
        self.fd = -1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def send(self, line: str) -> None:
        data = (line + "\n").encode()
        self._last_send = time.monotonic()
        while data:
            select.select([], [self.fd], [], 1.0)
            try:
                n = os.write(self.fd, data)
            except BlockingIOError:
                continue
            data = data[n:]

    def _fill(self, timeout: float) -> bool:
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return False
        try:
            chunk = os.read(self.fd, 65536)
        except BlockingIOError:
            return True
        if not chunk:
            raise BoardError(f"{self.port}: the link closed")
        self._buf += chunk
        return True

    def frame(self, timeout: float):
        """The next valid frame as ``(type, payload)``, or ``None`` after ``timeout`` s of
        silence. Bytes that do not form a valid frame are skipped."""
        deadline = time.monotonic() + timeout
        while True:
            b = self._buf
            i = b.find(SYNC)
            if i < 0:
                del b[:max(0, len(b) - 1)]
            else:
                del b[:i]
                if len(b) >= 5:
                    n = b[3] | (b[4] << 8)
                    if n > 256:
                        del b[:2]
                        continue
                    if len(b) >= 7 + n:
                        body = bytes(b[2:5 + n])
                        chk = b[5 + n] | (b[6 + n] << 8)
                        if fletcher16(body) == chk:
                            del b[:7 + n]
                            self.last_frame_at = time.monotonic()
                            return chr(body[0]), body[3:]
                        del b[:2]
                        continue
            left = deadline - time.monotonic()
            if left <= 0 or not self._fill(left):
                return None

    def expect(self, kinds: str, timeout: float, what: str):
        """The next frame of a type in ``kinds``; ``X`` (refused) raises with its text."""
        deadline = time.monotonic() + timeout
        while True:
            f = self.frame(max(0.0, deadline - time.monotonic()))
            if f is None:
                raise BoardError(f"{self.port}: no answer from the board within {timeout:g} s ({what})")
            kind, payload = f
            if kind == "X":
                raise BoardError(f"the board refused {what}: {payload.decode(errors='replace')}")
            if kind in kinds:
                return kind, payload

    def heartbeat(self, interval: float = HEARTBEAT_S) -> None:
        """An empty line if nothing was sent for ``interval`` s: during a run the board
        takes any byte as the host's sign of life (no answer)."""
        if time.monotonic() - self._last_send >= interval:
            self.send("")

    def status(self, timeout: float = 5.0) -> dict:
        """The board's ``status``: run state, the output code written last, its host timeout,
        and the end frame of the last run that ended (``end`` None if none has)."""
        self.send("status")
        payload = self.expect("S", timeout, "'status'")[1]
        if len(payload) != STATUS.size:
            raise BoardError(f"the board's status has {len(payload)} bytes, expected {STATUS.size}")
        v = link_schema.unpack("status", payload)
        return {"state": STATES.get(v["state"], "?"), "code": v["code"], "host_timeout_ms": v["host_timeout_ms"],
                "runs_ended": v["runs_ended"], "last_rx_step": v["last_rx_step"],
                "end": v["end"] if v["runs_ended"] else None}

    def command(self, line: str, timeout: float = 5.0) -> bytes:
        """Send ``line``; the text of the board's acceptance (a refusal raises)."""
        self.send(line)
        return self.expect("A", timeout, repr(line))[1]

    def hello(self, timeout: float = 5.0) -> Hello:
        """Ask until the board answers: bytes sent before its USART is enabled are lost (a
        board just reset, an emulation just started)."""
        deadline = time.monotonic() + timeout
        while True:
            self.send("hello")
            f = self.frame(min(0.3, max(0.0, deadline - time.monotonic())))
            while f is not None and f[0] != "H":
                f = self.frame(0.05)
            if f is not None:
                return Hello.parse(f[1])
            if time.monotonic() >= deadline:
                raise BoardError(f"{self.port}: no answer from the board within {timeout:g} s (hello)")


@dataclass
class Hello:
    io: str
    output: str
    real_size: int
    ndiag_max: int
    runtime_gains: bool
    sample_rate_hz: int
    T_s: float
    stamp_hz: int
    cpu_hz: int
    zero_code: int
    volts_per_code: float
    ref_offset: float
    controllers: tuple
    config_sha256: str
    host_timeout_ms: int = 0
    braking_margin: float = 0.0     # the board's supervisor: braking zone factor (0: off)
    rms_limit_v: float = 0.0        # its RMS voltage limit (0: off)
    rms_window_s: float = 0.0
    reset_flags: int = 0            # RCC_CSR bits 24-31 at start (0 in emulation)
    stack_size: int = 0             # bytes reserved for the stack
    estop_input: bool = False       # an E-stop input is checked every sample

    @property
    def reset_causes(self) -> tuple:
        """The reset's causes named from :attr:`reset_flags` (empty: none reported)."""
        return tuple(name for bit, name in RESET_FLAGS.items() if self.reset_flags >> bit & 1)

    @classmethod
    def parse(cls, payload: bytes) -> Hello:
        if len(payload) < 8 or payload[:8] != LINK_MAGIC:
            raise BoardError(f"the board speaks another link protocol ({payload[:8]!r}, this lfjc "
                             f"{LINK_MAGIC!r}): rebuild and flash the image")
        if len(payload) != HELLO.size:
            raise BoardError(f"the board's hello has {len(payload)} bytes, expected {HELLO.size}: "
                             f"rebuild and flash the image")
        v = link_schema.unpack("hello", payload)
        names = v["controllers"].rstrip(b"\0").decode(errors="replace")
        return cls(IO_NAMES.get(v["io"], "?"), OUTPUT_NAMES.get(v["output"], "?"), v["real_size"], v["ndiag_max"],
                   bool(v["runtime_gains"]), v["sample_rate_hz"], v["T_s"], v["stamp_hz"], v["cpu_hz"],
                   v["zero_code"], v["volts_per_code"], v["ref_offset"], tuple(names.split(",")) if names else (),
                   v["config_sha256"].decode(errors="replace"), v["host_timeout_ms"], v["braking_margin"],
                   v["rms_limit_v"], v["rms_window_s"], v["reset_flags"], v["stack_size"], bool(v["estop_input"]))


def check_controller(hello: Hello, controller: str) -> None:
    """Refuse to run ``controller`` on the board that sent ``hello`` unless lfjc knows the law
    (:data:`lfjc.derive.CONTROLLERS`) and the board reports it. The board's list is the laws
    its image runs (``firmware_harness/src/controller_list.h``); one that names a law lfjc
    does not know, or names one twice, comes from an image of another tree and is refused
    whatever the law asked for."""
    from lfjc.derive import CONTROLLERS

    if controller not in CONTROLLERS:
        raise BoardError(f"unknown controller {controller!r} (lfjc has {', '.join(CONTROLLERS)})")
    laws = hello.controllers
    unknown = [c for c in laws if c not in CONTROLLERS]
    if unknown or len(set(laws)) != len(laws):
        raise BoardError(f"the board reports the controllers {','.join(laws)!r}, lfjc has {', '.join(CONTROLLERS)}: "
                         f"its image was built from another tree; flash it again with 'lfjc flash --board stm32f4'")
    if controller not in laws:
        raise BoardError(f"the board has no {controller} controller (it has {', '.join(laws) or 'none'}): "
                         f"flash it again with 'lfjc flash --board stm32f4'")


def end_frame(payload: bytes) -> dict:
    return link_schema.unpack("end", payload)


def stamps_to(hello: Hello, stamps: int) -> int:
    """Time stamps as cycles (board: the DWT cycle counter) or instructions (emulation:
    virtual ns at ``-icount shift=0``, one instruction each)."""
    if hello.io == "emu":
        return int(round(stamps / 2 ** ICOUNT_SHIFT))
    return int(stamps)


def diag_names(controller: str, generated_dir: Path | None = None) -> list[str]:
    """``lfjc_<controller>_diag_names`` of the generated tree, as its manifest lists them."""
    path = Path(generated_dir or GENERATED_DIR) / "manifest.json"
    try:
        laws = json.loads(path.read_text())["laws"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BoardError(f"{path}: no law list ({exc.__class__.__name__}): run 'lfjc codegen' again") from None
    if controller not in laws:
        raise BoardError(f"{path}: no law {controller!r} (the tree has {', '.join(sorted(laws))})")
    return list(laws[controller]["diag_names"])


def _fmt(v: float) -> str:
    return "%.17g" % v


def board_number(v: float) -> str:
    """``v`` as the board's command parser takes it (``link_parse_number``: at most 15
    significant digits, a decimal exponent within +-22): 9 significant digits, which is every
    digit of the single precision the board computes in. ``BoardError`` for a value it cannot
    take (non-finite, or beyond its exponent range)."""
    import math

    import numpy as np

    with np.errstate(over="ignore"):
        single = float(np.float32(v))  # 9 digits of the single-precision value round-trip it exactly
    text = "%.9g" % single
    mant, _, exp = text.partition("e")
    digits = len(mant.lstrip("+-").replace(".", "").lstrip("0") or "0")
    scale = int(exp or 0) - (len(mant.split(".")[1]) if "." in mant else 0)
    if not math.isfinite(single) or digits > 15 or abs(scale) > 22:
        raise BoardError(f"{v!r}: not a number the board's command parser takes (at most 15 digits, "
                         f"a decimal exponent within +-22)")
    return text


@dataclass
class SerialRun:
    rows: list = field(default_factory=list)
    end: dict | None = None
    fault: tuple | None = None
    hello: Hello | None = None
    controller: str | None = None   # the law the board acknowledged ("ctrl <name>")
    wall_time_s: float = 0.0
    detail: str | None = None
    stops_sent: int = 0             # 'stop' commands sent by stop_run
    orphan_stopped: dict | None = None  # end frame of a run found active at connect, which was stopped


def _row(payload: bytes) -> tuple:
    k = struct.unpack_from("<I", payload)[0]
    return k, struct.unpack_from(f"<{(len(payload) - 4) // 4}f", payload, 4)


class _DeferStopSignals:
    """While stopping the board, a further Ctrl-C (or another stop signal) must not cut the
    stop short: in the main thread the stop signals are only noted (``self.seen``) and the
    previous handlers come back on leaving; elsewhere nothing changes (the caller also
    catches a nested ``KeyboardInterrupt``)."""

    def __init__(self):
        self.seen = []
        self._old = {}

    def __enter__(self):
        import threading

        from lfjc.hardware.harness import STOP_SIGNALS
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                try:
                    old = signal.getsignal(sig)
                    if old != signal.SIG_IGN:
                        self._old[sig] = signal.signal(sig, lambda signum, frame: self.seen.append(signum))
                except (ValueError, OSError):
                    pass
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
        self._old.clear()


def stop_run(link, res: SerialRun, tries: int = STOP_TRIES, ack_timeout: float = STOP_ACK_S,
             end_timeout: float = 5.0) -> None:
    """Stop the board's run: ``stop`` until the board acknowledges it (``A stop``, or ``X
    stop: no run is active`` when the run had ended already), at most ``tries`` times
    ``ack_timeout`` apart, then the rows up to the end frame into ``res``. Further stop
    signals meanwhile are held off (:class:`_DeferStopSignals`). ``BoardError`` (one line)
    when no acknowledgement came: the board may still be running."""
    from lfjc.hardware.harness import Stopped

    sent, acked, deadline = 0, False, 0.0
    with _DeferStopSignals():
        while res.end is None and res.fault is None:
            try:
                if not acked and time.monotonic() >= deadline:
                    if sent >= tries:
                        raise BoardError(
                            f"the board did not acknowledge 'stop' ({tries} tries over {tries * ack_timeout:g} s): "
                            f"it may still be running with the amplifier enabled; reset it (its output then "
                            f"goes to 0 V)")
                    link.send("\nstop")   # the newline first ends a line a signal may have cut short
                    sent += 1
                    res.stops_sent = sent
                    deadline = time.monotonic() + ack_timeout
                f = link.frame(max(0.0, deadline - time.monotonic()))
            except (KeyboardInterrupt, Stopped):
                continue   # a further stop signal outside the main thread: the stop goes on
            if f is None:
                if acked:
                    res.detail = res.detail or f"the board acknowledged 'stop' but sent no end frame " \
                                               f"within {end_timeout:g} s"
                    return
                continue
            kind, payload = f
            if kind == "R":
                res.rows.append(_row(payload))
            elif kind == "E":
                res.end = end_frame(payload)
            elif kind == "F":
                res.fault = FAULT.unpack(payload)
                res.detail = "CPU fault on the board (exception %d, CFSR 0x%08x, PC 0x%08x); output at 0 V" \
                    % res.fault[:3]
            elif not acked and ((kind == "A" and payload == b"stop") or (kind == "X" and payload.startswith(b"stop:"))):
                acked = True
                deadline = time.monotonic() + end_timeout


def run_serial(port: str, controller: str, reference: str, frequency: float, amplitude: float, n_steps: int,
               timeout: float = 5.0, gains=None, stop_after: int | None = None, commands=(),
               config_sha256: str | None = None, on_row=None) -> SerialRun:
    """One run on the board at ``port``: ``hello`` (its config must be ``config_sha256`` when
    given; ``controller`` must be a law lfjc knows and the board reports,
    :func:`check_controller`), ``ctrl`` (acknowledged with the law's name), ``ref``, gains,
    ``start N``; rows until the end frame, with a heartbeat to the board at least every
    :data:`HEARTBEAT_S`. ``stop_after`` stops the run after that many rows (as Ctrl-C does);
    extra ``commands`` are sent after the start (tests); ``on_row(n)`` is called with the
    number of rows received after each.

    A stop signal (Ctrl-C: ``KeyboardInterrupt``, or ``lfjc``'s :class:`Stopped`) during the
    run, or ``timeout`` s without a frame, stops the board with :func:`stop_run` (``stop``
    resent until acknowledged) and returns what arrived; the board reports the stop as
    ``sigint``."""
    from lfjc.hardware.harness import Stopped

    res = SerialRun()
    with Link(port, timeout) as link:
        res.hello = h = link.hello(timeout)
        if config_sha256 is not None and h.config_sha256 != config_sha256:
            raise BoardError(f"the board's image was built from another config ({h.config_sha256[:12]}..., "
                             f"expected {config_sha256[:12]}...): flash it again with 'lfjc flash --board stm32f4'")
        if h.io == "board" and h.cpu_hz == 0:   # the emulation's I/O has no clock set-up (0 Hz)
            raise BoardError("the board's clock did not start (no HSE from the ST-LINK's MCO, or the PLL did not "
                             "lock): it runs on its 16 MHz HSI and refuses runs"
                             + (f"; its last reset: {', '.join(h.reset_causes)}" if h.reset_causes else ""))
        check_controller(h, controller)
        st = link.status(timeout)
        if st["state"] != "idle":
            # A run no host reads (its host died; this session's bytes now keep it alive):
            # stopped before this one starts.
            orphan = SerialRun()
            stop_run(link, orphan, end_timeout=timeout)
            res.orphan_stopped = orphan.end
        ack = link.command(f"ctrl {controller}", timeout).decode(errors="replace")
        if ack != f"ctrl {controller}":  # the board names the law it chose
            raise BoardError(f"the board answered {ack!r} to 'ctrl {controller}', not that it runs {controller}: "
                             f"flash it again with 'lfjc flash --board stm32f4'")
        res.controller = controller
        link.command(f"ref {reference} {board_number(frequency)} {board_number(amplitude)}", timeout)
        for i, v in (gains or {}).items():
            if not h.runtime_gains:
                raise BoardError("this image has no runtime gains: flash lfjc_stm32f4_gains")
            link.command(f"gain {i} {board_number(v)}", timeout)
        beat = min(HEARTBEAT_S, h.host_timeout_ms / 5000.0) if h.host_timeout_ms else HEARTBEAT_S
        t0 = time.monotonic()
        stop = False
        try:
            link.command(f"start {n_steps}", timeout)
            for c in commands:
                link.send(c)
            while True:
                link.heartbeat(beat)
                f = link.frame(min(timeout, beat))
                if f is None:
                    if time.monotonic() - link.last_frame_at >= timeout:
                        res.detail = f"no frame from the board for {timeout:g} s"
                        stop = True
                        break
                    continue
                kind, payload = f
                if kind == "R":
                    res.rows.append(_row(payload))
                    if on_row is not None:
                        on_row(len(res.rows))
                    if stop_after is not None and len(res.rows) >= stop_after:
                        stop = True
                        break
                elif kind == "E":
                    res.end = end_frame(payload)
                    break
                elif kind == "F":
                    res.fault = FAULT.unpack(payload)
                    res.detail = "CPU fault on the board (exception %d, CFSR 0x%08x, PC 0x%08x); output at 0 V" \
                        % res.fault[:3]
                    break
        except (KeyboardInterrupt, Stopped):
            stop = True
        while stop:
            try:
                stop_run(link, res, end_timeout=timeout)
                stop = False
            except (KeyboardInterrupt, Stopped):
                continue   # a signal before stop_run held them off: stop again
        res.wall_time_s = time.monotonic() - t0
    return res


def write_run(res: SerialRun, log: Path, controller: str, reference: str, frequency: float, amplitude: float,
              duration: float, config_sha256: str, manifest_sha256: str, names: list[str]) -> int:
    """The CSV and ``LOG.json`` of the host harness from a serial run; returns its exit code."""
    from lfjc.core.atomic import atomic_path, write_text_atomic

    h = res.hello
    ndiag = len(names)
    T_s = float(h.T_s)
    from lfjc.core import log_schema
    header = [*log_schema.MEASURED_LAYOUT, *names]  # the board logs what it measured
    lines = [",".join(header)]
    for i, (k, vals) in enumerate(res.rows):
        if k != i:
            res.detail = res.detail or f"row {i} of the board is sample {k}: rows were lost"
            break
        lines.append(",".join([_fmt(k * T_s), *(_fmt(v) for v in vals[:6 + ndiag])]))
    steps = len(lines) - 1
    end = res.end
    if end is not None and 0 <= end["cause"] < len(CAUSES):
        exit_reason, exit_code = CAUSES[end["cause"]]
        detail = res.detail or DETAILS.get(end["detail"])
        last_voltage = float(end["last_voltage"])
        stop_step = end["stop_step"] if end["stop_step"] >= 0 else None
        if steps != end["steps"]:
            detail = detail or f"the board sent {end['steps']} rows, {steps} arrived"
            exit_reason, exit_code = "log_error", stop_causes.BY_NAME["log_error"].exit_code
    else:
        exit_reason, exit_code = "daq_read_error", stop_causes.BY_NAME["daq_read_error"].exit_code
        detail = res.detail or "the serial link ended without an end frame"
        last_voltage = None
        stop_step = steps
    stamp = float(h.stamp_hz) or math.nan

    def ns(v):
        return int(round(v / stamp * 1e9)) if end is not None and math.isfinite(stamp) else 0

    summary = {
        "config_sha256": h.config_sha256, "manifest_sha256": manifest_sha256 or None, "backend": "serial",
        "board": f"stm32f4-{h.io}", "controller": controller, "sensor": "rig", "reference": reference,
        "frequency": frequency, "amplitude": amplitude, "offset": float(h.ref_offset), "fault": None, "T_s": T_s,
        "duration": duration, "steps": steps, "stop_step": stop_step, "paced": True,
        "realtime": "timer interrupt", "overruns": end["missed"] if end else 0,
        "worst_latency_ns": ns(end["worst_output"]) if end else 0, "wall_time_s": res.wall_time_s,
        "last_voltage": last_voltage, "exit_reason": exit_reason, "exit_code": exit_code, "detail": detail,
        "board_reset_causes": list(h.reset_causes),
        "stack_used_bytes": end["stack_used"] if end else None, "stack_size_bytes": h.stack_size,
        "columns": log_schema.sidecar_columns(header),
    }
    with atomic_path(log) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
        write_text_atomic(Path(str(log) + ".json"), json.dumps(summary, indent=2) + "\n")
    return exit_code


if __name__ == "__main__":  # the older spelling `python -m lfjc.hardware.board report`: `lfjc report board`
    args = sys.argv[1:]
    os.execv(sys.executable, [sys.executable, "-m", "lfjc.cli", "report", "board", *args[args[:1] == ["report"]:]])
