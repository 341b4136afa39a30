"""Driving the C firmware harness from Python: build it, run it, find its logs.

The harness (``firmware_harness/``, CMake) includes only the headers of ``generated_c/``;
nothing in Python imports from it. ``lfjc build`` configures and builds it into
``build/fw``; ``lfjc run`` executes ``build/fw/lfjc_fw`` with the same arguments.
"""

from __future__ import annotations

import hashlib
import math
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


# The signals that stop a run cleanly, in the harness and in ``lfjc`` around it: every
# catchable signal whose default action would end the process (SIGPIPE, which Python
# ignores, is handled by the harness itself: firmware_harness/src/rt.c).
# SIGUSR1 is one too, except where it reloads gains (reload_signal_handler replaces it there).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR2, signal.SIGUSR1,
                signal.SIGALRM, signal.SIGVTALRM, signal.SIGPROF, signal.SIGXCPU, signal.SIGXFSZ)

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
    import fcntl

    cmake = shutil.which("cmake")
    if cmake is None:
        raise HarnessError("cmake not found: install cmake (Debian: apt-get install cmake)")
    if not (generated_dir / "lfjc_api.h").exists():
        raise HarnessError(f"{generated_dir} has no generated code: run 'lfjc codegen' first")
    out = subprocess.DEVNULL if quiet else None
    cfg = [cmake, "-S", str(SOURCE_DIR), "-B", str(build_dir), f"-DLFJC_GENERATED_DIR={generated_dir}",
           "-DCMAKE_BUILD_TYPE=Release", *extra_args]
    try:
        build_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HarnessError(f"cannot create {build_dir}: {exc.strerror or exc}") from None
    # One build at a time per build directory: two `lfjc build` at once would configure and
    # link over each other (and one could find the binary half written). The second waits.
    with open(build_dir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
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


# A gains file holds at most a few dozen ``NAME = value`` lines (AGDI with the Plestan law:
# 41 gains, about 1.5 kB). 64 KiB is 40 times that and parses in milliseconds; a larger file
# is not a gains file (a log, an image given by mistake: a 50 MB one took 7-19 s to parse),
# and it is refused before it is read, at the start of a run and on a reload (SIGUSR1) alike.
MAX_GAINS_BYTES = 64 << 10


def gains_file_text(path, law, structure: str, cfg=None) -> tuple[str, dict]:
    """The flat gains file of ``lfjc_fw --gains`` (``firmware_harness/src/gains.h``) from a
    gains TOML, and the gains as ``{name: value}``.

    The TOML holds ``NAME = value`` for any of the law's gain names (``law.param_names``;
    those left out keep the config's value, the ones built into the law), and optionally
    ``controller = "..."`` and ``structure_sha256 = "..."``, checked against the run's law.
    It is read like a config (a regular file only, never a FIFO or a device, at most
    ``MAX_GAINS_BYTES``), and the gains must obey the rules of the config ``cfg`` the law was
    built from (``None``: the default config): :func:`gains_problem`. Raises ``ValueError``
    with one line on anything else: at the start of a run and on a reload alike."""
    from lfjc.core.config import (ConfigError, critically_damped, gain_rules, gain_rules_problem, load_config,
                                  parse_toml, read_config_text, shown)
    from lfjc.core.errors import one_line

    p = Path(path)

    def refuse(msg):
        return ValueError(one_line(f"--gains: {msg}"))
    try:
        data = parse_toml(read_config_text(p, "gains file", MAX_GAINS_BYTES), str(p))
    except ConfigError as exc:
        raise refuse(exc) from None
    if data.get("controller", law.name) != law.name:
        raise refuse(f"{p}: gains for controller {shown(data['controller'])}, the run is {law.name}")
    if data.get("structure_sha256", structure) != structure:
        raise refuse(f"{p}: gains for another structure of {law.name} (structure_sha256 "
                     f"{str(data['structure_sha256'])[:12]}..., generated_c/ has {structure[:12]}...)")
    values = dict(zip(law.param_names, (float(v) for v in law.p)))
    for k, v in data.items():
        if k in GAINS_RESERVED:
            continue
        if k not in values:
            raise refuse(f"{p}: {k!r} is not a gain of {law.name} ({', '.join(law.param_names)})")
        try:
            ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(float(v))
        except OverflowError:  # an integer beyond the double range
            ok = False
        if not ok:
            raise refuse(f"{p}: {k}: expected a finite number, got {shown(v)}")
        values[k] = float(v)
    cfg = load_config() if cfg is None else cfg
    rules = gain_rules(cfg, law.param_names)
    for i, j in rules.squared_quarter:  # damping = "critical": c2 from c1, c4 from c3, as in a config
        src, dst = law.param_names[i], law.param_names[j]
        derived = critically_damped(values[src])
        if dst not in data and math.isfinite(derived):  # given, it must be the computed value (gain_rules_problem
            values[dst] = derived                         # below); not finite: src's own bound says why
    problem = gains_problem(law, cfg, values, str(p))
    if problem:
        raise refuse(problem)
    problem = gain_rules_problem(rules, [values[n] for n in law.param_names])  # what lfjc_fw checks
    if problem:
        raise refuse(f"{p}: {problem}")
    lines = ["lfjc_fw_gains 1", f"controller {law.name}", f"structure_sha256 {structure}"]
    lines += [f"gain {n} {values[n]!r}" for n in law.param_names]
    return "\n".join(lines) + "\n", values


# The --fault values the harness takes (firmware_harness/src/cli.c: fault_kinds[],
# parse_fault, parse_latency_fault; main.c: the step within the run). Checked in Python
# first, so that a bad one ends as one ``lfjc: error:`` line before anything runs;
# tests/test_parsers_promises.py keeps this list equal to the C table.
FAULT_KINDS = ("sensor-nan", "sensor-stuck", "sensor-jump", "read-error", "write-error",
               "write-error-sticky", "velocity-huge")
MAX_LATENCY_US = 10_000_000


def fault_problem(text: str, n_steps: int, sensor: str) -> str | None:
    """Why ``--fault text`` would be refused by the harness for a run of ``n_steps`` samples
    with ``sensor`` (``KIND@STEP`` or ``latency@STEP:US[:EVERY]``), or ``None``."""
    import re

    def count(t):
        return int(t) if re.fullmatch(r"[0-9]{1,18}", t) else None
    if text.startswith("latency@"):
        parts = text[len("latency@"):].split(":")
        nums = [count(t) for t in parts]
        if not 2 <= len(parts) <= 3 or None in nums or not 1 <= nums[1] <= MAX_LATENCY_US or \
                (len(nums) == 3 and nums[2] < 1):
            return (f"--fault {text!r}: not latency@STEP:US[:EVERY] (STEP >= 0, 1 <= US <= "
                    f"{MAX_LATENCY_US:.0e}, EVERY >= 1)")
        step = nums[0]
    else:
        kind, at, step_text = text.partition("@")
        if not at:
            return f"--fault {text!r}: not KIND@STEP"
        if kind not in FAULT_KINDS:
            return f"--fault {text!r}: unknown kind {kind!r} ({', '.join(FAULT_KINDS)})"
        step = count(step_text)
        if step is None:
            return f"--fault {text!r}: step {step_text!r} is not a sample index >= 0"
        if kind == "velocity-huge" and sensor != "ideal":
            return f"--fault {text!r}: velocity-huge needs --sensor ideal (rig velocities come from the filter)"
    if step >= n_steps:
        return f"--fault {text!r}: step {step} is past the last sample ({n_steps - 1})"
    return None


def scenario_harness_problem(scenario, cfg) -> str | None:
    """Why the harness's virtual cart would refuse ``scenario`` (beyond what
    :func:`lfjc.sim.scenario.parse_scenario` and ``check_scenario`` already hold it to): its
    reader (firmware_harness/src/scenario.c) needs every plant parameter of the simulated
    plant > 0, where the config allows a damping of 0. ``None`` if it takes it."""
    from lfjc.model import PARAM_NAMES

    theta = scenario.plant_theta(cfg)
    for n, v in zip(PARAM_NAMES, theta):
        if not v > 0:
            return (f"--scenario {scenario.path or scenario.name}: [plant].{n} as the scenario simulates it "
                    f"= {float(v)!r}: the virtual cart needs every plant parameter > 0 "
                    f"(give [friction].viscous_{'jc' if n == 'B_eqjc' else 'c'} > 0)")
    return None


def gains_problem(law, cfg, values: dict, where: str) -> str | None:
    """Why the gains ``values`` (``{name: value}``, every gain of ``law``) break the rules the
    config ``cfg`` sets for them, or ``None``. A gain that is a config key (GDI, AGDI: the
    ``[two_loop]`` and ``[agdi]`` keys) is checked by the config's own validation, the config
    with the gains in it (:meth:`lfjc.core.config.Config.replace`: bounds, choices, rules such
    as ``C_hat0_o <= C_hat_max_o``); the state-feedback gains of LQR and LQI, computed from the
    Bryson budgets, have no key: they must stabilize the sampled model their design solves the
    Riccati equation on (the spectral radius of its closed loop below 1), as the computed
    gains do."""
    import dataclasses

    from lfjc.core.config import Config, ConfigError

    by_section = {}
    for name, v in values.items():
        sec = next((s for s, obj in cfg.sections.items()
                    if name in {f.name for f in dataclasses.fields(obj)}), None)
        if sec is not None:
            by_section.setdefault(sec, {})[name] = v
    if by_section:
        new = Config(where, cfg.sha256, cfg.sections)
        try:
            for sec, changes in by_section.items():
                new = new.replace(sec, **changes)
        except ConfigError as exc:
            return str(exc)
        return None
    return _feedback_gains_problem(law, cfg, values, where)


def _feedback_gains_problem(law, cfg, values: dict, where: str) -> str | None:
    import numpy as np

    from lfjc.derive.lqr import delay_augmented, zoh
    from lfjc.model import linearize

    K = np.array([values[n] for n in law.param_names], dtype=float)
    A, B = linearize(cfg)
    Ad, Bd = zoh(A, B, cfg.sampling.T_s)
    if law.name == "lqi":
        from lfjc.derive.lqi import augmented_model
        delay = int(cfg.lqi.design_delay)
        Aa, Ba = augmented_model(cfg, delay)
        K = K[:Aa.shape[0]]
        model = f"the sampled plant with the integral state{' and one sample of delay' if delay else ''}"
    elif K.size == 5:
        Aa, Ba = delay_augmented(Ad, Bd)
        model = "the sampled plant with one sample of delay ([lqr].design = \"delay\")"
    elif K.size == 4:
        Aa, Ba = Ad, Bd
        model = "the sampled plant"
    else:
        return None
    with np.errstate(all="ignore"):
        M = Aa - Ba @ K[None, :]
        rho = float(np.max(np.abs(np.linalg.eigvals(M)))) if np.all(np.isfinite(M)) else math.inf
    if rho < 1.0:
        return None
    base = dict(zip(law.param_names, (float(v) for v in law.p)))
    changed = [n for n in law.param_names if values[n] != base[n]] or list(law.param_names)
    given = ", ".join(f"{n} = {values[n]!r}" for n in changed)
    return (f"{where}: {given}: the {law.name} loop on {model} is unstable with these gains "
            f"(spectral radius {rho:.4g}, must be below 1)")


def manifest_sha256(generated_dir: Path = GENERATED_DIR) -> str:
    m = generated_dir / "manifest.json"
    return hashlib.sha256(m.read_bytes()).hexdigest() if m.exists() else ""


def binary_path(build_dir: Path = BUILD_DIR) -> Path:
    """The harness binary, if it exists and no other user could have put it there (it and its
    directory are the user's and not writable by others: :mod:`lfjc.core.trust`)."""
    from lfjc.core.trust import untrusted
    b = build_dir / BINARY
    if not b.exists():
        raise HarnessError(f"{b} not found: run 'lfjc build' first")
    why = untrusted(build_dir, "build directory") or untrusted(b, "harness binary")
    if why:
        raise HarnessError(f"{why}: not run (rebuild it with 'lfjc build' in a directory of yours)")
    if not _takes_options(b, REQUIRED_OPTIONS):
        raise HarnessError(f"{b} was built from older sources than this lfjc (it has no "
                           f"{', '.join(REQUIRED_OPTIONS)}): in a project, update its firmware_harness/ "
                           f"(lfjc init --force replaces the files init wrote, configs/ included: keep a copy of "
                           f"your edits), then run 'lfjc build'")
    return b


# Options of lfjc_fw that lfjc relies on (firmware_harness/src/cli.c); a binary built before
# they existed is refused with the fix, rather than failing on an unknown option.
REQUIRED_OPTIONS = ("--stop-with-parent",)
_OPTIONS_SEEN: dict = {}


def _takes_options(binary: Path, options) -> bool:
    """Whether ``binary --help`` lists every one of ``options`` (asked once per binary file)."""
    st = binary.stat()
    key = (str(binary), st.st_mtime_ns, st.st_size)
    if key not in _OPTIONS_SEEN:
        try:
            p = subprocess.run([str(binary), "--help"], capture_output=True, text=True, timeout=30)
            text = p.stdout + p.stderr
        except (OSError, subprocess.SubprocessError):
            text = ""
        _OPTIONS_SEEN[key] = text
    return all(o in _OPTIONS_SEEN[key] for o in options)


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
    """Remove what a killed harness left: ``<log>.tmp.<pid>.XXXXXX`` and
    ``<log>.json.tmp.<pid>.XXXXXX`` (the names of ``firmware_harness/src/runlog.c``)."""
    import glob
    log = _log_arg(args)
    if log is not None:
        for prefix in (f"{log}.tmp.{pid}.", f"{log}.json.tmp.{pid}."):
            for name in glob.glob(glob.escape(prefix) + "?" * 6):  # mkstemp's six random characters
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
        except Exception as exc:  # noqa: BLE001  (a reload never ends the run: any failure is a note)
            text = str(exc) if isinstance(exc, ValueError) else f"--gains: reload failed: {type(exc).__name__}"
            print(f"lfjc: note: {text.splitlines()[0] if text else 'reload failed'}; the harness keeps its gains",
                  file=sys.stderr)
            return
        proc = child()
        if proc is not None and proc.returncode is None:
            proc.send_signal(signal.SIGUSR1)
    old = signal.signal(signal.SIGUSR1, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGUSR1, old)


@contextmanager
def _stopped_on_the_way_out(child, args, grace_s):
    """However the block is left by an exception (a failure inside ``lfjc`` itself, an
    interrupt), the harness ``child()`` is stopped first: SIGTERM, which it answers with 0 V
    and a complete log, and only if it is still running ``grace_s`` later, SIGKILL. ``lfjc``
    never ends leaving a harness behind it."""
    try:
        yield
    except BaseException:
        proc = child()
        if proc is not None and proc.poll() is None:
            try:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=grace_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                    _remove_temporaries(args, proc.pid)
            except BaseException:  # a second interrupt during the stop: kill, never orphan
                proc.kill()
                proc.wait()
                raise
        raise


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

    with stop_signal_handlers(forward), reload_signal_handler(on_reload, lambda: proc), \
            _stopped_on_the_way_out(lambda: proc, args, grace_s):
        # --stop-with-parent: should lfjc end in a way it cannot handle (SIGKILL, a crash),
        # the harness, handed to another parent, stops at 0 V with a complete log by itself.
        proc = subprocess.Popen([str(binary), *args, "--stop-with-parent", str(os.getpid())])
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
