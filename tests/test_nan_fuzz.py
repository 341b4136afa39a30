"""NaN-proof generated laws: the finite guard (lfjc.derive.guard) and a sanitizer fuzz.

``codegen/verify/lfjc_fuzz.c`` is compiled with a fresh generated tree (double and single)
under ``-fsanitize=address,undefined,float-cast-overflow`` at ``-O2`` (no fast-math), then
drives every controller init/step (baked and runtime gains), the plant step and the velocity
filter with random mixes of NaN, +-inf, huge, tiny, denormal and ordinary values. The
driver checks each call (error code exactly on a non-finite input/state/result, u finite
and within the limit, u == 0 and the state unchanged on error, bit-identical results
otherwise) and exits non-zero on the first failure.
"""

from __future__ import annotations

import os
import re
import subprocess

import casadi as ca
import numpy as np
import pytest

from lfjc.codegen import generate
from lfjc.codegen.build import VERIFY_DIR, find_cc
from lfjc.codegen.tree import write_tree
from lfjc.derive import CONTROLLERS
from lfjc.derive.guard import all_finite, guarded, is_finite

CALLS = 25_000  # per function and gain variant: 8 x 25k = 200k step calls per precision
SEED = 20261215
SAN = ["-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all",
       "-fno-omit-frame-pointer"]
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-g", *SAN]


def test_is_finite_separates_every_class_of_value():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [is_finite(x)])
    big = np.finfo(np.float64)
    finite = [0.0, -0.0, 1.0, -1e308, big.max, -big.max, big.tiny, 5e-324, -5e-324]
    for v in finite:
        assert float(f(v)) == 1.0, v
    for v in (np.nan, -np.nan, np.inf, -np.inf):
        assert float(f(v)) == 0.0, v


def test_guard_keeps_outputs_and_flags_any_non_finite_input_or_output():
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    f = ca.Function("f", [x, y], [x[0] * y, 1 / x[1]], ["x", "y"], ["a", "b"])
    g = guarded(f, "g", zero_outputs=("a",))
    assert g.name_out() == ["a", "b", "ok"]
    a, b, ok = g([2.0, 4.0], 3.0)
    assert (float(a), float(b), float(ok)) == (6.0, 0.25, 1.0)
    for args in (([np.nan, 4.0], 3.0), ([2.0, 4.0], np.inf), ([2.0, 0.0], 3.0),  # 1/0 = inf out
                 ([1e308, 4.0], 10.0)):                                           # overflow out
        a, b, ok = g(*args)
        assert float(ok) == 0.0 and float(a) == 0.0, args
    with pytest.raises(ValueError):
        guarded(f, zero_outputs=("nope",))
    assert float(ca.Function("e", [], [all_finite([])])()["o0"]) == 1.0


def _sanitizers_work(cc, tmp_path) -> bool:
    src = tmp_path / "probe.c"
    src.write_text("int main(void) { return 0; }\n")
    r = subprocess.run([cc, *SAN, str(src), "-o", str(tmp_path / "probe")], capture_output=True)
    return r.returncode == 0 and subprocess.run([str(tmp_path / "probe")]).returncode == 0


