"""`lfjc codegen`: reproducible output, manifest, atomic writes and the drift check."""

from __future__ import annotations

import hashlib
import json
import re
import tempfile
from pathlib import Path

import casadi as ca
import pytest

from lfjc import cli
from lfjc.codegen import DEFAULT_OUT, MANIFEST, generate
from lfjc.codegen import casadi_c
from lfjc.codegen.casadi_c import c_float, to_single
from lfjc.codegen.tree import diff_tree, read_tree, write_files, write_tree
from lfjc.core.config import PROJECT_ROOT
from lfjc.derive import CONTROLLERS


@pytest.fixture(scope="module")
def tree(cfg):
    return generate(cfg)


def _run(capsys, *argv):
    rc = cli.main(["codegen", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_generation_is_byte_for_byte_reproducible(cfg, tree):
    again = generate(cfg)
    assert again.keys() == tree.keys()
    differ = [k for k in tree if tree[k] != again[k]]
    assert not differ, f"a second generation differs in {differ}"


def test_generated_files_hold_no_paths_or_timestamps(tree):
    forbidden = [str(PROJECT_ROOT), tempfile.gettempdir() + "/", str(Path.home())]
    stamp = re.compile(rb"\b20\d\d-\d\d-\d\d\b|\b\d\d:\d\d:\d\d\b")
    for rel, data in tree.items():
        text = data.decode()
        for f in forbidden:
            assert f not in text, f"{rel} contains the path {f!r}"
        assert not stamp.search(data), f"{rel} contains a date or time"


def test_tree_has_the_contract_files_for_every_controller_in_both_precisions(tree):
    for sub in ("", "single/"):
        for name in ["lfjc_api.h", "lfjc_plant.h", "lfjc_vfilter.h",
                     *[f"lfjc_{c}.h" for c in CONTROLLERS]]:
            assert sub + name in tree, f"{sub + name} is not generated"
    assert b"typedef double lfjc_real;" in tree["lfjc_api.h"]
    assert b"typedef float lfjc_real;" in tree["single/lfjc_api.h"]


def test_manifest_records_versions_config_options_and_every_file_hash(cfg, tree):
    m = json.loads(tree[MANIFEST])
    assert m["casadi_version"] == ca.__version__
    assert m["config"]["sha256"] == cfg.sha256
    assert m["options"]["controllers"] == list(CONTROLLERS)
    assert m["options"]["casadi"]["avoid_stack"] is False
    listed = set(m["files"])
    assert listed == set(tree) - {MANIFEST}
    for rel, digest in m["files"].items():
        assert hashlib.sha256(tree[rel]).hexdigest() == digest, f"manifest hash of {rel} is wrong"


def test_api_header_holds_the_config_constants(cfg, tree):
    h = tree["lfjc_api.h"].decode()

    def value(name):
        m = re.search(rf"#define {name}\s+(\S+)", h)
        assert m, f"{name} missing from lfjc_api.h"
        return m.group(1)

    assert float(value("LFJC_T_S")) == cfg.sampling.T_s
    assert float(value("LFJC_SAMPLE_RATE")) == cfg.sampling.sample_rate
    assert float(value("LFJC_VOLTAGE_LIMIT")) == cfg.limits.voltage_limit
    assert float(value("LFJC_POSITION_LIMIT")) == cfg.limits.position_limit
    assert float(value("LFJC_ENCODER_M_PER_COUNT")) == cfg.hardware.encoder_m_per_count
    assert int(value("LFJC_DAC_BITS")) == cfg.hardware.dac_bits
    assert float(value("LFJC_DAC_RANGE")) == cfg.hardware.dac_range
    assert float(value("LFJC_REF_FREQUENCY")) == cfg.reference.frequency
    assert float(value("LFJC_REF_AMPLITUDE")) == cfg.reference.amplitude
    assert float(value("LFJC_REF_OFFSET")) == cfg.reference.offset
    assert float(value("LFJC_REF_DURATION")) == cfg.reference.duration
    assert value("LFJC_CONFIG_SHA256") == f'"{cfg.sha256}"'


def test_default_gain_initialiser_is_the_law_gains(cfg, tree):
    from lfjc.derive import build_controller
    for name in CONTROLLERS:
        law = build_controller(name, cfg)
        h = tree[f"lfjc_{name}.h"].decode()
        m = re.search(rf"#define LFJC_{name.upper()}_P_DEFAULT \{{(.*?)\}}", h, re.S)
        assert m, f"LFJC_{name.upper()}_P_DEFAULT missing"
        vals = [float(v) for v in m.group(1).replace("\\", " ").split(",")]
        assert vals == [float(v) for v in law.p], f"{name}: P_DEFAULT differs from law.p"
        assert f"#define LFJC_{name.upper()}_NZ    {law.nz}\n" in h
        assert f"#define LFJC_{name.upper()}_NDIAG {len(law.diag_names)}\n" in h


def test_single_precision_source_has_only_float_literals_and_float_math(tree):
    double_literal = re.compile(r"(?<![\w.])(\d+\.\d*|\.\d+)([eE][+-]?\d+)?(?![\w.f])")
    double_call = re.compile(r"\b(sin|cos|tan|exp|log|sqrt|pow|fabs|floor|fmin|fmax|tanh|atan2)\(")
    for rel, data in tree.items():
        if not rel.startswith("single/") or not rel.endswith((".c", ".h")):
            continue
        in_bounds = False
        for i, line in enumerate(data.decode().splitlines(), 1):
            if line.lstrip().startswith(("/*", "*")):
                continue
            if re.match(r"#define LFJC_RIG_\w+_(LO|HI|RANGE) ", line):
                continue  # the [rig] intervals of lfjc_rig_bounds.h: a --rig profile is read in double
            if re.match(r"#define LFJC_\w+_P_(LO|HI) ", line) or (in_bounds and line.startswith("    ")):
                in_bounds = line.rstrip().endswith("\\")  # the gain rules' intervals: double on purpose
                continue  # (checked in double by the harness, before the gains become lfjc_real)
            in_bounds = False
            assert not double_literal.search(line), f"{rel}:{i}: double literal in {line.strip()!r}"
            assert not double_call.search(line), f"{rel}:{i}: double math call in {line.strip()!r}"


def test_to_single_rewrites_literals_and_calls_but_not_identifiers_or_comments():
    src = "/* CasADi 3.8.2. */\n  w[1]=sqrt(w[0])+2.*casadi_s0[1]-4.2999999999999998e+00+fmax(x,1e-3);\n"
    out = to_single(src)
    assert out.splitlines()[0] == "/* CasADi 3.8.2. */"
    assert out.splitlines()[1] == "  w[1]=sqrtf(w[0])+2.0f*casadi_s0[1]-4.3f+fmaxf(x,0.001f);"
    assert c_float(0.1) == "0.1f"


@pytest.mark.slow
def test_cli_writes_a_tree_that_check_then_accepts(tmp_path, capsys, tree):
    out = tmp_path / "gen"
    rc, stdout, _ = _run(capsys, "--out", str(out))
    assert rc == 0
    assert read_tree(out) == tree
    rc, stdout, _ = _run(capsys, "--out", str(out), "--check")
    assert rc == 0, stdout


def test_check_names_changed_missing_and_extra_files(tmp_path, capsys, tree):
    out = tmp_path / "gen"
    write_tree(tree, out)
    (out / "lfjc_agdi.c").write_text("/* edited */\n")
    (out / "single" / "lfjc_plant.h").unlink()
    (out / "notes.txt").write_text("x")
    rc, stdout, _ = _run(capsys, "--out", str(out), "--check")
    assert rc == 1
    assert "changed: lfjc_agdi.c" in stdout
    assert "missing: single/lfjc_plant.h" in stdout
    assert "extra: notes.txt" in stdout
    assert (out / "lfjc_agdi.c").read_text() == "/* edited */\n", "--check must not write"


def test_checked_in_generated_c_matches_a_fresh_generation(capsys):
    rc, stdout, _ = _run(capsys, "--check")
    assert rc == 0, f"generated_c/ is stale; run `lfjc codegen` and check in the result:\n{stdout}"
    assert DEFAULT_OUT == PROJECT_ROOT / "generated_c"


def _siblings(out: Path):
    return sorted(p.name for p in out.parent.iterdir() if p.name != out.name)


def test_failure_while_writing_leaves_the_previous_tree_untouched(tmp_path, tree):
    out = tmp_path / "gen"
    write_tree(tree, out)
    before = read_tree(out)

    def half_then_fail(files, root):
        write_files(dict(list(files.items())[: len(files) // 2]), root)
        raise OSError("disk full (injected)")

    changed = {k: v + b"\n" for k, v in tree.items()}
    with pytest.raises(OSError, match="injected"):
        write_tree(changed, out, write=half_then_fail)
    assert read_tree(out) == before
    assert _siblings(out) == [], "temporary directories left behind"


def test_failure_during_the_swap_restores_the_previous_tree(tmp_path, tree, monkeypatch):
    import lfjc.codegen.tree as tree_mod
    out = tmp_path / "gen"
    write_tree(tree, out)
    before = read_tree(out)
    real_rename = Path.rename
    monkeypatch.setattr(tree_mod, "exchange", lambda a, b: False)  # the two-rename fallback

    def rename(self, target):
        if self.name.startswith(".gen.new-"):
            raise OSError("rename failed (injected)")
        return real_rename(self, target)

    monkeypatch.setattr(Path, "rename", rename)
    with pytest.raises(OSError, match="injected"):
        write_tree({"only.c": b""}, out)
    monkeypatch.undo()
    assert read_tree(out) == before
    assert _siblings(out) == []


def test_cli_failure_in_code_generation_leaves_the_previous_tree_untouched(tmp_path, capsys, tree,
                                                                          monkeypatch):
    out = tmp_path / "gen"
    write_tree(tree, out)
    before = read_tree(out)
    real = casadi_c.casadi_sources

    def failing(stem, functions, real_type="double"):
        if stem == "lfjc_agdi_casadi" and real_type == "float":
            raise RuntimeError("code generation failed (injected)")
        return real(stem, functions, real_type)

    import lfjc.codegen as codegen_pkg
    monkeypatch.setattr(codegen_pkg, "casadi_sources", failing)
    with pytest.raises(RuntimeError, match="injected"):
        cli.main(["codegen", "--out", str(out)])
    assert read_tree(out) == before
    assert _siblings(out) == []


def test_cli_rejects_bad_arguments_with_one_line_and_exit_2(tmp_path, capsys):
    for argv, needle in [
        (["--out", str(tmp_path / "no" / "such")], "does not exist"),
        (["--controllers", "lqr,pid"], "--controllers"),
        (["--config", str(tmp_path / "missing.toml")], "no such file"),
    ]:
        rc, out, err = _run(capsys, *argv)
        assert rc == 2, argv
        assert err.startswith("lfjc: error:") and needle in err and err.count("\n") == 1, err
        assert not (tmp_path / "no").exists()


def test_diff_tree_of_identical_trees_is_empty(tmp_path, tree):
    write_tree(tree, tmp_path / "gen")
    assert diff_tree(tree, tmp_path / "gen") == []


def test_generated_c_allocates_nothing_and_keeps_no_mutable_globals(tree):
    alloc = re.compile(r"\b(malloc|calloc|realloc|free|alloca)\s*\(")
    definition = re.compile(r"[A-Za-z_][\w\s*]*[\s*]\w+\s*(\[[^\]]*\])?\s*(=|;)")
    for rel, data in tree.items():
        if not rel.endswith((".c", ".h")):
            continue
        text = data.decode()
        assert not alloc.search(text), f"{rel} allocates memory"
        for i, line in enumerate(text.splitlines(), 1):
            if line.startswith((" ", "\t", "#", "/*", "*", "}")) or "(" in line:
                continue
            decl = line.removeprefix("static ")
            if decl.startswith(("const ", "typedef ", "extern ")):
                continue
            assert not definition.match(decl), f"{rel}:{i}: mutable global {line!r}"


def test_a_gain_change_rewrites_only_the_files_that_bake_gains_in(cfg, tree):
    edited = generate(cfg.replace("two_loop", c1=cfg.two_loop.c1 * 1.01))
    changed = sorted(k for k in tree if tree[k] != edited[k])
    expected = sorted(f"{sub}{f}" for sub in ("", "single/") for n in ("gdi", "agdi")
                      for f in (f"lfjc_{n}.h", f"lfjc_{n}_casadi.c")) + [MANIFEST]
    expected = sorted(expected + ["lfjc_api.h", "single/lfjc_api.h"])  # LFJC_CONFIG_SHA256 of the edited config
    assert changed == sorted(expected), f"a gain edit changed {changed}"


def test_the_law_list_of_the_c_targets_is_generated_from_the_python_one(cfg):
    """lfjc_laws.h lists exactly the laws generated (lfjc.derive.CONTROLLERS, or a subset),
    in both trees: the firmware's table, the board images and their Makefiles expand it."""
    from lfjc.codegen import generate
    from lfjc.derive import CONTROLLERS
    for laws in (CONTROLLERS, ("lqr", "gdi")):
        tree = generate(cfg, controllers=laws)
        for rel in ("lfjc_laws.h", "single/lfjc_laws.h"):
            text = tree[rel].decode()
            assert re.findall(r"^    X\((\w+), (\w+)\)", text, re.M) == [(n, n.upper()) for n in sorted(laws)]
            assert all(f'#include "lfjc_{n}.h"' in text for n in laws)


@pytest.mark.slow
@pytest.mark.system
def test_the_harness_built_from_fewer_laws_offers_only_those(cfg, tmp_path):
    """A law taken out in Python is gone from the harness too, with no C edit."""
    import shutil
    import subprocess

    from lfjc.codegen import generate
    from lfjc.codegen.tree import write_tree
    from lfjc.hardware import harness
    if shutil.which("cmake") is None or shutil.which("gcc") is None:
        pytest.skip("needs cmake and gcc")
    write_tree(generate(cfg, controllers=("lqr", "gdi")), tmp_path / "gen")
    fw = harness.build(build_dir=tmp_path / "fw", generated_dir=tmp_path / "gen", extra_args=("-DBUILD_TESTING=OFF",))
    usage = subprocess.run([str(fw), "--help"], capture_output=True, text=True).stdout
    assert "--controller {gdi,lqr}" in usage
    p = subprocess.run([str(fw), "--daq", "sim", "--controller", "agdi", "--reference", "square", "--duration",
                        "0.1", "--log", str(tmp_path / "x.csv"), "--fast"], capture_output=True, text=True)
    assert p.returncode == 2 and "agdi" in p.stderr, p.stderr
