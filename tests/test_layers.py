"""The import graph reads as the pipeline (docs/architecture.md).

Every import of every module of the package, subpackages walked recursively (module level and
inside functions, parsed with ``ast``; importing ``a.b.c`` counts ``a`` and ``a.b`` too, whose
``__init__`` runs first) must go to the module's own layer or a lower one, the code generator
must not import the simulator, and the graph has no cycle. A layer is given by folder
(``lfjc.sim.*``): a new module in a folder has its layer, a new folder must be given one here.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIRS = {"lfjc": "lfjc", "lfjc.model": "model", "lfjc.derive": "derive", "lfjc.codegen": "codegen"}

# Layer of each module, lowest first. A prefix entry ("lfjc.sim.*") covers a package: its
# __init__ and every module below it, at any depth.
LAYERS = [
    ("base", ["lfjc", "lfjc.core.*"]),
    ("model", ["lfjc.model.*", "lfjc.signals.*"]),
    ("laws", ["lfjc.derive.*"]),
    ("simulation", ["lfjc.sim.*"]),
    ("codegen", ["lfjc.codegen.*"]),
    ("io", ["lfjc.io.*", "lfjc.hardware.*"]),
    ("analysis", ["lfjc.analysis.*"]),
    ("tuning", ["lfjc.tuning.*"]),
    ("studies", ["lfjc.studies.*"]),
    ("cli", ["lfjc.cli.*"]),
]
# Siblings that must not see each other: generated C comes from the laws, not the simulator.
FORBIDDEN = [("codegen", "simulation")]


def modules(root: Path = ROOT, package_dirs: dict[str, str] = PACKAGE_DIRS) -> dict[str, Path]:
    """Every module of the package, subpackages walked recursively: dotted name -> file."""
    out = {}
    for pkg, d in package_dirs.items():
        for f in sorted((root / d).rglob("*.py")):
            parts = [pkg, *f.relative_to(root / d).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


def layer_of(name: str) -> str | None:
    for layer, members in LAYERS:
        for m in members:
            if name == m or (m.endswith(".*") and (name == m[:-2] or name.startswith(m[:-1]))):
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
    # Importing a.b.c runs the __init__ of a and a.b first: those are imports too.
    found.update(p for name in list(found) for p in _parents(name) if p in known)
    return found


def _parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def graph(mods: dict[str, Path] | None = None) -> dict[str, set[str]]:
    mods = modules() if mods is None else mods
    g = {}
    for name, path in mods.items():
        deps = imports(path, mods) - {name}
        # A package's own __init__ is imported by every submodule on the way: not an edge.
        g[name] = {d for d in deps if not name.startswith(d + ".")}
    return g


def violations(g: dict[str, set[str]]) -> list[str]:
    """The imports against the order of LAYERS or along a FORBIDDEN pair."""
    rank = {layer: i for i, (layer, _) in enumerate(LAYERS)}
    bad = []
    for src, deps in g.items():
        ls = layer_of(src)
        for dst in deps:
            ld = layer_of(dst)
            if ls is None or ld is None:
                continue
            if (ls, ld) in FORBIDDEN or rank[ld] > rank[ls] and ld != ls:
                bad.append(f"{src} ({ls}) imports {dst} ({ld})")
    return sorted(bad)


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    state, stack, found = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(g.get(n, ())):
            if state.get(d) == 1:
                found.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(g):
        if n not in state:
            visit(n)
    return found


def test_every_module_has_a_layer():
    missing = [m for m in modules() if layer_of(m) is None]
    assert not missing, f"give these modules a layer in tests/test_layers.py: {missing}"


def test_imports_follow_the_layers():
    bad = violations(graph())
    assert not bad, "imports against the pipeline's order:\n" + "\n".join(bad)


def test_no_import_cycle():
    found = cycles(graph())
    assert not found, "import cycles: " + "; ".join(" -> ".join(c) for c in found)


def test_the_checker_sees_a_violation(tmp_path):
    """The walker finds imports inside functions too (the lazy ones)."""
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from lfjc.sim.simulate import ClosedLoop\n    import lfjc.cli\n")
    assert imports(f, {"lfjc.sim.simulate", "lfjc.cli"}) == {"lfjc.sim.simulate", "lfjc.cli"}


def test_every_subpackage_module_is_walked():
    """The walk reaches every module of every subpackage (the tree has them: lfjc/sim/loop.py)."""
    mods = modules()
    files = {f for d in PACKAGE_DIRS.values() for f in (ROOT / d).rglob("*.py")}
    assert set(mods.values()) == files
    assert {"lfjc.sim", "lfjc.sim.loop", "lfjc.core.config", "lfjc.studies.tune", "lfjc.codegen"} <= set(mods)


def _tree(tmp_path, files: dict[str, str]) -> dict[str, set[str]]:
    for rel, text in files.items():
        f = tmp_path / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return graph(modules(tmp_path, {"lfjc": "lfjc", "lfjc.codegen": "codegen"}))


def test_the_checker_fails_on_a_bad_tree(tmp_path):
    """A synthetic tree with imports against the order (three levels deep, inside a function), one
    from the code generator to the simulation and, separately, a cycle: each is reported; the
    same tree without them is clean."""
    good = {"lfjc/__init__.py": "", "lfjc/core/__init__.py": "", "lfjc/core/config.py": "",
            "lfjc/sim/__init__.py": "", "lfjc/sim/loop.py": "from lfjc.core import config\n",
            "lfjc/sim/twin.py": "import lfjc.sim.loop\n",
            "lfjc/studies/__init__.py": "", "lfjc/studies/deep/__init__.py": "",
            "lfjc/studies/deep/tune.py": "from lfjc.sim import twin\n",
            "codegen/__init__.py": "from lfjc.core.config import X\n"}
    g = _tree(tmp_path / "good", good)
    # lfjc, lfjc.studies and lfjc.studies.deep are its own parents: no edges
    assert g["lfjc.studies.deep.tune"] == {"lfjc.sim", "lfjc.sim.twin"}
    assert violations(g) == [] and cycles(g) == []

    bad = dict(good)
    bad["lfjc/core/config.py"] = "def f():\n    from lfjc.studies.deep.tune import run\n"
    bad["codegen/__init__.py"] = "import lfjc.sim.loop\n"
    g = _tree(tmp_path / "bad", bad)
    assert violations(g) == [
        "lfjc.codegen (codegen) imports lfjc.sim (simulation)",
        "lfjc.codegen (codegen) imports lfjc.sim.loop (simulation)",
        "lfjc.core.config (base) imports lfjc.studies (studies)",
        "lfjc.core.config (base) imports lfjc.studies.deep (studies)",
        "lfjc.core.config (base) imports lfjc.studies.deep.tune (studies)",
    ]

    cyclic = dict(good)  # within one layer: only the cycle check sees it
    cyclic["lfjc/sim/loop.py"] = "from lfjc.core import config\nfrom lfjc.sim import twin\n"
    g = _tree(tmp_path / "cyclic", cyclic)
    assert violations(g) == []
    assert cycles(g) == [["lfjc.sim.loop", "lfjc.sim.twin", "lfjc.sim.loop"]]