@pytest.fixture(scope="module")
def tree(cfg, tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    write_tree(generate(cfg), root / "gen")
    return root


@pytest.mark.parametrize("precision", ("double", "single"))
@pytest.mark.slow
def test_nan_fuzz_of_every_generated_function_under_sanitizers(tree, precision, tmp_path):
    cc = find_cc()
    if cc is None or not _sanitizers_work(cc, tmp_path):
        pytest.skip("needs gcc with AddressSanitizer and UBSan (apt-get install gcc)")
    src = tree / "gen" / ("single" if precision == "single" else "")
    exe = tmp_path / f"fuzz_{precision}"
    cmd = [cc, *CFLAGS, f"-I{src}", *(["-DLFJC_SINGLE"] if precision == "single" else []),
           str(VERIFY_DIR / "lfjc_fuzz.c"), *sorted(str(p) for p in src.glob("*.c")), "-lm",
           "-o", str(exe)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    r = subprocess.run([str(exe), str(CALLS), str(SEED)], capture_output=True, text=True, env=env,
                       timeout=300)
    assert r.returncode == 0 and "all checks held" in r.stdout, r.stdout[-2000:] + r.stderr[-3000:]
    assert "runtime error" not in r.stderr and "Sanitizer" not in r.stderr, r.stderr[-3000:]
    # Both paths of every controller function were taken: errors from non-finite inputs,
    # errors from overflow of finite inputs, and calls that succeeded.
    rows = re.findall(r"^lfjc_(\w+?)_(step|step_p) +(\d+) calls, (\d+) LFJC_ERR_NONFINITE "
                      r"\((\d+) of finite inputs\); init (\d+) calls, (\d+) errors$", r.stdout, re.M)
    assert sorted((n, v) for n, v, *_ in rows) == sorted(
        (n, v) for n in CONTROLLERS for v in ("step", "step_p")), r.stdout
    for name, variant, calls, errors, overflows, inits, init_errors in rows:
        calls, errors, overflows = int(calls), int(errors), int(overflows)
        assert calls == CALLS
        assert 0.1 * calls < errors < 0.9 * calls, (name, variant, errors)
        assert overflows > 0, (name, variant)
        assert 0 < int(init_errors) < int(inits), (name, variant)
    assert re.search(rf"^lfjc_plant_step\(_p\) +{CALLS} calls, [1-9]\d* ordinary", r.stdout, re.M)
    assert re.search(rf"^lfjc_vfilter_step +{CALLS} calls, [1-9]\d* ordinary", r.stdout, re.M)


def _unguarded(law, cfg):
    """The raw step_p/init_p as generated before the guard: the law, then the clamp."""
    y, ref = ca.SX.sym("y", 4), ca.SX.sym("ref", 5)
    z, p = ca.SX.sym("z", law.nz), ca.SX.sym("p", law.n_p)
    lim = cfg.limits.voltage_limit
    u, zn, d = law.step(y, ref, z, p)
    step = ca.Function(f"unguarded_{law.name}_step_p", [y, ref, z, p],
                       [ca.fmin(ca.fmax(u, -lim), lim), zn, d])
    init = ca.Function(f"unguarded_{law.name}_init_p", [y, ref, p], [law.init(y, ref, p)])
    return step, init


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.slow
def test_guard_leaves_every_finite_result_bit_identical(cfg, name, tmp_path):
    """Compiled C of the guarded and of the unguarded law, same inputs: the same bits."""
    from lfjc.codegen.casadi_c import casadi_sources
    from lfjc.codegen.functions import controller_functions
    from lfjc.derive import build_controller
    from lfjc.sim.simulate import ClosedLoop
    from test_codegen_equivalence import _controller_inputs, _eval

    cc = find_cc()
    if cc is None:
        pytest.skip("needs a C compiler")
    law = build_controller(name, cfg)
    fs = controller_functions(law, cfg)
    step_u, init_u = _unguarded(law, cfg)
    srcs = {**casadi_sources("guarded", [fs["step_p"], fs["init_p"]]),
            **casadi_sources("unguarded", [step_u, init_u])}
    for fname, text in srcs.items():
        (tmp_path / fname).write_text(text)
    so = tmp_path / "both.so"
    r = subprocess.run([cc, "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-o", str(so),
                        str(tmp_path / "guarded.c"), str(tmp_path / "unguarded.c"), "-lm"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    run = ClosedLoop(cfg, law, "ideal").run("square")
    y, ref, z, p = _controller_inputs(law, run, np.random.default_rng(11))
    g = _eval(ca.external(fs["step_p"].name(), str(so)), y, ref, z, p)
    u = _eval(ca.external(step_u.name(), str(so)), y, ref, z, p)
    assert (g[3] == 1).all(), "finite inputs flagged"
    for i, what in enumerate(("u", "z_next", "diag")):
        assert g[i].tobytes() == u[i].tobytes(), f"{name}: {what} differs from the unguarded law"
    g0 = _eval(ca.external(fs["init_p"].name(), str(so)), y, ref, p)
    u0 = _eval(ca.external(init_u.name(), str(so)), y, ref, p)
    assert (g0[1] == 1).all() and g0[0].tobytes() == u0[0].tobytes()


@pytest.mark.parametrize("flag", ("-ffast-math", "-ffinite-math-only"))
def test_generated_code_refuses_to_compile_without_ieee_comparisons(tree, flag, tmp_path):
    cc = find_cc()
    if cc is None:
        pytest.skip("needs a C compiler")
    src = tree / "gen" / "lfjc_agdi.c"
    r = subprocess.run([cc, "-std=c99", "-O2", flag, f"-I{src.parent}", "-c", str(src), "-o",
                        str(tmp_path / "x.o")], capture_output=True, text=True)
    assert r.returncode != 0 and "must not be compiled with -ffinite-math-only" in r.stderr, r.stderr
    r = subprocess.run([cc, "-std=c99", "-O2", f"-I{src.parent}", "-c", str(src), "-o",
                        str(tmp_path / "x.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
