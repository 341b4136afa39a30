"""The numbers emitted into generated_c/ do not depend on the CPU (lfjc.model.extended,
docs/generated-c-api.md "Constants independent of the CPU").

The slow test derives the gains and filter matrices and runs ``lfjc codegen --out`` in
subprocesses, each under another CPU dispatch: every OpenBLAS core type this CPU can execute
(``OPENBLAS_CORETYPE``), and glibc's and numpy's dispatch masked (``GLIBC_TUNABLES``,
``NPY_DISABLE_CPU_FEATURES``). Every tree must be byte for byte the checked-in generated_c/
and every derived number bit for bit the one of this process. Each run also reports what
it ran on, so a mask that did not take effect fails the test instead of passing it.

The fast tests: the extended-precision results round to the same doubles when solved again
at more digits, agree with scipy's double-precision ones, and keep structural zeros exact.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from lfjc.core.config import load_config

CHECKOUT = Path(__file__).resolve().parent.parent
GENERATED = CHECKOUT / "generated_c"
CONFIG = CHECKOUT / "configs" / "lfjc_default.toml"  # what generated_c/ is generated from

# OpenBLAS core types and the /proc/cpuinfo flags a CPU needs to execute their kernels.
CORE_TYPES = {"Prescott": {"pni"}, "Nehalem": {"sse4_2", "popcnt"}, "Sandybridge": {"avx"},
              "Haswell": {"avx2", "fma"}, "SkylakeX": {"avx512f", "avx512dq", "avx512bw", "avx512vl"}}
# glibc's CPU dispatch (libm's FMA/AVX2 and SSE4.1 variants, string functions) masked off.
GLIBC_MASK = "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-FMA4,-SSE4_1,-SSE4_2,-AVX512F"
NUMPY_MASK = "X86_V3 X86_V4"  # numpy's dispatch groups above its x86-64-v2 baseline
DISPATCH_VARIABLES = ("OPENBLAS_CORETYPE", "GLIBC_TUNABLES", "NPY_DISABLE_CPU_FEATURES")

# The derived numbers that reach generated_c/, as float.hex.
NUMBERS = r"""
import numpy as np
from lfjc.core.config import load_config
from lfjc.derive.lqi import lqi_gain
from lfjc.derive.lqr import lqr_gain, zoh
from lfjc.model import linearize
from lfjc.model.sensor import filter_matrices

def numbers(cfg):
    A, B = linearize(cfg)
    vf, T_s = cfg.velocity_filter, cfg.sampling.T_s
    out = {"lqr": [lqr_gain(cfg)], "lqi": [lqi_gain(cfg)], "zoh": zoh(A, B, T_s),
           "vfilter": filter_matrices(vf.cutoff_hz, vf.zeta, T_s)}
    return {k: [float(x).hex() for m in v for x in np.ravel(m)] for k, v in out.items()}
"""
# Run in a fresh interpreter: the numbers and what the run executed on go to argv[3], then
# `lfjc codegen --config argv[1] --out argv[2]`.
CHILD = NUMBERS + r"""
import json, sys
try:
    from numpy._core._multiarray_umath import __cpu_features__
except ImportError:
    from numpy.core._multiarray_umath import __cpu_features__
report = {"numbers": numbers(load_config(sys.argv[1])),
          "numpy_features": sorted(k for k, v in __cpu_features__.items() if v)}
with open(sys.argv[3], "w") as f:
    json.dump(report, f)
