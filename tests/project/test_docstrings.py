"""Meta-test of the public API's documentation (python-control style): numpydoc sections.

Every name listed here is part of what the README and docs/architecture.md tell users to
call; each has a docstring with a ``Parameters`` section (and ``Returns`` where it returns
a value), so ``help()`` is the documentation.
"""
from __future__ import annotations

import importlib
import inspect

import pytest

#: (module, qualified name, needs Returns)
PUBLIC = [
    ("lhl_mujoco.core.problem", "stage_cost", True),
    ("lhl_mujoco.core.presets", "get_preset", True),
    ("lhl_mujoco.core.checks", "check_vector", True),
    ("lhl_mujoco.plants.model", "load_model", True),
    ("lhl_mujoco.plants.model", "check_model", False),
    ("lhl_mujoco.plants.model", "mujoco_input_matrix", True),
    ("lhl_mujoco.plants.model", "resolve_model", True),
    ("lhl_mujoco.plants.model", "compile_model", True),
    ("lhl_mujoco.plants.arms", "actuated", True),
    ("lhl_mujoco.plants.arms", "inspect_arm", True),
    ("lhl_mujoco.plants.arms", "holding_torques", True),
    ("lhl_mujoco.plants.arms", "inertia_gains", True),
    ("lhl_mujoco.plants.arms", "propose_gains", True),
    ("lhl_mujoco.plants.arms", "operating_points", True),
    ("lhl_mujoco.runs.baselines", "PDController", False),
    ("lhl_mujoco.runs.baselines", "ComputedTorqueController", False),
    ("lhl_mujoco.runs.schedule", "single_task_schedule", True),
    ("lhl_mujoco.runs.schedule", "paper_schedule", True),
    ("lhl_mujoco.runs.schedule", "build_schedule", True),
    ("lhl_mujoco.envs.dmc", "load", True),
    ("lhl_mujoco.analysis.report", "deviation_matrix", True),
    ("lhl_mujoco.analysis.report", "render_video", True),
    ("lhl_mujoco.analysis.report", "feedforward_at_rest", True),
    ("lhl_mujoco.core.checks", "gain_vector", True),
    ("lhl_mujoco.core.checks", "pd_gain", True),
    ("lhl_mujoco.analysis.report_html", "render_html", True),
    ("lhl_mujoco.analysis.report_html", "write_report_html", True),
    ("lhl_mujoco.analysis.rendering", "draw_caption", True),
    ("lhl_mujoco.runs.diagnostics", "Diagnoser", False),
    ("lhl_mujoco.runs.diagnostics", "linear_model", True),
    ("lhl_mujoco.runs.diagnostics", "policy_value", True),
    ("lhl_mujoco.runs.diagnostics", "policy_linearization", True),
    ("lhl_mujoco.runs.diagnostics", "critic_gain", True),
    ("lhl_mujoco.runs.diagnostics", "mc_return", True),
    ("lhl_mujoco.analysis.diagnostics", "operating_point_summary", True),
    ("lhl_mujoco.analysis.figures", "plot_greedy_gain", True),
    ("lhl_mujoco.errors", "ControllerDiverged", False),
    ("lhl_mujoco.errors", "PlantDiverged", False),
]


@pytest.mark.parametrize("module,name,returns", PUBLIC, ids=[f"{m.rsplit('.', 1)[1]}.{n}" for m, n, _ in PUBLIC])
def test_numpydoc_sections(module, name, returns):
    obj = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"{module}.{name} has no docstring"
    assert "Parameters\n----------" in doc, f"{module}.{name}: no numpydoc Parameters section"
    if returns:
        assert "Returns\n-------" in doc, f"{module}.{name}: no numpydoc Returns section"
