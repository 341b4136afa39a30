"""Driving the C firmware harness from Python: build it, run it, find its logs.

The harness (``firmware_harness/``, CMake) includes only the headers of ``generated_c/``;
nothing in Python imports from it. ``lfjc build`` configures and builds it into
``build/fw``; ``lfjc run`` executes ``build/fw/lfjc_fw`` with the same arguments.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from lfjc.core import project

# Where these are: lfjc.core.project (the project directory, else the packaged copies).
SOURCE_DIR = project.FIRMWARE_DIR
BUILD_DIR = project.BUILD_ROOT / "fw"
GENERATED_DIR = project.GENERATED_DIR
BINARY = "lfjc_fw"


class HarnessError(RuntimeError):
    """The harness could not be built or run; the message is one line."""


# The signals that stop a run cleanly, in the harness and in ``lfjc`` around it.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

# How long a harness that was sent a stop signal may take to finish. After the signal it
# ends the current cycle, writes 0 V (the motor is stopped from then on), then drains its
# log writer (at most one ring of rows, milliseconds), fsyncs and renames the CSV and the
# sidecar. fsync on a busy or slow disk can take seconds, and killing it then would lose
# exactly the log the signal was meant to keep, so the wait is generous. Only a harness
# that is still running after this is taken as hung and killed; on the rig the board's
# watchdog stops the motor of a killed harness.
STOP_GRACE_S = 10.0


class Stopped(BaseException):
    """A stop signal reached ``lfjc`` while it ran a child it stops itself (``lfjc pil``).
    Not an ``Exception``: like ``KeyboardInterrupt`` it is not caught by ordinary handlers,
    so ``with`` blocks unwind and clean up."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"stopped by {signal.Signals(signum).name}")


