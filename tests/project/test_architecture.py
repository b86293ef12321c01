"""The house rules, checked statically: layers, no import cycles, no imports hidden in functions.

Layers (data flows down, never back):  core -> backends -> plants -> runs -> analysis / envs -> cli.
``errors`` is importable from everywhere; ``core`` imports neither MuJoCo nor dm_control.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "lhl_mujoco"

#: Which subpackages each layer may import (besides itself and ``lhl_mujoco.errors``).
ALLOWED = {
    "core": set(),
    "backends": {"core"},
    "plants": {"core"},
    "runs": {"core", "backends", "plants"},
    "analysis": {"core", "plants", "runs"},
    "envs": {"core", "plants", "runs", "analysis"},  # analysis: the rendering scene of the Gymnasium env
    "cli": {"core", "backends", "plants", "runs", "analysis", "envs"},
}
#: Lazy imports across layers allowed: the one hook by which the public constructor runs the compiled
#: step by default (core names the backend; numba is imported only when a compiled step is asked for).
LAZY_OK: set = {("core/controller.py", "lhl_mujoco.backends")}


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        name = ".".join(("lhl_mujoco",) + rel.with_suffix("").parts)
        yield rel, name.removesuffix(".__init__"), ast.parse(path.read_text())


def _target(node, name_of_module, is_pkg):
    """The lhl_mujoco modules an import node names (``from pkg import submodule`` -> the submodule)."""
    out = []
    if isinstance(node, ast.Import):
        out += [a.name for a in node.names if a.name.startswith("lhl_mujoco")]
    elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lhl_mujoco") and node.level == 0:
        for a in node.names:
            sub = f"{node.module}.{a.name}"
            out.append(sub if sub in name_of_module else node.module)
    return out


MODULES = list(_modules())
NAMES = {name for _, name, _ in MODULES}
PACKAGES = {name for rel, name, _ in MODULES if rel.name == "__init__.py"}


def _top_imports(tree):
    return [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in ALLOWED) else None


@pytest.mark.parametrize("rel,name,tree", MODULES, ids=[str(r) for r, _, _ in MODULES])
def test_layers(rel, name, tree):
    layer = _layer(name)
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        for tgt in _target(node, NAMES, False):
            other = _layer(tgt)
            if (str(rel), tgt) in LAZY_OK or other is None or layer is None or other == layer:
                continue
            assert other in ALLOWED[layer], f"{rel} ({layer}) imports {tgt} ({other})"
        if layer == "core" and isinstance(node, (ast.Import, ast.ImportFrom)):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            assert not any(m.split(".")[0] in ("mujoco", "dm_control") for m in mods), f"{rel} imports MuJoCo"


@pytest.mark.parametrize("rel,name,tree", MODULES, ids=[str(r) for r, _, _ in MODULES])
def test_no_package_import_inside_functions(rel, name, tree):
    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for tgt in _target(node, NAMES, False):
                    assert (str(rel), tgt) in LAZY_OK, f"{rel}:{node.lineno} imports {tgt} inside {fn.name}()"
                if isinstance(node, ast.ImportFrom) and node.level:
                    pytest.fail(f"{rel}:{node.lineno}: relative import inside {fn.name}()")


def test_no_import_cycles():
    graph = {}
    for _, name, tree in MODULES:
        deps = set()
        for node in _top_imports(tree):
            deps.update(t for t in _target(node, NAMES, False) if t in NAMES and t not in PACKAGES)
        graph[name] = deps - {name}
    state, stack = {}, []

    def visit(v):
        state[v] = 1
        stack.append(v)
        for w in graph.get(v, ()):
            if state.get(w) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(w):] + [w]))
            if w not in state:
                visit(w)
        stack.pop()
        state[v] = 2

    for v in graph:
        if v not in state:
            visit(v)


def test_one_definition_each():
    """The stage cost, the paper's x0, dt and model loading are defined once."""
    defs = {"stage_cost": [], "PAPER_X0": [], "DT": [], "load_model": []}
    for rel, _, tree in MODULES:
        for node in tree.body:
            names = []
            if isinstance(node, ast.FunctionDef):
                names = [node.name]
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                tg = node.targets if isinstance(node, ast.Assign) else [node.target]
                names = [t.id for t in tg if isinstance(t, ast.Name)]
                if isinstance(node.value, ast.Name):  # an alias of an imported definition
                    names = []
            for n in names:
                if n in defs:
                    defs[n].append(str(rel))
    assert defs == {"stage_cost": ["core/problem.py"], "PAPER_X0": ["core/problem.py"], "DT": ["core/problem.py"],
                    "load_model": ["plants/model.py"]}


def test_one_errors_module():
    for rel, _, tree in MODULES:
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and any(isinstance(b, ast.Name) and b.id.endswith(("Error", "Exception")) for b in node.bases):
                assert str(rel) == "errors.py", f"{rel} defines exception {node.name}; put it in errors.py"
