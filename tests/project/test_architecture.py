"""The house rules, checked statically: layers, no import cycles, no imports hidden in functions.

Layers (data flows down, never back):  core -> backends -> plants -> runs -> analysis / envs -> cli.
``errors`` is importable from everywhere; ``core`` imports neither MuJoCo nor dm_control.

Each rule is a function of the parsed modules that returns every violation; one test per rule runs
it over the whole package and lists them all, and :func:`test_each_rule_catches_its_violation` shows
that each fails on a small package that breaks it.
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
#: What is defined once, and where.
ONE_DEFINITION = {"stage_cost": "core/problem.py", "PAPER_X0": "core/problem.py", "DT": "core/problem.py",
                  "load_model": "plants/model.py"}


def parse_package(root: Path, package: str = "lhl_mujoco") -> list[tuple[str, str, ast.Module]]:
    """(path relative to ``root``, dotted module name, syntax tree) of every module under ``root``."""
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        name = ".".join((package,) + rel.with_suffix("").parts)
        out.append((rel.as_posix(), name.removesuffix(".__init__"), ast.parse(path.read_text())))
    return out


def _targets(node, names):
    """The package modules an import node names (``from pkg import submodule`` -> the submodule)."""
    out = []
    if isinstance(node, ast.Import):
        out += [a.name for a in node.names if a.name.startswith("lhl_mujoco")]
    elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lhl_mujoco") and node.level == 0:
        for a in node.names:
            sub = f"{node.module}.{a.name}"
            out.append(sub if sub in names else node.module)
    return out


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in ALLOWED) else None


def _imports(tree):
    return [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]


def layer_violations(modules, lazy_ok=LAZY_OK) -> list[str]:
    """Imports that go up or across the layers, anywhere in a module."""
    names = {name for _, name, _ in modules}
    bad = []
    for rel, name, tree in modules:
        layer = _layer(name)
        for node in _imports(tree):
            for tgt in _targets(node, names):
                other = _layer(tgt)
                if (rel, tgt) in lazy_ok or other is None or layer is None or other == layer:
                    continue
                if other not in ALLOWED[layer]:
                    bad.append(f"{rel}:{node.lineno} ({layer}) imports {tgt} ({other})")
    return bad


def mujoco_in_core(modules) -> list[str]:
    """Imports of MuJoCo or dm_control in core/, anywhere in a module."""
    bad = []
    for rel, name, tree in modules:
        if _layer(name) != "core":
            continue
        for node in _imports(tree):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            bad += [f"{rel}:{node.lineno} imports {m}" for m in mods if m.split(".")[0] in ("mujoco", "dm_control")]
    return bad


def imports_inside_functions(modules, lazy_ok=LAZY_OK) -> list[str]:
    """Package imports inside a function (other than those in ``lazy_ok``) and relative imports inside a function."""
    names = {name for _, name, _ in modules}
    bad = []
    for rel, _, tree in modules:
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in _imports(fn):
                bad += [f"{rel}:{node.lineno} imports {t} inside {fn.name}()" for t in _targets(node, names) if (rel, t) not in lazy_ok]
                if isinstance(node, ast.ImportFrom) and node.level:
                    bad.append(f"{rel}:{node.lineno}: relative import inside {fn.name}()")
    return sorted(set(bad))


def unused_lazy_exceptions(modules, lazy_ok=LAZY_OK) -> list[str]:
    """Entries of ``lazy_ok`` that no function import uses any more (a stale exception hides nothing, but misleads)."""
    names = {name for _, name, _ in modules}
    used = set()
    for rel, _, tree in modules:
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                used |= {(rel, t) for node in _imports(fn) for t in _targets(node, names)}
    return [f"LAZY_OK lists {rel} -> {t}, which no function imports" for rel, t in sorted(set(lazy_ok) - used)]


def import_cycles(modules) -> list[str]:
    """Cycles among module-level imports of package modules (packages' ``__init__`` excluded)."""
    names = {name for _, name, _ in modules}
    packages = {name for rel, name, _ in modules if rel.endswith("__init__.py")}
    graph = {}
    for _, name, tree in modules:
        deps = set()
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(t for t in _targets(node, names) if t in names and t not in packages)
        graph[name] = deps - {name}
    state, stack, cycles = {}, [], []

    def visit(v):
        state[v] = 1
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == 1:
                cycles.append(" -> ".join(stack[stack.index(w):] + [w]))
            elif w not in state:
                visit(w)
        stack.pop()
        state[v] = 2

    for v in sorted(graph):
        if v not in state:
            visit(v)
    return cycles


def definition_violations(modules, wanted=ONE_DEFINITION) -> list[str]:
    """Each name of ``wanted`` defined at module level exactly once, in its module (an alias of an import is no definition)."""
    where = {n: [] for n in wanted}
    for rel, _, tree in modules:
        for node in tree.body:
            found = []
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                found = [node.name]
            elif isinstance(node, (ast.Assign, ast.AnnAssign)) and not isinstance(node.value, ast.Name):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                found = [t.id for t in targets if isinstance(t, ast.Name)]
            for n in found:
                if n in where:
                    where[n].append(rel)
    return [f"{n} is defined in {where[n] or 'no module'}, wanted once in {home}" for n, home in wanted.items() if where[n] != [home]]


def exceptions_outside_errors(modules) -> list[str]:
    """Exception classes (a base named ``...Error`` / ``...Exception``) defined outside ``errors.py``."""
    bad = []
    for rel, _, tree in modules:
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and rel != "errors.py" and any(
                    isinstance(b, ast.Name) and b.id.endswith(("Error", "Exception")) for b in node.bases):
                bad.append(f"{rel}:{node.lineno} defines exception {node.name}; put it in errors.py")
    return bad


MODULES = parse_package(PKG)


def test_the_package_is_all_there():
    """The rules below see every layer (a wrong root would make them pass over nothing)."""
    layers = {_layer(name) for _, name, _ in MODULES}
    assert set(ALLOWED) <= layers, sorted(set(ALLOWED) - layers)
    assert len(MODULES) > 50


#: The rules: each a function of the parsed modules that returns its violations.
RULES = [layer_violations, mujoco_in_core, imports_inside_functions, unused_lazy_exceptions, import_cycles,
         definition_violations, exceptions_outside_errors]


@pytest.mark.parametrize("rule", RULES, ids=[r.__name__ for r in RULES])
def test_rule_holds_over_every_module(rule):
    """Layers; no MuJoCo in core; no package imports in functions (none stale allowed); no import cycles;
    the stage cost, the paper's x0, dt and model loading defined once; exceptions only in errors.py."""
    bad = rule(MODULES)
    assert not bad, f"{rule.__name__}: {len(bad)} violation(s):\n  " + "\n  ".join(bad)


def test_each_rule_catches_its_violation(tmp_path):
    """A small package that breaks every rule once: each rule reports it (and the real package passes above)."""
    files = {
        "errors.py": "class LHLError(Exception):\n    pass\n",
        "core/__init__.py": "",
        "core/problem.py": "import mujoco\nfrom lhl_mujoco.plants import model\nDT = 0.01\n"
                           "def stage_cost():\n    from lhl_mujoco.runs import spec\n",
        "core/other.py": "DT = 0.02\nclass BadError(ValueError):\n    pass\n",
        "plants/__init__.py": "",
        "plants/model.py": "import lhl_mujoco.plants.b\ndef load_model():\n    from . import b\n",
        "plants/b.py": "import lhl_mujoco.plants.model\n",
        "runs/__init__.py": "",
        "runs/spec.py": "",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    mods = parse_package(tmp_path)
    assert layer_violations(mods, lazy_ok=set()) == ["core/problem.py:2 (core) imports lhl_mujoco.plants.model (plants)",
                                                     "core/problem.py:5 (core) imports lhl_mujoco.runs.spec (runs)"]
    assert mujoco_in_core(mods) == ["core/problem.py:1 imports mujoco"]
    assert imports_inside_functions(mods, lazy_ok=set()) == ["core/problem.py:5 imports lhl_mujoco.runs.spec inside stage_cost()",
                                                             "plants/model.py:3: relative import inside load_model()"]
    assert imports_inside_functions(mods, lazy_ok={("core/problem.py", "lhl_mujoco.runs.spec")}) == [
        "plants/model.py:3: relative import inside load_model()"]
    assert unused_lazy_exceptions(mods, lazy_ok={("core/x.py", "lhl_mujoco.runs")}) == [
        "LAZY_OK lists core/x.py -> lhl_mujoco.runs, which no function imports"]
    assert import_cycles(mods) == ["lhl_mujoco.plants.model -> lhl_mujoco.plants.b -> lhl_mujoco.plants.model"]
    assert definition_violations(mods) == [
        "PAPER_X0 is defined in no module, wanted once in core/problem.py",
        "DT is defined in ['core/other.py', 'core/problem.py'], wanted once in core/problem.py"]
    assert exceptions_outside_errors(mods) == ["core/other.py:2 defines exception BadError; put it in errors.py"]
