"""One exceptions module (python-control style): every deliberate error derives from LHLError.

The scan reads the package source (ast) and fails on a ``ValueError``, ``TypeError`` or
``RuntimeError`` raised or made (``failure = RuntimeError(...)``, raised later, counts too); bad input
raises :class:`~lhl_mujoco.errors.ConfigError` (a ``ValueError``) or
:class:`~lhl_mujoco.errors.ConfigTypeError` (also a ``TypeError``), a call in the wrong state
:class:`~lhl_mujoco.errors.StateError` (a ``RuntimeError``), so callers that catch the built-ins keep
working.  Inside pydantic validators a ``ValueError`` is pydantic's own protocol (it becomes a
ValidationError, which the loaders turn into a ConfigError), so those are allowed.
"""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from lhl_mujoco import errors
from lhl_mujoco.envs.gym import ArmTrackEnv
from lhl_mujoco.envs.task import TrackingEpisode
from lhl_mujoco.runs.schedule import paper_schedule

PKG = Path(__file__).resolve().parents[2] / "lhl_mujoco"
BUILTINS = {"ValueError", "TypeError", "RuntimeError"}
VALIDATORS = {"field_validator", "model_validator"}

#: Folders not converted yet, and why.  Remove an entry when its folder is converted.
ALLOWED: dict[str, str] = {}
#: Single built-in exceptions kept on purpose: (file, name) -> why.
KEPT: dict[tuple[str, str], str] = {
    ("runs/executor.py", "RuntimeError"): "stands in for a worker's own exception that cannot be pickled; the parent raises it as that item's error",
}


def _is_validator(fn) -> bool:
    for d in fn.decorator_list:
        f = d.func if isinstance(d, ast.Call) else d
        if (f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")) in VALIDATORS:
            return True
    return False


def builtin_raises(tree) -> list[tuple[int, str]]:
    """(line, exception name) of each built-in of ``BUILTINS`` raised (``raise E`` / ``raise E(...)``) or
    made (``E(...)`` anywhere, to be raised later) outside a pydantic validator."""
    found = set()

    def visit(node, in_validator):
        for child in ast.iter_child_nodes(node):
            inside = in_validator or (isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) and _is_validator(child))
            exc = None
            if isinstance(child, ast.Raise) and child.exc is not None:
                exc = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
            elif isinstance(child, ast.Call):
                exc = child.func
            if isinstance(exc, ast.Name) and exc.id in BUILTINS and not inside:
                found.add((child.lineno, exc.id))
            visit(child, inside)

    visit(tree, False)
    return sorted(found)


def test_no_builtin_value_type_or_runtime_errors_are_raised():
    bad, kept = [], set()
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        if rel.parts[0] in ALLOWED:
            continue
        for line, name in builtin_raises(ast.parse(path.read_text())):
            if (rel.as_posix(), name) in KEPT:
                kept.add((rel.as_posix(), name))
            else:
                bad.append(f"lhl_mujoco/{rel}:{line}: raise {name}")
    assert not bad, ("raise an lhl_mujoco.errors class instead (ConfigError for bad input, StateError for a call in the wrong state):\n"
                     + "\n".join(bad))
    assert kept == set(KEPT), f"KEPT lists raises that are gone: {sorted(set(KEPT) - kept)}"


def test_the_scan_finds_what_it_looks_for():
    src = '''
def f(x):
    if x:
        raise ValueError("bad")
    raise TypeError
def g():
    failure = RuntimeError("later")
    raise failure
class M:
    @field_validator("a")
    @classmethod
    def _a(cls, v):
        raise ValueError("pydantic's protocol")
'''
    assert builtin_raises(ast.parse(src)) == [(4, "ValueError"), (5, "TypeError"), (7, "RuntimeError")]


def test_allow_list_names_existing_folders():
    for folder in ALLOWED:
        assert (PKG / folder).is_dir(), f"{folder}: no such subpackage; drop it from ALLOWED"


def test_every_error_class_derives_from_lhlerror():
    for name in errors.__all__:
        obj = getattr(errors, name)
        if isinstance(obj, type) and name != "RunInterrupted":  # Ctrl-C stays a KeyboardInterrupt
            assert issubclass(obj, errors.LHLError), name


@pytest.mark.parametrize("cls,builtin", [(errors.ConfigError, ValueError), (errors.ScenarioError, ValueError),
                                         (errors.ModelError, ValueError), (errors.ConfigTypeError, TypeError),
                                         (errors.ConfigTypeError, ValueError)])
def test_input_errors_are_still_the_builtins_callers_catch(cls, builtin):
    assert issubclass(cls, errors.ConfigError) and issubclass(cls, builtin)
    with pytest.raises(builtin):
        raise cls("x")


def test_package_raises_the_subclasses():
    with pytest.raises(errors.ConfigError, match="three tasks"):
        paper_schedule((1, 2))
    with pytest.raises(errors.ConfigTypeError, match="ReferenceSchedule"):
        TrackingEpisode("paper")


def test_a_call_in_the_wrong_state_is_a_state_error_and_still_a_runtime_error():
    assert issubclass(errors.StateError, errors.LHLError) and issubclass(errors.StateError, RuntimeError)
    env = ArmTrackEnv(schedule="single", steps=3)
    with pytest.raises(errors.StateError, match="call reset"):
        env.step(np.zeros(env.action_space.shape))
