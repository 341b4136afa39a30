"""C code generation: the simulated CasADi Functions emitted as C into ``generated_c/``.

:func:`generate` is a pure function of the config and the controller names: it returns the
whole tree as ``{relative path: bytes}`` (no timestamps, no absolute paths), so regenerating
is byte-for-byte reproducible and the drift check is a comparison of two dicts.

Layout (``single/`` repeats everything with ``lfjc_real = float``)::

    lfjc_api.h                      types + config constants
    lfjc_log_schema.h               the harness's log columns (lfjc.core.log_schema)
    lfjc_link_frames.h              the STM32F4 image's frames to the host (lfjc.core.link_schema)
    lfjc_stop_causes.h              why a run ends: cause, exit_reason, exit code (lfjc.core.stop_causes)
    lfjc_rig_bounds.h               the [rig] intervals the harness's --rig parser checks (RigParams)
    lfjc_board.h                    the STM32F4 image's output stage and rig checks ([stm32], [rig])
    lfjc_plant.{h,c}                lfjc_plant_step (virtual cart)
    lfjc_vfilter.{h,c}              velocity filter
    lfjc_reference.{h,c}            reference signals (square, sine) of lfjc.signals.reference
    lfjc_sensor.{h,c}               the virtual cart's encoder counts and DAC (lfjc.model.sensor)
    lfjc_scenario.{h,c}             the virtual cart's delay line and disturbance shapes
                                    (lfjc.model.delay, lfjc.model.disturbance)
    lfjc_<name>.{h,c}               controller API (lqr, gdi, agdi)
    lfjc_<x>_casadi.{h,c}           CasADi's raw code behind each API (private);
    lfjc_<name>_p_casadi.{h,c}      the runtime-gain variants, apart so that a gain change
                                    leaves them byte-identical (an incremental build skips them)
    manifest.json                   what produced the tree and the SHA-256 of every file
    CMakeLists.txt,                 the tree as a CMake package (lfjc::generated and
    lfjc_generatedConfig.cmake      lfjc::generated_single; lfjc.codegen.cmake)
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import casadi as ca

from lfjc.core import link_schema, log_schema, stop_causes
from lfjc.core.config import gain_rules, rig_bounds_header
from lfjc.codegen import wrappers
from lfjc.codegen.casadi_c import CASADI_OPTIONS, casadi_sources
from lfjc.codegen.cmake import cmake_files
from lfjc.codegen.functions import (controller_functions, plant_functions, reference_functions,
                                    scenario_functions, sensor_functions, vfilter_functions_c)
from lfjc.derive import CONTROLLERS, build_controller
from lfjc.model import PARAM_NAMES, param_vector
from lfjc.model.sensor import NZ as VF_NZ
from lfjc.core.project import CODEGEN_OUT

DEFAULT_OUT = CODEGEN_OUT  # generated_c/ of the project; None outside a project (lfjc.core.project)
MANIFEST = "manifest.json"
PRECISIONS = {"double": "", "float": "single/"}

# Flags the generated files are built with in the tests (lfjc.codegen.build); recorded in the manifest
# so a build outside this project knows them.
CFLAGS = {
    "wrappers": ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"],
    "casadi": ["-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter", "-Werror"],
    "single_extra": ["-Wdouble-promotion", "-Wfloat-conversion"],
    # No fused multiply-adds: the C then rounds exactly like the simulator (bit-identical on
    # the host; FMA-capable targets such as a Cortex-M4F otherwise differ in the last bits).
    "exact": ["-ffp-contract=off"],
}

__all__ = ["generate", "build_laws", "DEFAULT_OUT", "MANIFEST", "CFLAGS", "CONTROLLERS"]


def build_laws(cfg, controllers=CONTROLLERS):
    """The :class:`ControllerLaw` of each named controller, in the given order."""
    return [build_controller(name, cfg) for name in controllers]


def _functions(cfg, laws):
    """``{file stem: [Functions]}`` of every CasADi file, built once for both precisions."""
    pf, vf = plant_functions(cfg), vfilter_functions_c(cfg)
    groups = {"lfjc_plant_casadi": [pf["step"], pf["step_p"], pf["step_f"]],
              "lfjc_vfilter_casadi": [vf["init"], vf["step"]],
              "lfjc_reference_casadi": list(reference_functions().values()),
              "lfjc_sensor_casadi": list(sensor_functions(cfg).values()),
              "lfjc_scenario_casadi": list(scenario_functions(cfg).values())}
    for law in laws:
        fs = controller_functions(law, cfg)
        # Two files: a gain change rewrites only the one with the gains baked in.
        groups[f"lfjc_{law.name}_casadi"] = [fs["init"], fs["step"]]
        groups[f"lfjc_{law.name}_p_casadi"] = [fs["init_p"], fs["step_p"]]
    return groups


def structure_sha256(law, p_source: str) -> str:
    """The structure hash of a law: SHA-256 of its gain names (one a line) and the C source of
    its runtime-gain functions ``lfjc_<name>_p_casadi.c`` (double precision), which a change
    of the gains leaves byte-identical. Gains made for one structure are refused by another
    (``lfjc run --gains``)."""
    text = "\n".join(law.param_names) + "\n" + p_source
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def structure_hashes(laws, groups) -> dict[str, str]:
    """``{law name: structure_sha256}`` from the runtime-gain Functions of ``groups``."""
    out = {}
    for law in laws:
        stem = f"lfjc_{law.name}_p_casadi"
        out[law.name] = structure_sha256(law, casadi_sources(stem, groups[stem], "double")[f"{stem}.c"])
    return out


def _tree_for(cfg, laws, groups, real: str, hashes=None) -> dict[str, str]:
    files = {"lfjc_api.h": wrappers.api_header(cfg, real, ca.__version__),
             "lfjc_log_schema.h": log_schema.c_header(),
             "lfjc_link_frames.h": link_schema.c_header(),
             "lfjc_stop_causes.h": stop_causes.c_header(),
             "lfjc_rig_bounds.h": rig_bounds_header(),
             "lfjc_board.h": wrappers.board_header(cfg, real)}
    for stem, functions in groups.items():
        files.update(casadi_sources(stem, functions, real))
    files["lfjc_plant.h"] = wrappers.plant_header(PARAM_NAMES, param_vector(cfg), real)
    files["lfjc_plant.c"] = wrappers.plant_source(PARAM_NAMES)
    files["lfjc_vfilter.h"] = wrappers.vfilter_header(VF_NZ)
    files["lfjc_vfilter.c"] = wrappers.vfilter_source()
    files["lfjc_reference.h"] = wrappers.reference_header()
    files["lfjc_reference.c"] = wrappers.reference_source()
    files["lfjc_sensor.h"] = wrappers.sensor_header()
    files["lfjc_sensor.c"] = wrappers.sensor_source()
    files["lfjc_scenario.h"] = wrappers.scenario_header()
    files["lfjc_scenario.c"] = wrappers.scenario_source()
    files["lfjc_laws.h"] = wrappers.laws_header([law.name for law in laws])
    for law in laws:
        files[f"lfjc_{law.name}.h"] = wrappers.controller_header(law, real, (hashes or {}).get(law.name),
                                                                 gain_rules(cfg, law.param_names))
        files[f"lfjc_{law.name}.c"] = wrappers.controller_source(law)
    return files


def generate(cfg, controllers=CONTROLLERS) -> dict[str, bytes]:
    """The whole generated tree for ``cfg`` as ``{relative posix path: bytes}``."""
    controllers = tuple(controllers)
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown or not controllers:
        raise ValueError(f"controllers must be some of {', '.join(CONTROLLERS)}, got {controllers}")
    laws = build_laws(cfg, controllers)
    groups = _functions(cfg, laws)
    hashes = structure_hashes(laws, groups)
    files: dict[str, bytes] = {}
    for real, sub in PRECISIONS.items():
        tree = _tree_for(cfg, laws, groups, real, hashes)
        for rel, text in tree.items():
            files[sub + rel] = text.encode("utf-8")
        if real == "double":
            files.update({rel: text.encode("utf-8") for rel, text in cmake_files(tree).items()})
    manifest = {
        "generator": "lfjc codegen",
        "casadi_version": ca.__version__,
        "config": {"name": Path(cfg.path).name, "sha256": cfg.sha256},
        "options": {
            "controllers": list(controllers),
            "precisions": {real: sub or "./" for real, sub in PRECISIONS.items()},
            "casadi": CASADI_OPTIONS,
            "gains": "constants in lfjc_<name>_step, runtime vector in lfjc_<name>_step_p",
            "cflags": CFLAGS,
        },
        "files": {rel: hashlib.sha256(data).hexdigest() for rel, data in sorted(files.items())},
        # What a reader of the tree needs of each law without parsing its C (the host side of
        # the board link reads the diagnostic names here).
        "laws": {law.name: {"param_names": list(law.param_names), "diag_names": list(law.diag_names),
                            "structure_sha256": hashes[law.name]} for law in laws},
    }
    files[MANIFEST] = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode("utf-8")
    return files
