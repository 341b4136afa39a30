"""The CasADi Functions behind ``generated_c/``, saved as ``.casadi`` files (``lfjc export``).

The same Functions the C is generated from (:mod:`lfjc.codegen.functions`), serialized with
CasADi's own format, so CasADi in MATLAB, Octave or Python loads them unchanged::

    f = casadi.Function.load('lfjc_agdi_casadi_step.casadi');   % MATLAB, CasADi >= 3.6
    [u, z_next, diag] = f(y, ref, z);

``index.json`` lists every function file with its inputs and outputs (names and sizes), the
CasADi version that wrote them, the config's SHA-256 and, under ``files``, every other file
the export wrote. The directory is written as one atomic tree swap, like ``generated_c/``.

``--fmu`` adds ``lfjc_<law>.fmu`` per law (FMI 2.0 co-simulation, :mod:`lfjc.codegen.fmu`),
``--mex`` the directory ``mex/`` with a MEX function per law for MATLAB and Octave
(:mod:`lfjc.codegen.mex`); both from the same generation as ``lfjc codegen``'s tree.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import casadi as ca

from lfjc.codegen.functions import controller_functions, plant_functions, vfilter_functions_c
from lfjc.derive import CONTROLLERS, build_controller


def exported_functions(cfg, controllers=CONTROLLERS) -> list[ca.Function]:
    fns = list(plant_functions(cfg).values()) + list(vfilter_functions_c(cfg).values())
    for name in controllers:
        fns += list(controller_functions(build_controller(name, cfg), cfg).values())
    return fns


def _signature(f: ca.Function, which: str) -> list[dict]:
    n = f.n_in() if which == "in" else f.n_out()
    name = f.name_in if which == "in" else f.name_out
    size = f.size_in if which == "in" else f.size_out
    return [{"name": name(i), "size": list(size(i))} for i in range(n)]


def export_tree(cfg, controllers=CONTROLLERS, fmu: bool = False, mex: bool = False) -> dict[str, bytes]:
    """``{file name: bytes}``: one ``<function>.casadi`` each, the FMUs and MEX sources asked
    for, and ``index.json``."""
    files, index = {}, []
    with tempfile.TemporaryDirectory() as tmp:
        for f in exported_functions(cfg, controllers):
            rel = f"{f.name()}.casadi"
            f.save(str(Path(tmp, rel)))
            files[rel] = Path(tmp, rel).read_bytes()
            index.append({"file": rel, "inputs": _signature(f, "in"), "outputs": _signature(f, "out")})
    extra = _law_files(cfg, controllers, fmu, mex)
    files.update(extra)
    meta = {"casadi_version": ca.__version__,
            "config": {"name": Path(cfg.path).name, "sha256": cfg.sha256},
            "functions": index, "files": sorted(extra)}
    files["index.json"] = (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode("utf-8")
    return files


def _law_files(cfg, controllers, fmu: bool, mex: bool) -> dict[str, bytes]:
    if not (fmu or mex):
        return {}
    from lfjc.codegen import build_laws, generate
    tree = generate(cfg, controllers)
    laws = build_laws(cfg, controllers)
    out: dict[str, bytes] = {}
    if fmu:
        from lfjc.codegen.fmu import fmu_archive
        for law in laws:
            out[f"lfjc_{law.name}.fmu"] = fmu_archive(cfg, law, tree)
    if mex:
        from lfjc.codegen.mex import mex_tree
        out.update(mex_tree(tree, laws))
    return out