@contextmanager
def stop_signal_handlers(handler):
    """Install ``handler(signum)`` for every stop signal (main thread only; elsewhere a
    no-op) and restore the previous handlers on leaving. A signal that is ignored (``lfjc``
    started under nohup, or as a background job of a non-interactive shell) stays ignored,
    as the harness leaves it too."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    try:
        for s in STOP_SIGNALS:
            if signal.getsignal(s) != signal.SIG_IGN:
                old[s] = signal.signal(s, lambda signum, frame: handler(signum))
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def stop_signals_raise():
    """Inside the block a stop signal raises :class:`Stopped` (SIGINT too, instead of
    ``KeyboardInterrupt``), so that the caller can name the signal in its exit code."""
    fired = []

    def raise_stopped(signum):
        if not fired:  # once: a second signal must not interrupt the clean-up
            fired.append(signum)
            raise Stopped(signum)
    with stop_signal_handlers(raise_stopped):
        yield


def build(build_dir: Path = BUILD_DIR, generated_dir: Path = GENERATED_DIR, quiet: bool = True,
          extra_args=()) -> Path:
    """Configure and build the harness; return the path of the ``lfjc_fw`` binary."""
    cmake = shutil.which("cmake")
    if cmake is None:
        raise HarnessError("cmake not found: install cmake (Debian: apt-get install cmake)")
    if not (generated_dir / "lfjc_api.h").exists():
        raise HarnessError(f"{generated_dir} has no generated code: run 'lfjc codegen' first")
    out = subprocess.DEVNULL if quiet else None
    cfg = [cmake, "-S", str(SOURCE_DIR), "-B", str(build_dir), f"-DLFJC_GENERATED_DIR={generated_dir}",
           "-DCMAKE_BUILD_TYPE=Release", *extra_args]
    for cmd in (cfg, [cmake, "--build", str(build_dir), "-j", str(os.cpu_count() or 1)]):
        p = subprocess.run(cmd, stdout=out, stderr=subprocess.PIPE, text=True)
        if p.returncode != 0:
            last = (p.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise HarnessError(f"'{' '.join(cmd[:2])} ...' failed: {last}")
    binary = build_dir / BINARY
    if not binary.exists():
        raise HarnessError(f"build finished but {binary} is missing")
    return binary


def build_error_line(p) -> str:
    """The first line naming an error in a failed build's output (``p``: a finished
    ``subprocess.run`` with text output), or its last line of stderr."""
    lines = [ln for ln in (p.stderr + p.stdout).splitlines() if "error" in ln.lower() and "-Werror" not in ln]
    return (lines or p.stderr.strip().splitlines() or ["(no output)"])[0].strip()


def make_images(source_dir: Path, build_dir: Path, generated_dir: Path, tree_dir: Path, extra=()):
    """``make -C source_dir`` of microcontroller images into ``build_dir`` from the generated
    tree ``tree_dir``, with the warning flags recorded in ``generated_dir``'s manifest (so the
    images are built as the tree is tested); one build at a time per ``build_dir`` (a lock).
    Returns the finished ``subprocess.run``."""
    import fcntl
    import json

    build_dir.mkdir(parents=True, exist_ok=True)
    cmd = ["make", "-C", str(source_dir), f"BUILD={build_dir}", f"GEN={tree_dir}", "-j", str(os.cpu_count() or 1),
           *extra]
    try:
        flags = json.loads((Path(generated_dir) / "manifest.json").read_text())["options"]["cflags"]
    except (OSError, ValueError, KeyError, TypeError):
        flags = {}
    for var, key in (("GEN_CASADI", "casadi"), ("GEN_WRAPPERS", "wrappers"), ("GEN_SINGLE_EXTRA", "single_extra")):
        if isinstance(flags.get(key), list):
            cmd.append(f"{var}={' '.join(flags[key])}")
    with open(build_dir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return subprocess.run(cmd, capture_output=True, text=True)


def image_size(elf: Path) -> dict:
    """``{'text', 'data', 'bss'}`` bytes of a microcontroller image, as ``arm-none-eabi-size`` reports them."""
    out = subprocess.run(["arm-none-eabi-size", "-B", "-d", str(elf)], capture_output=True, text=True, check=True)
    text, data, bss = (int(v) for v in out.stdout.splitlines()[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}
def scenario_file_text(scenario, cfg) -> str:
    """The flat scenario file of ``lfjc_fw --scenario`` (``firmware_harness/src/scenario.h``)
    for a :class:`lfjc.sim.scenario.Scenario`: the simulated plant's parameters (config values
    with the mismatch and viscous terms, then the Coulomb forces), delay, noise, disturbances.
    Numbers as ``repr`` (they read back as the same doubles)."""
    theta = scenario.plant_theta(cfg)
    lines = ["lfjc_fw_scenario 1", f"name {scenario.name}"]
    if scenario.sha256:
        lines.append(f"sha256 {scenario.sha256}")
    lines += [f"delay {float(scenario.delay)!r}",
              "theta " + " ".join(repr(float(v)) for v in theta),
              f"coulomb_velocity {float(scenario.coulomb_velocity)!r}",
              f"noise_std {float(scenario.noise_std)!r}",
              f"noise_seed {int(scenario.noise_seed)}"]
    for d in scenario.disturbances:
        lines.append(f"disturbance {d.kind} {d.shape} {float(d.amplitude)!r} {float(d.time)!r} "
                     f"{float(d.duration)!r}")
    return "\n".join(lines) + "\n"


GAINS_RESERVED = ("controller", "structure_sha256")


def structure_sha256(controller: str, generated_dir: Path = GENERATED_DIR) -> str:
    """``LFJC_<NAME>_STRUCTURE_SHA256`` of the generated law the harness is built from."""
    import re
    h = generated_dir / f"lfjc_{controller}.h"
    m = re.search(rf'#define LFJC_{controller.upper()}_STRUCTURE_SHA256 "([0-9a-f]{{64}})"',
                  h.read_text() if h.exists() else "")
    if m is None:
        raise HarnessError(f"{h}: no LFJC_{controller.upper()}_STRUCTURE_SHA256: regenerate with 'lfjc codegen'")
    return m.group(1)


def gains_file_text(path, law, structure: str) -> tuple[str, dict]:
    """The flat gains file of ``lfjc_fw --gains`` (``firmware_harness/src/gains.h``) from a
    gains TOML, and the gains as ``{name: value}``.

    The TOML holds ``NAME = value`` for any of the law's gain names (``law.param_names``;
    those left out keep the config's value, the ones built into the law), and optionally
    ``controller = "..."`` and ``structure_sha256 = "..."``, checked against the run's law.
    Raises ``ValueError`` with one line on anything else."""
    import math
    import tomllib
    p = Path(path)
    try:
        data = tomllib.loads(p.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ValueError(f"--gains: {p}: no such file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"--gains: {p}: cannot read: {exc}") from None
    if data.get("controller", law.name) != law.name:
        raise ValueError(f"--gains: {p}: gains for controller {data['controller']!r}, the run is {law.name}")
    if data.get("structure_sha256", structure) != structure:
        raise ValueError(f"--gains: {p}: gains for another structure of {law.name} (structure_sha256 "
                         f"{str(data['structure_sha256'])[:12]}..., generated_c/ has {structure[:12]}...)")
    values = dict(zip(law.param_names, (float(v) for v in law.p)))
    for k, v in data.items():
        if k in GAINS_RESERVED:
            continue
        if k not in values:
            raise ValueError(f"--gains: {p}: {k!r} is not a gain of {law.name} ({', '.join(law.param_names)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"--gains: {p}: {k}: expected a finite number, got {v!r}")
        values[k] = float(v)
    lines = ["lfjc_fw_gains 1", f"controller {law.name}", f"structure_sha256 {structure}"]
    lines += [f"gain {n} {values[n]!r}" for n in law.param_names]
    return "\n".join(lines) + "\n", values


def manifest_sha256(generated_dir: Path = GENERATED_DIR) -> str:
    m = generated_dir / "manifest.json"
    return hashlib.sha256(m.read_bytes()).hexdigest() if m.exists() else ""


def binary_path(build_dir: Path = BUILD_DIR) -> Path:
    b = build_dir / BINARY
    if not b.exists():
        raise HarnessError(f"{b} not found: run 'lfjc build' first")
    return b


def _signal_name(n: int) -> str:
    try:
        return signal.Signals(n).name
    except ValueError:
        return f"signal {n}"


def _log_arg(args: list[str]) -> str | None:
    for i, a in enumerate(args[:-1]):
        if a == "--log":
            return args[i + 1]
    return None


def _remove_temporaries(args: list[str], pid: int) -> None:
    """Remove what a killed harness left: ``<log>.tmp.<pid>`` and ``<log>.json.tmp.<pid>``
    (the names of ``firmware_harness/src/runlog.c``)."""
    log = _log_arg(args)
    if log is not None:
        for name in (f"{log}.tmp.{pid}", f"{log}.json.tmp.{pid}"):
            Path(name).unlink(missing_ok=True)


@contextmanager
def reload_signal_handler(on_reload, child):
    """While the block runs, SIGUSR1 to ``lfjc`` calls ``on_reload()`` (which rewrites what the
    harness re-reads) and then forwards SIGUSR1 to ``child()`` (a Popen or None). A
    ``ValueError`` from ``on_reload`` (a bad gains file) prints one note and forwards nothing:
    the harness keeps its gains. Main thread only; elsewhere a no-op."""
    if on_reload is None or threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        try:
            on_reload()
        except ValueError as exc:
            print(f"lfjc: note: {exc}; the harness keeps its gains", file=sys.stderr)
            return
        proc = child()
        if proc is not None and proc.returncode is None:
            proc.send_signal(signal.SIGUSR1)
    old = signal.signal(signal.SIGUSR1, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGUSR1, old)


def run(args: list[str], build_dir: Path = BUILD_DIR, grace_s: float = STOP_GRACE_S, on_reload=None) -> int:
    """Run the harness binary with ``args``; return its exit code (output passes through).

    SIGINT, SIGTERM and SIGHUP sent to ``lfjc`` are forwarded to the harness, which stops
    at its next cycle with 0 V, finishes its log and writes the sidecar with the signal as
    ``exit_reason``; ``lfjc`` waits for that and returns the harness's code (130, 143, 129).
    The harness stays in ``lfjc``'s process group, so a Ctrl-C in a terminal reaches it
    directly as well as forwarded: it keeps the first stop signal and ignores the rest, so
    the copies are harmless. Only a harness still running ``grace_s`` seconds after the
    first signal is killed (see ``STOP_GRACE_S``). ``on_reload``: see
    :func:`reload_signal_handler` (``lfjc run --gains``: SIGUSR1 reloads the gains).
    """
    binary = binary_path(build_dir)
    proc: subprocess.Popen | None = None
    received: list[int] = []

    def forward(signum: int) -> None:
        received.append(signum)
        if proc is not None and proc.returncode is None:
            proc.send_signal(signum)

    with stop_signal_handlers(forward), reload_signal_handler(on_reload, lambda: proc):
        proc = subprocess.Popen([str(binary), *args])
        for signum in received:  # came in while the harness was being started
            proc.send_signal(signum)
        deadline = None
        while True:
            if received and deadline is None:
                deadline = time.monotonic() + grace_s
            try:
                # Short waits so that a signal (handled between them) starts the deadline.
                rc = proc.wait(timeout=0.05 if deadline is None else max(0.0, min(0.05, deadline - time.monotonic())))
                break
            except subprocess.TimeoutExpired:
                if deadline is not None and time.monotonic() >= deadline:
                    proc.kill()
                    proc.wait()
                    _remove_temporaries(args, proc.pid)
                    print(f"lfjc: error: the harness did not stop within {grace_s:g} s of "
                          f"{_signal_name(received[0])}: killed; no log or sidecar written, "
                          f"the output may not have been set to 0 V (on the rig the board watchdog "
                          f"stops the motor)", file=sys.stderr)
                    return 1
    if rc < 0:  # killed by a signal it does not handle (or SIGKILL from elsewhere)
        _remove_temporaries(args, proc.pid)
        print(f"lfjc: error: the harness was killed by {_signal_name(-rc)}; no log or sidecar "
              f"written", file=sys.stderr)
        return 128 - rc
    return rc
