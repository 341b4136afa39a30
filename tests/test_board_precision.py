"""The STM32 images' single-precision arithmetic gives the double computation's results.

The images build the shared supervisor (firmware_harness/src/supervisor.c) with
``-DLFJC_SUP_SINGLE``, convert volts to output codes in float (firmware_harness/stm32f4/
io_code.h), take the reference's t_k and the encoder's metres without double arithmetic
(refsig.c's ref_sample_prepared, fw.c's counts_to_m). Compiled with the host's gcc against
the single-precision generated code (float measurements and commands, as on the board):

- the supervisor in float and in double, over boundary cases of every check (position
  limit, jump, stall, braking zone, voltage clamp, non-finite values, RMS limit) and random
  runs: the same stop causes at the same samples, the same clamped commands and the same
  running mean square, bit for bit;
- io_code_of against the double conversion it replaced, for the DAC and the PWM parameters:
  every float within 256 floats of every code boundary, every 61st float of +-10.1 V and
  non-float doubles here; every float of +-10.1 V in the ``exhaustive`` test;
- ref_sample_prepared against the reference as it was computed, and the float product of
  counts and metres per count against the double one for every |counts| <= 2^24.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lfjc.hardware import board

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
SRC = ROOT / "firmware_harness" / "src"
SINGLE = board.GENERATED_DIR / "single"
FLAGS = ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter"]   # the generated code's style

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

f32 = np.float32


def _build(tmp_path: Path, name: str, sources: list, defs=()) -> Path:
    exe = tmp_path / name
    p = subprocess.run([*FLAGS, *defs, f"-I{SRC}", f"-I{board.FW_DIR}", f"-I{SINGLE}", *map(str, sources),
                        "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return exe


@pytest.fixture(scope="module")
def supervisors(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sup")
    srcs = [DATA / "precision_supervisor.c", SINGLE / "lfjc_plant.c", SINGLE / "lfjc_plant_casadi.c"]
    return _build(tmp, "sup_double", srcs), _build(tmp, "sup_single", srcs, ["-DLFJC_SUP_SINGLE"])


def _run(exe: Path, lines: list[str], args=()) -> list[str]:
    p = subprocess.run([str(exe), *args], input="\n".join(lines) + "\n", capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr
    return p.stdout.splitlines()


def _h(x) -> str:
    return float(f32(x)).hex()


def _ulps(x: float, n: int) -> list:
    """The n floats either side of float32(x), and it."""
    base = f32(x)
    out = [base]
    lo = hi = base
    for _ in range(n):
        lo, hi = np.nextafter(lo, f32(-np.inf)), np.nextafter(hi, f32(np.inf))
        out += [lo, hi]
    return out


def _cases(coast: float, max_step: float, stall: int) -> list[str]:
    L = float(f32(0.3))   # LFJC_POSITION_LIMIT of the single-precision code
    M = float(f32(2.2749e-05))
    out: list[str] = []

    def m(xc, xjc=0.0, vc=0.0, vjc=0.0):
        out.append(f"m {_h(xc)} {_h(xjc)} {_h(vc)} {_h(vjc)}")

    def c(u, rc=0):
        out.append(f"c {rc} {_h(u)}")

    # position limit, each cart, both signs
    for x in _ulps(L, 6):
        for s in (1, -1):
            out.append("init"); m(s * x)
            out.append("init"); m(0.0, s * x)
    # jump: |pos - prev| around max_step (and 3 max_step after two skipped periods)
    prevs = [0.0, 1e-3, -2e-3, 3.7e-3, 0.1, -0.25, 0.29, -0.2999, 517 * M, -4 * M]
    for prev in prevs:
        for sgn in (1, -1):
            for k in range(-48, 49):
                for gap, skip in ((1, 0), (3, 2)):
                    pos = f32(prev + sgn * gap * max_step * (1 + k * 2.0 ** -24))
                    if abs(pos) >= L:
                        continue
                    out.append("init"); m(prev); (out.append(f"skip {skip}") if skip else None); m(pos)
                    out.append("init"); m(0.0, prev); m(0.0, pos)
    # stall: |u| around 0.5 V with the cart's count frozen
    for u in _ulps(0.5, 3):
        for s in (1, -1):
            out.append("init")
            for _ in range(stall + 2):
                m(0.01); c(s * u)
    # braking zone: |pos| + coast * speed around the limit, outward and inward, either cart
    for p in (0.0, 1e-6, 0.05, -0.1, 0.2, 0.2999, -0.29):
        s0 = (L - abs(p)) / coast
        for k in range(-40, 41):
            v = float(f32(s0 * (1 + k * 2.0 ** -22)))
            sp = 1.0 if p >= 0 else -1.0
            for vsign in (sp, -sp):
                out.append("init"); m(p, 0.0, vsign * v, 0.0)
                out.append("init"); m(0.0, p, 0.0, vsign * v)
                out.append("init"); m(p, 0.0, vsign * v * 0.5, v)   # the other cart's speed
    # commands: controller errors, non-finite, the clamp
    out.append("init"); m(0.0)
    for rc in (1, 2, -1):
        c(1.0, rc)
    for u in [np.nan, np.inf, -np.inf, 3.0, 0.0, -0.0, 11.0, -11.0, 1e30, -1e30, *_ulps(10.0, 3), *_ulps(-10.0, 3)]:
        c(u)
    # the clamp lowered to an output stage's reach (the DAC's top code, PWM's capped duty; as
    # io_board.c's IO_VOLTAGE_LIMIT, floats), and a limit above the law's that changes nothing
    for lim in (1798 * 20 / 4096, float(f32(3990 * (10.0 / 4200))), 12.0):
        out.append("init"); out.append(f"limit {lim!r}"); m(0.0)
        for u in [10.0, -10.0, 9.0, -9.0, 8.7, *_ulps(lim, 3), *_ulps(-lim, 3)]:
            c(u)
    # RMS limit (6 V over 10 s): constant and random commands crossing it slowly
    rng = np.random.default_rng(7)
    for u in (6.5, -6.01, 6.0, float(np.nextafter(f32(6.0), f32(7.0)))):
        out.append("init")
        for _ in range(60000 if abs(u) < 6.4 else 25000):
            c(u)
    out.append("init")
    for u in rng.normal(0.0, 6.02, 40000).astype(np.float32):
        c(u)
    # random runs from encoder counts
    for seed in range(3):
        rng = np.random.default_rng(seed)
        counts = np.cumsum(rng.integers(-40, 41, size=(8000, 2)), axis=0)
        out.append("init")
        for (a, b), (va, vb), u in zip(counts, rng.normal(0.0, 0.4, (8000, 2)), rng.normal(0.0, 4.0, 8000)):
            m(f32(f32(a) * f32(M)), f32(f32(b) * f32(M)), va, vb)
            c(u)
    return out


def test_a_lowered_voltage_limit_clamps_there_in_both_precisions(supervisors):
    top = 1798 * 20 / 4096                     # the DAC build's top code, 8.779296875 V
    lines = ["init", f"limit {top!r}", "m 0 0 0 0", f"c 0 {_h(10.0)}", f"c 0 {_h(-9.0)}", f"c 0 {_h(3.0)}",
             "init", "limit 12.0", "m 0 0 0 0", f"c 0 {_h(11.0)}"]
    for exe in supervisors:
        got = [float.fromhex(ln.split()[2]) for ln in _run(exe, lines) if ln.startswith("c ")]
        assert got == [top, -top, 3.0, 10.0], exe.name


def test_the_float_supervisor_decides_as_the_double_one(supervisors):
    dbl, sgl = supervisors
    info_d, info_s = _run(dbl, ["info"]), _run(sgl, ["info"])
    assert info_d == info_s
    _, coast, max_step, stall = info_d[0].split()
    lines = _cases(float.fromhex(coast), float.fromhex(max_step), int(stall))
    a, b = _run(dbl, lines), _run(sgl, lines)
    assert len(a) == len(b) > 300000
    diff = [(i, x, y) for i, (x, y) in enumerate(zip(a, b)) if x != y]
    assert not diff, diff[:10]
    # the cases reach every check's both sides
    causes = {line.split()[1] for line in a}
    names = [name for name, *_ in board.CAUSES]
    for cause in ("running", "position_limit", "sensor_jump", "sensor_stuck", "braking_zone", "voltage_rms",
                  "controller_nonfinite", "controller_error"):
        assert str(names.index(cause)) in causes, cause


@pytest.mark.slow
@pytest.mark.exhaustive
def test_the_exact_square_is_the_double_product_for_every_float(supervisors):
    assert _run(supervisors[1], ["sq"]) == ["sq 0"]


@pytest.fixture(scope="module")
def code_check(tmp_path_factory):
    return _build(tmp_path_factory.mktemp("code"), "code", [DATA / "precision_code.c"])


def test_the_float_volts_to_code_is_the_double_one_at_every_boundary(code_check):
    rng = np.random.default_rng(3)
    extra = [repr(v) for v in rng.uniform(-10.2, 10.2, 20000)]           # doubles that are not floats
    extra += [repr((n + 0.5) * 20 / 4096 * (1 + e)) for n in range(-2049, 2049, 7) for e in (-1e-15, 0, 1e-15)]
    extra += [repr((n + 0.5) * 10 / 4200 * (1 + e)) for n in range(-4201, 4201, 11) for e in (-1e-15, 0, 1e-15)]
    extra += ["nan", "-nan", "inf", "-inf", "1e30", "-1e30", "1e300", "-1e308", "1e-300", "-1e-45", "4.9e-324"]
    out = _run(code_check, extra)
    assert out[-1].endswith("mismatches 0"), out


@pytest.mark.slow
@pytest.mark.exhaustive
def test_the_float_volts_to_code_is_the_double_one_for_every_float(code_check):
    out = _run(code_check, [], ["every"])
    assert out[-1].endswith("mismatches 0"), out


def test_the_prepared_reference_is_the_reference(tmp_path):
    srcs = [DATA / "precision_reference.c", SRC / "refsig.c", SINGLE / "lfjc_reference.c",
            SINGLE / "lfjc_reference_casadi.c"]
    out = _run(_build(tmp_path, "ref", srcs), [])
    assert out[-1].endswith("mismatches 0"), out


def test_float_metres_from_counts_are_the_double_ones():
    m = f32(2.2749e-05)   # LFJC_ENCODER_M_PER_COUNT of the single-precision code
    assert f"{m!r}".startswith("np.float32(2.2749e-05") and "2.2749e-05f" in (SINGLE / "lfjc_api.h").read_text()
    c = np.arange(-(1 << 24), (1 << 24) + 1, dtype=np.int64)
    assert np.array_equal(c.astype(np.float32) * m, (c.astype(np.float64) * np.float64(m)).astype(np.float32))
