"""Coverage-guided fuzzing of the harness's flat-file parsers (firmware_harness/src/scenario.c,
gains.c, rig_profile.c) and of the STM32F4 image's host-link decoder
(firmware_harness/stm32f4/link_parse.c) under AddressSanitizer + UndefinedBehaviorSanitizer.

The fuzzers (firmware_harness/tests/fuzz: the engine fuzz_driver.c, one fuzz_<target>.c each)
are a CMake project of their own, built here into a temporary directory; the harness build
(``lfjc build``) never compiles them. Each target starts from the files the Python writers
produce (``harness.scenario_file_text``, ``harness.gains_file_text``, ``rig.profile_text``,
the command lines of ``board.run_serial``), written here into a temporary directory, and runs
for its share of a fixed budget with a fixed mutation seed (its name's hash). A sanitizer
report, a signal, a hang, a leaked descriptor or a broken property (a parser that accepts a
file must leave the values the format allows: fuzz_<target>.c) fails the test; the failing
input is in the output directory the message names.

Budget: ``LFJC_FUZZ_SECONDS`` seconds of fuzzing in all (default 20), split evenly over the
targets, two at a time; ``LFJC_FUZZ_SEED`` replaces the per-target seeds. A longer run:

    LFJC_FUZZ_SECONDS=1200 .venv/bin/python -m pytest tests/test_fuzz_parsers.py -s

And the fuzzer is not blind: a copy of gains.c with an off-by-one bound (built only here)
must be caught within seconds."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from lfjc.core.config import DEFAULT_CONFIG, parse_config
from lfjc.derive import build_controller
from lfjc.hardware import harness, rig
from lfjc.sim.scenario import SCENARIO_DIR, Scenario, load_scenario

pytestmark = pytest.mark.slow

CHECKOUT = Path(__file__).resolve().parent.parent
FUZZ_DIR = CHECKOUT / "firmware_harness" / "tests" / "fuzz"
GENERATED_DIR = CHECKOUT / "generated_c"
TARGETS = ("scenario", "gains", "gains_single", "rig_profile", "link")
SEEDS_OF = {"gains_single": "gains"}           # the float tree reads the same files
BUDGET_S = float(os.environ.get("LFJC_FUZZ_SECONDS", "20"))
SEED = os.environ.get("LFJC_FUZZ_SEED")
PLANTED_FROM = "if (n >= ctrl->np)"              # gains.c: refuses a gain beyond the law's np
PLANTED_TO = "if (n > ctrl->np)"                 # ... one too late: p[np] is written
DONE = re.compile(r"^DONE (.*)$", re.M)


def _done(stdout: str) -> dict:
    m = DONE.findall(stdout)
    assert m, f"no DONE line in the fuzzer's output:\n{stdout[-2000:]}"
    return {k: float(v) if "." in v else int(v) if v.isdigit() else v
            for k, v in (kv.split("=", 1) for kv in m[-1].split())}


def _asan_missing(tmp: Path) -> str | None:
    """Why gcc cannot build and run an ASan + UBSan program here, or None."""
    if shutil.which("gcc") is None or shutil.which("cmake") is None:
        return "needs gcc and cmake"
    src = tmp / "probe.c"
    src.write_text("int main(void) { return 0; }\n")
    p = subprocess.run(["gcc", "-fsanitize=address,undefined", str(src), "-o", str(tmp / "probe")],
                       capture_output=True, text=True)
    if p.returncode != 0:
        return f"gcc cannot build with -fsanitize=address,undefined: {p.stderr.strip()[:300]}"
    p = subprocess.run([str(tmp / "probe")], capture_output=True, text=True)
    if p.returncode != 0:
        return f"an ASan program does not run here: {p.stderr.strip()[:300]}"
    return None


@pytest.fixture(scope="module")
def fuzzers(tmp_path_factory):
    """The build directory of the fuzz project, with fuzz_gains_planted (gains.c + the bug)."""
    root = tmp_path_factory.mktemp("fuzz_build")
    why = _asan_missing(root)
    if why:
        pytest.skip(why)
    gains_c = (CHECKOUT / "firmware_harness" / "src" / "gains.c").read_text()
    assert gains_c.count(PLANTED_FROM) == 1, f"gains.c no longer has '{PLANTED_FROM}': update the planted bug"
    planted = root / "gains_planted.c"
    planted.write_text(gains_c.replace(PLANTED_FROM, PLANTED_TO))
    build = root / "build"
    for cmd in (["cmake", "-S", str(FUZZ_DIR), "-B", str(build), f"-DLFJC_GENERATED_DIR={GENERATED_DIR}",
                 f"-DLFJC_FUZZ_PLANTED_GAINS_C={planted}"],
                ["cmake", "--build", str(build), "-j2"]):
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, f"{' '.join(cmd)}:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return build


def _edit_rig(text: str, **values) -> str:
    """The config text with [rig] keys set (TOML values as given)."""
    out, in_rig = [], False
    for line in text.splitlines():
        if line.startswith("["):
            in_rig = line.strip() == "[rig]"
        key = line.split("=")[0].strip()
        if in_rig and key in values:
            line = f"{key} = {values[key]}"
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def seeds(tmp_path_factory, cfg):
    """One directory of seed files per target, from the Python writers."""
    root = tmp_path_factory.mktemp("fuzz_seeds")
    d = {t: root / t for t in ("scenario", "gains", "rig_profile", "link")}
    for p in d.values():
        p.mkdir()
    for toml in sorted(SCENARIO_DIR.glob("*.toml")):
        (d["scenario"] / toml.stem).write_text(harness.scenario_file_text(load_scenario(toml), cfg))
    (d["scenario"] / "twin").write_text(harness.scenario_file_text(Scenario.from_twin(cfg), cfg))
    for ctrl in ("agdi", "gdi", "lqi", "lqr"):
        law = build_controller(ctrl, cfg)
        toml = root / f"{ctrl}.toml"
        toml.write_text("".join(f"{n} = {float(v)!r}\n" for n, v in zip(law.param_names, law.p)))
        text, _ = harness.gains_file_text(toml, law, harness.structure_sha256(ctrl))
        (d["gains"] / ctrl).write_text(text)
    default = DEFAULT_CONFIG.read_text()
    (d["rig_profile"] / "default").write_text(rig.profile_text(cfg))
    (d["rig_profile"] / "calibrated").write_text(rig.profile_text(cfg, {"encoder_offsets": [12, -34]},
                                                                  board="q8_usb"))
    variants = {"read_write": dict(io_mode='"read_write"', estop_line="5", estop_active_level="1",
                                   encoder_sign_joint="-1", motor_sign="-1", braking_zone="false"),
                "board_clocked": dict(io_mode='"board_clocked"', board='"qpid_e"', amplifier_gain="3.0",
                                      card_options='"update_rate=fast;enc0_velocity=1"', card_id='"1"',
                                      encoder_channel_cart="2", encoder_channel_joint="3", motor_channel="1")}
    for name, values in variants.items():
        c = parse_config(_edit_rig(default, **values), f"<{name}>")
        (d["rig_profile"] / name).write_text(rig.profile_text(c, {"encoder_offsets": [-2147483647, 2147483647]}))
    # The lines board.run_serial sends (hello, ctrl, ref, gain, start; stop as Ctrl-C does).
    (d["link"] / "run").write_text("hello\nstatus\nctrl agdi\nref square 0.2 0.02\nhost_timeout 250\n"
                                   "start 10000\n\n\nstop\nstop\n")  # empty lines: the host's heartbeat
    law = build_controller("lqr", cfg)
    (d["link"] / "gains").write_text("hello\nctrl lqr\nref sine 0.5 0.01\n"
                                     + "".join(f"gain {i} {float(v):.15g}\n" for i, v in enumerate(law.p))
                                     + "start 2\n")
    return {t: d[SEEDS_OF.get(t, t)] for t in TARGETS}


def _run(exe: Path, seed_dir: Path, out: Path, seconds: float, *extra) -> subprocess.CompletedProcess:
    out.mkdir(parents=True, exist_ok=True)
    cmd = [str(exe), "-max_time", f"{seconds:.2f}", "-out", str(out), *extra]
    if SEED is not None:
        cmd += ["-seed", SEED]
    return subprocess.run([*cmd, str(seed_dir)], capture_output=True, text=True, timeout=seconds + 120)


@pytest.fixture(scope="module")
def results(fuzzers, seeds, tmp_path_factory):
    """Every target run for its share of the budget, two at a time: {target: CompletedProcess}."""
    out = tmp_path_factory.mktemp("fuzz_out")
    share = BUDGET_S / len(TARGETS)
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {t: pool.submit(_run, fuzzers / f"fuzz_{t}", seeds[t], out / t, share) for t in TARGETS}
        return {t: f.result() for t, f in futures.items()}


@pytest.mark.parametrize("target", TARGETS)
def test_fuzzing_finds_no_bug_and_grows_the_coverage(results, target):
    p = results[target]
    assert p.returncode == 0, (f"fuzz_{target} failed (exit {p.returncode}):\n{p.stderr[-6000:]}\n"
                               f"{p.stdout[-1000:]}")
    r = _done(p.stdout)
    print(f"fuzz_{target}: {r['runs']} inputs in {r['seconds']} s, edges {r['seed_edges']} from the "
          f"{r['seeds']} seeds -> {r['edges']}, features {r['seed_features']} -> {r['features']}, "
          f"corpus {r['corpus']}")
    assert r["seeds"] > 0 and r["runs"] > 1000
    assert r["edges"] > r["seed_edges"], f"fuzz_{target}: no edge beyond the seeds' {r['seed_edges']}"


def test_the_fuzzer_finds_a_planted_off_by_one(fuzzers, seeds, tmp_path):
    """gains.c with its gain-count bound one too late: a file with one gain line too many
    writes p[np]. ASan must report it, the input must be saved, and it must pass the real
    parser (the bug is the copy's)."""
    p = _run(fuzzers / "fuzz_gains_planted", seeds["gains"], tmp_path / "out", 15.0)
    assert p.returncode != 0, f"the planted bug was not found:\n{p.stdout[-2000:]}"
    assert "ERROR: AddressSanitizer: heap-buffer-overflow" in p.stderr and "gains_load" in p.stderr, p.stderr[-4000:]
    m = re.search(r"^FAILING INPUT: (.+)$", p.stderr, re.M)
    assert m, p.stderr[-3000:]
    crash = Path(m.group(1))
    assert crash.is_file() and crash.parent == tmp_path / "out"
    print(f"planted bug found: {crash.name} ({crash.stat().st_size} bytes)")
    again = subprocess.run([str(fuzzers / "fuzz_gains_planted"), "-out", str(tmp_path), "-reproduce", str(crash)],
                           capture_output=True, text=True, timeout=60)
    assert again.returncode != 0 and "heap-buffer-overflow" in again.stderr
    fixed = subprocess.run([str(fuzzers / "fuzz_gains"), "-out", str(tmp_path), "-reproduce", str(crash)],
                           capture_output=True, text=True, timeout=60)
    assert fixed.returncode == 0, fixed.stderr[-3000:]