from lfjc.cli import main
sys.exit(main(["codegen", "--config", sys.argv[1], "--out", sys.argv[2]]))
"""


def _cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    m = re.search(r"^flags\s*:(.*)$", text, re.M)
    return set(m.group(1).split()) if m else set()


def _ld_so() -> str | None:
    for p in ("/lib64/ld-linux-x86-64.so.2", "/lib/ld-linux-aarch64.so.1"):
        if Path(p).exists():
            return p
    return None


def _glibc_active_features(env) -> list[str] | None:
    """The CPU features glibc's dynamic loader has active under ``env`` (``ld.so
    --list-diagnostics``, glibc >= 2.33), or None where it cannot say."""
    ld = _ld_so()
    if ld is None:
        return None
    r = subprocess.run([ld, "--list-diagnostics"], env=env, capture_output=True, text=True)
    if r.returncode != 0:
        return None
    return [line for line in r.stdout.splitlines() if ".active" in line or "subdirs_active" in line]


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _diff(a: dict, b: dict) -> list[str]:
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def _variants(base_env) -> dict[str, dict]:
    """``{label: environment}``: each executable core type, then glibc's and numpy's dispatch
    masked (with the lowest core type, so nothing dispatched is left at its default)."""
    flags = _cpu_flags()
    cores = [c for c, need in CORE_TYPES.items() if need <= flags]
    out = {f"OPENBLAS_CORETYPE={c}": {**base_env, "OPENBLAS_CORETYPE": c} for c in cores}
    masked = {**base_env, "GLIBC_TUNABLES": GLIBC_MASK, "NPY_DISABLE_CPU_FEATURES": NUMPY_MASK}
    if cores:
        masked["OPENBLAS_CORETYPE"] = cores[0]
    out["glibc and numpy dispatch masked"] = masked
    return out


def _run(cfg_path: Path, work: Path, label: str, env: dict):
    work.mkdir()
    out, report = work / "generated_c", work / "report.json"
    r = subprocess.run([sys.executable, "-c", CHILD, str(cfg_path), str(out), str(report)],
                       cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (label, r.stdout, r.stderr)
    cores = set(re.findall(r"^Core: (\S+)", r.stderr, re.M))
    return json.loads(report.read_text()), _tree(out), cores


def _numbers_here(cfg) -> dict:
    ns: dict = {}
    exec(NUMBERS, ns)  # the child's definitions, run in this process
    return ns["numbers"](cfg)


@pytest.mark.slow
@pytest.mark.system
def test_codegen_is_byte_identical_under_every_cpu_dispatch(tmp_path):
    cfg_path = CONFIG
    assert json.loads((GENERATED / "manifest.json").read_text())["config"]["name"] == cfg_path.name
    expected_tree = _tree(GENERATED)
    expected_numbers = _numbers_here(load_config(cfg_path))
    base = {k: v for k, v in os.environ.items() if k not in DISPATCH_VARIABLES}
    base.update(OPENBLAS_VERBOSE="2", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    variants = _variants(base)
    assert sum(k.startswith("OPENBLAS_CORETYPE") for k in variants) >= 3, \
        f"fewer than three OpenBLAS core types executable here ({_cpu_flags() & set().union(*CORE_TYPES.values())})"
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {label: pool.submit(_run, cfg_path, tmp_path / f"run{i}", label, env)
                   for i, (label, env) in enumerate(variants.items())}
        results = {label: f.result() for label, f in futures.items()}

    # Each mask took effect: a distinct OpenBLAS kernel set per core type, glibc's active
    # features changed, numpy's dispatch groups gone.
    core_runs = {label: cores for label, (_, _, cores) in results.items() if label.startswith("OPENBLAS_CORETYPE")}
    assert all(len(c) == 1 for c in core_runs.values()), core_runs
    assert len(set().union(*core_runs.values())) == len(core_runs), core_runs
    masked_env = variants["glibc and numpy dispatch masked"]
    active = _glibc_active_features(base), _glibc_active_features(masked_env)
    if active[0] is not None:
        assert active[0] != active[1], "GLIBC_TUNABLES changed none of glibc's active CPU features"
    masked_numpy = results["glibc and numpy dispatch masked"][0]["numpy_features"]
    assert not {"X86_V3", "X86_V4"} & set(masked_numpy), masked_numpy

    # All runs alike, then alike this process and the checked-in tree.
    first, (first_report, first_tree, _) = next(iter(results.items()))
    for label, (report, tree, _) in results.items():
        assert report["numbers"] == first_report["numbers"], \
            (f"{label} derives other numbers than {first}", report["numbers"], first_report["numbers"])
        assert not _diff(tree, first_tree), (f"{label} generates other files than {first}", _diff(tree, first_tree))
    assert first_report["numbers"] == expected_numbers, (first_report["numbers"], expected_numbers)
    assert not _diff(first_tree, expected_tree), ("differs from generated_c/", _diff(first_tree, expected_tree))


# -- the extended-precision results (fast) -----------------------------------------------

@pytest.fixture(scope="module")
def shipped():
    return load_config(CONFIG)


def _designs(cfg):
    return {"lqr delay": cfg, "lqr state": cfg.replace("lqr", design="state"),
            "lqr continuous": cfg.replace("lqr", design="state", discrete=False)}


def test_gains_round_to_the_same_doubles_at_more_digits(shipped):
    from lfjc.derive.lqi import lqi_gain_extended
    from lfjc.derive.lqr import lqr_gain_extended
    from lfjc.model.extended import CHECK_DPS
    for name, c in _designs(shipped).items():
        assert np.array_equal(lqr_gain_extended(c), lqr_gain_extended(c, dps=CHECK_DPS)), name
    for delay in (0, 1):
        c = shipped.replace("lqi", design_delay=delay)
        assert np.array_equal(lqi_gain_extended(c), lqi_gain_extended(c, dps=CHECK_DPS)), delay


def test_gains_agree_with_the_double_precision_design(shipped):
    from lfjc.derive.lqi import _lqi_gain_double, lqi_gain
    from lfjc.derive.lqr import _lqr_gain_double, lqr_gain
    for name, c in _designs(shipped).items():
        K, Kd = lqr_gain(c), _lqr_gain_double(c)
        np.testing.assert_allclose(K, Kd, rtol=1e-10, err_msg=name)
    c = shipped.replace("lqi", design_delay=1)
    np.testing.assert_allclose(lqi_gain(c), _lqi_gain_double(c), rtol=1e-10)


def test_filter_matrices_are_scipys_tustin_and_the_rest_state_is_exact(shipped):
    import math

    from scipy.signal import cont2discrete

    from lfjc.model import extended
    from lfjc.model.sensor import _filter_matrices_ext, filter_matrices
    vf, T_s = shipped.velocity_filter, shipped.sampling.T_s
    wc = 2 * math.pi * vf.cutoff_hz
    A = np.array([[0.0, 1.0], [-wc**2, -2 * vf.zeta * wc]])
    ref = cont2discrete((A, np.array([[0.0], [1.0]]), np.array([[0.0, wc**2]]), np.zeros((1, 1))),
                        T_s, method="bilinear")[:4]
    for M, R in zip(filter_matrices(vf.cutoff_hz, vf.zeta, T_s), ref):
        np.testing.assert_allclose(M, R, rtol=1e-13, atol=1e-13 * np.max(np.abs(R)))
    # At rest: (1/wc^2, 0) per unit position, the second entry an exact zero.
    with extended.precision():
        ss = extended.to_double(_filter_matrices_ext(vf.cutoff_hz, vf.zeta, T_s)[1]).ravel()
    assert ss[1] == 0.0 and math.copysign(1.0, ss[1]) == 1.0
    assert ss[0] == pytest.approx(1 / wc**2, rel=1e-15)


def test_zoh_is_the_matrix_exponential(shipped):
    from scipy.linalg import expm

    from lfjc.derive.lqr import zoh
    from lfjc.model import linearize
    A, B = linearize(shipped)
    T_s = shipped.sampling.T_s
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4:] = A, B
    E = expm(M * T_s)
    Ad, Bd = zoh(A, B, T_s)
    np.testing.assert_allclose(Ad, E[:4, :4], rtol=0, atol=1e-14)
    np.testing.assert_allclose(Bd, E[:4, 4:], rtol=1e-13)


def test_rounded_zeros_are_exact_and_ambiguous_entries_refused():
    from decimal import Decimal

    from lfjc.model import extended
    with extended.precision():
        assert extended.to_double([[Decimal(1), Decimal("1e-45")]]).tolist() == [[1.0, 0.0]]
        assert extended.to_double([[Decimal(1), Decimal("-1e-19")]]).tolist() == [[1.0, -1e-19]]
        with pytest.raises(ValueError, match="neither a rounded zero"):
            extended.to_double([[Decimal(1), Decimal("1e-25")]])
