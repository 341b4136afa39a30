"""Where lfjc reads and writes (lfjc.core.project), ``lfjc init``, ``lfjc --version`` and the plotting
backend. The installed wheel itself is tests/test_wheel.py."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import casadi
import pytest

import lfjc
from lfjc import cli
from lfjc.core import project

CHECKOUT = Path(__file__).resolve().parent.parent


def _run(args, cwd, env=None):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


def test_the_checkout_is_the_project_when_run_in_it():
    assert project.PROJECT_DIR == CHECKOUT  # the tests run in the checkout
    assert project.DEFAULT_CONFIG == CHECKOUT / "configs" / "lfjc_default.toml"
    assert project.GENERATED_DIR == project.CODEGEN_OUT == CHECKOUT / "generated_c"
    assert project.FIRMWARE_DIR == CHECKOUT / "firmware_harness"
    assert project.BUILD_ROOT == CHECKOUT / "build"


def test_a_project_is_found_from_its_subdirectories_by_either_marker(tmp_path):
    assert CHECKOUT not in tmp_path.resolve().parents
    a = tmp_path / "a"
    (a / "sub" / "deeper").mkdir(parents=True)
    assert project.find_project(a / "sub" / "deeper") is None
    (a / "lfjc.toml").write_text("")
    assert project.find_project(a / "sub" / "deeper") == a.resolve()
    b = tmp_path / "b"
    (b / "configs").mkdir(parents=True)
    (b / "configs" / "lfjc_default.toml").write_text("")
    assert project.find_project(b) is None  # configs/ alone is not a project
    (b / "generated_c").mkdir()
    assert project.find_project(b) == b.resolve()


def test_packaged_data_are_the_project_folders():
    for name in project.DATA_DIRS:
        d = project.packaged(name)
        assert d.is_dir()
        ours = sorted(p.relative_to(CHECKOUT / name) for p in (CHECKOUT / name).rglob("*.toml")) + \
            sorted(p.relative_to(CHECKOUT / name) for p in (CHECKOUT / name).rglob("*.h"))
        for rel in ours:
            assert (d / rel).read_bytes() == (CHECKOUT / name / rel).read_bytes(), rel
    with pytest.raises(ValueError):
        project.packaged("model")


def test_outside_a_project_reads_the_packaged_files_and_writes_under_the_working_directory(tmp_path):
    code = ("from lfjc.core import project as p; print(p.PROJECT_DIR); print(p.BUILD_ROOT); print(p.CODEGEN_OUT); "
            "print(p.DEFAULT_CONFIG.read_bytes() == p.packaged('configs').joinpath('lfjc_default.toml').read_bytes())")
    out = _run(["-c", code], cwd=tmp_path).stdout.split()
    assert out == ["None", str(tmp_path.resolve() / "build"), "None", "True"]
    p = _run(["-m", "lfjc.cli", "simulate", "--controller", "gdi", "--reference", "sine", "--duration", "0.2",
              "--out", "s.csv"], cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    p = _run(["-m", "lfjc.cli", "codegen"], cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.startswith("lfjc: error: no lfjc project here"), p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.csv", "s.csv.json"]


def test_codegen_refuses_to_write_into_the_installed_package(capsys):
    pkg = project.package_dir()
    assert cli.main(["codegen", "--out", str(pkg / "generated_c")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lfjc: error: ") and "inside the installed package" in err and err.count("\n") == 1
    assert not (pkg / "generated_c").exists()


@pytest.mark.slow
def test_init_writes_a_project_that_is_found_and_up_to_date(tmp_path, capsys):
    d = tmp_path / "proj"
    assert cli.main(["init", str(d)]) == 0
    assert project.is_project(d)
    assert {p.name for p in d.iterdir()} == {"lfjc.toml", "README.md", ".gitignore", "configs", "generated_c",
                                             "firmware_harness"}
    for rel in ("configs/lfjc_default.toml", "configs/twin_rig.toml", "generated_c/manifest.json",
                "generated_c/single/lfjc_api.h", "firmware_harness/CMakeLists.txt", "firmware_harness/src/main.c",
                "firmware_harness/mcu/Makefile", "firmware_harness/tests/CMakeLists.txt"):
        assert (d / rel).is_file(), rel
    for name in project.DATA_DIRS:  # copies of the packaged files, byte for byte
        for p in (d / name).rglob("*"):
            if p.is_file():
                assert p.read_bytes() == (project.packaged(name) / p.relative_to(d / name)).read_bytes(), p
    assert not [p for p in tmp_path.iterdir() if p.name != "proj"], "a temporary directory was left behind"
    capsys.readouterr()
    # The copied generated code is what codegen writes for the copied config.
    p = _run(["-m", "lfjc.cli", "codegen", "--check"], cwd=d)
    assert p.returncode == 0 and str(d / "generated_c") in p.stdout, p.stdout + p.stderr


def test_init_refuses_a_non_empty_directory_and_force_keeps_other_files(tmp_path, capsys):
    d = tmp_path / "proj"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    (d / "README.md").write_text("my readme")
    assert cli.main(["init", str(d)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lfjc: error: ") and "not empty" in err and err.count("\n") == 1
    assert sorted(p.name for p in d.iterdir()) == ["README.md", "notes.txt"]
    (d / "configs").mkdir()
    (d / "configs" / "stale.toml").write_text("old")
    assert cli.main(["init", str(d), "--force"]) == 0
    assert (d / "notes.txt").read_text() == "mine" and (d / "README.md").read_text() == "my readme"
    # the user's own file in configs/ is kept: --force replaces only the files init writes
    assert (d / "configs" / "stale.toml").read_text() == "old" and (d / "configs" / "lfjc_default.toml").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proj"]
    assert not [p for p in d.iterdir() if p.name.startswith(".configs")]


def test_init_bad_targets_are_one_line_errors(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    for target in (tmp_path / "file", tmp_path / "missing" / "proj"):
        assert cli.main(["init", str(target)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("lfjc: error: ") and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_init_that_fails_midway_leaves_nothing(tmp_path, monkeypatch):
    def broken(tmp, version):
        (tmp / "lfjc.toml").write_text("")
        raise OSError("disk full")

    monkeypatch.setattr(project, "_write_project", broken)
    with pytest.raises(OSError):
        project.init_project(tmp_path / "proj")
    assert list(tmp_path.iterdir()) == []


def test_version_names_the_package_and_casadi(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"lfjc {lfjc.__version__} (CasADi {casadi.__version__})"
    from importlib.metadata import version
    assert version("lfjc-agdi") == lfjc.__version__


def test_importing_plots_keeps_the_backend_a_notebook_chose(tmp_path):
    code = "import matplotlib; matplotlib.use('svg'); import lfjc.io.plots; print(matplotlib.get_backend())"
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    p = _run(["-c", code], cwd=tmp_path, env=env)
    assert p.stdout.strip() == "svg", p.stderr


def test_the_lfjc_command_selects_agg_unless_the_user_chose(monkeypatch, tmp_path):
    monkeypatch.setattr(sys, "argv", ["lfjc", "init", str(tmp_path / "p")])
    monkeypatch.delenv("MPLBACKEND", raising=False)
    assert cli.console_main() == 0
    assert os.environ["MPLBACKEND"] == "Agg"
    monkeypatch.setenv("MPLBACKEND", "svg")
    monkeypatch.setattr(sys, "argv", ["lfjc", "init", str(tmp_path / "q")])
    assert cli.console_main() == 0
    assert os.environ["MPLBACKEND"] == "svg"
