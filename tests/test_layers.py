"""The import graph reads as the pipeline (docs/architecture.md).

Every import of every module of the package (module level and inside functions, parsed with
``ast``) must go to the module's own layer or a lower one, the code generator must not import
the simulator, and the graph has no cycle. A new module must be given a layer here.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIRS = {"lfjc": "lfjc", "lfjc.model": "model", "lfjc.derive": "derive", "lfjc.codegen": "codegen"}

# Layer of each module, lowest first. Prefix entries ("lfjc.model.*") cover a package.
LAYERS = [
    ("base", ["lfjc", "lfjc.project", "lfjc.atomic", "lfjc.native", "lfjc.config", "lfjc.log_schema"]),
    ("model", ["lfjc.model", "lfjc.model.*", "lfjc.excitation", "lfjc.reference"]),
    ("laws", ["lfjc.derive", "lfjc.derive.*"]),
    ("simulation", ["lfjc.metrics", "lfjc.scenario", "lfjc.loop",
                    "lfjc.sim", "lfjc.sim_reference", "lfjc.twin", "lfjc.diffsim"]),
    ("codegen", ["lfjc.codegen", "lfjc.codegen.*"]),
    ("io", ["lfjc.logs", "lfjc.plots", "lfjc.harness", "lfjc.board", "lfjc.rig"]),
    ("studies", ["lfjc.compare", "lfjc.twin_compare", "lfjc.montecarlo", "lfjc.tune", "lfjc.sensitivity",
                 "lfjc.identify", "lfjc.margins", "lfjc.robust_tune", "lfjc.paper_conditions", "lfjc.ablation", "lfjc.agdi_tuning", "lfjc.pil",
                 "lfjc.demo"]),
    ("cli", ["lfjc.cli"]),
]
# Siblings that must not see each other: generated C comes from the laws, not the simulator.
FORBIDDEN = [("codegen", "simulation")]


def modules() -> dict[str, Path]:
    out = {}
    for pkg, d in PACKAGE_DIRS.items():
        for f in sorted((ROOT / d).glob("*.py")):
            out[pkg if f.stem == "__init__" else f"{pkg}.{f.stem}"] = f
    return out


def layer_of(name: str) -> str | None:
    for layer, members in LAYERS:
        for m in members:
            if name == m or (m.endswith(".*") and name.startswith(m[:-1])):
                return layer
    return None


def imports(path: Path, known) -> set[str]:
    """The package modules ``path`` imports (``from a import b`` counts ``a.b`` when it is a module)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module in known:
                found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in known)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in known)
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()
    g = {}
    for name, path in mods.items():
        deps = imports(path, mods) - {name}
        # A package's own __init__ is imported by every submodule on the way: not an edge.
        g[name] = {d for d in deps if not name.startswith(d + ".")}
    return g


def test_every_module_has_a_layer():
    missing = [m for m in modules() if layer_of(m) is None]
    assert not missing, f"give these modules a layer in tests/test_layers.py: {missing}"


def test_imports_follow_the_layers():
    rank = {layer: i for i, (layer, _) in enumerate(LAYERS)}
    bad = []
    for src, deps in graph().items():
        ls = layer_of(src)
        for dst in deps:
            ld = layer_of(dst)
            if ls is None or ld is None:
                continue
            if (ls, ld) in FORBIDDEN or rank[ld] > rank[ls] and ld != ls:
                bad.append(f"{src} ({ls}) imports {dst} ({ld})")
    assert not bad, "imports against the pipeline's order:\n" + "\n".join(sorted(bad))


def test_no_import_cycle():
    g = graph()
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(g.get(n, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(g):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_checker_sees_a_violation(tmp_path):
    """The walker finds imports inside functions too (the lazy ones)."""
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from lfjc.sim import ClosedLoop\n    import lfjc.cli\n")
    assert imports(f, {"lfjc.sim", "lfjc.cli"}) == {"lfjc.sim", "lfjc.cli"}
