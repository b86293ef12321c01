"""The renamed public names: the old spellings still import, warn once, and are the same objects."""
from __future__ import annotations

import ast
import importlib
import warnings
from pathlib import Path

import pytest

import lhl_mujoco
from lhl_mujoco import _deprecation
from lhl_mujoco.runs import baselines, schedule

ROOT = Path(__file__).resolve().parents[2]

#: (module, old name, the object it must be)
RENAMED = [
    ("lhl_mujoco", "paper_multitask", schedule.paper_schedule),
    ("lhl_mujoco", "single_task", schedule.single_task_schedule),
    ("lhl_mujoco", "ComputedTorque", baselines.ComputedTorqueController),
    ("lhl_mujoco", "LQTracker", baselines.LQTrackingController),
    ("lhl_mujoco.runs.schedule", "paper_multitask", schedule.paper_schedule),
    ("lhl_mujoco.runs.schedule", "single_task", schedule.single_task_schedule),
    ("lhl_mujoco.runs.baselines", "ComputedTorque", baselines.ComputedTorqueController),
    ("lhl_mujoco.runs.baselines", "LQTracker", baselines.LQTrackingController),
]


@pytest.fixture
def fresh_warnings(monkeypatch):
    monkeypatch.setattr(_deprecation, "WARNED", set())


@pytest.mark.parametrize("module,old,new", RENAMED, ids=[f"{m}.{o}" for m, o, _ in RENAMED])
def test_old_name_warns_once_and_is_the_new_object(module, old, new, fresh_warnings):
    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=rf"{module}\.{old} is deprecated; use {module}\.{new.__name__}"):
        obj = getattr(mod, old)
    assert obj is new
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert getattr(mod, old) is new  # once: the second use is silent
    assert old not in getattr(mod, "__all__", ())


def test_warning_points_at_the_callers_line(fresh_warnings):
    with pytest.warns(DeprecationWarning) as caught:
        exec(compile("from lhl_mujoco import paper_multitask", "user_script.py", "exec"), {})
    assert caught[0].filename == "user_script.py"


def test_new_names_are_exported_and_unknown_names_still_fail():
    for name in ("paper_schedule", "single_task_schedule", "ComputedTorqueController", "LQTrackingController"):
        assert name in lhl_mujoco.__all__
    with pytest.raises(AttributeError, match="no attribute 'paper_multitasks'"):
        lhl_mujoco.paper_multitasks  # noqa: B018


def test_the_package_uses_only_the_new_names():
    """The old spellings live only in the alias tables: no module, test, example or doc uses them."""
    old = {o for _, o, _ in RENAMED}
    paths = [*ROOT.glob("lhl_mujoco/**/*.py"), *ROOT.glob("tests/**/*.py"), *ROOT.glob("examples/*.py"),
             *ROOT.glob("research/**/*.py"), *ROOT.glob("docs/tools/*.py")]
    found = []
    for path in paths:
        if path.name == "test_deprecations.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            name = node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else None
            if isinstance(node, ast.alias):
                name = node.name
            if name in old:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {name}")
    for path in [ROOT / "README.md", *ROOT.glob("docs/*.md"), ROOT / "examples" / "tutorial.ipynb"]:
        text = path.read_text()
        found += [f"{path.relative_to(ROOT)}: {o}" for o in old if f"{o}(" in text or f"import {o}" in text or f", {o}" in text]
    assert not found, found
