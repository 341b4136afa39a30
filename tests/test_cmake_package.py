"""``generated_c/`` is a CMake package: a consumer project builds against it with
``add_subdirectory`` and, after ``cmake --install``, with ``find_package``, and the program it
builds computes what the CasADi law computes."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from lfjc.codegen import DEFAULT_OUT
from lfjc.derive import build_controller

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")

Y = (0.01, -0.02, 0.05, 0.1)
R = (0.02, 0.0, 0.0, 0.0, 0.0)

CONSUMER_C = r"""
#include <stdio.h>
#include "lfjc_agdi.h"
int main(void) {
    const lfjc_meas y = { %s };
    const lfjc_ref r = { %s };
    lfjc_agdi_state s;
    lfjc_real u = 0;
    int i;
    if (lfjc_agdi_init(&y, &r, &s) != 0) return 3;
    for (i = 0; i < 3; ++i)
        if (lfjc_agdi_step(&y, &r, &s, &u, NULL) != 0) return 4;
    printf("%%.17g\n", (double)u);
    return 0;
}
""" % (", ".join(map(repr, Y)), ", ".join(map(repr, R)))


def _consumer(root, how: str, target: str):
    root.mkdir()
    (root / "main.c").write_text(CONSUMER_C)
    find = ("add_subdirectory(${LFJC_GEN} lfjc_generated)" if how == "subdir"
            else "find_package(lfjc_generated CONFIG REQUIRED)")
    (root / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.16)\nproject(consumer C)\n"
        f"{find}\nadd_executable(app main.c)\ntarget_link_libraries(app PRIVATE lfjc::{target})\n")
    return root


def _cmake(*args):
    r = subprocess.run(["cmake", *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def _build_and_run(src, build, *defs):
    _cmake("-S", src, "-B", build, "-DCMAKE_BUILD_TYPE=Release", *defs)
    _cmake("--build", build, "-j", "2")
    return float(subprocess.run([build / "app"], capture_output=True, text=True, check=True).stdout)


@pytest.fixture(scope="module")
def expected(cfg):
    law = build_controller("agdi", cfg)
    init, step = law.constant_functions()
    z = init(np.array(Y), np.array(R))
    for _ in range(3):
        u, z, _ = step(np.array(Y), np.array(R), z)
    return float(u)


@pytest.mark.slow
def test_consumer_with_add_subdirectory_double_and_single(tmp_path, expected):
    gen = tmp_path / "generated_c"
    shutil.copytree(DEFAULT_OUT, gen)
    for target, tol in (("generated", 1e-12), ("generated_single", 1e-4)):
        src = _consumer(tmp_path / f"src_{target}", "subdir", target)
        u = _build_and_run(src, tmp_path / f"build_{target}", f"-DLFJC_GEN={gen}")
        assert u == pytest.approx(expected, rel=tol, abs=tol), target


@pytest.mark.slow
def test_consumer_with_find_package_after_install(tmp_path, expected):
    prefix = tmp_path / "prefix"
    _cmake("-S", DEFAULT_OUT, "-B", tmp_path / "pkg", "-DCMAKE_BUILD_TYPE=Release")
    _cmake("--build", tmp_path / "pkg", "-j", "2")
    _cmake("--install", tmp_path / "pkg", "--prefix", prefix)
    assert (prefix / "include" / "lfjc_generated" / "single" / "lfjc_agdi.h").is_file()
    assert not list(prefix.rglob("*_casadi.h")), "CasADi's private headers are not part of the API"
    exported = "".join(p.read_text() for p in prefix.rglob("*Targets*.cmake"))
    assert "INTERFACE_LINK_LIBRARIES" in exported and "libm" not in exported, \
        "the installed package names libm as 'm', not one machine's path to it"
    src = _consumer(tmp_path / "src", "find_package", "generated")
    u = _build_and_run(src, tmp_path / "build", f"-DCMAKE_PREFIX_PATH={prefix}")
    assert u == pytest.approx(expected, rel=1e-12, abs=1e-15)
