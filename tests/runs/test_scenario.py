"""Scenario files (runs/scenario.py): a typed, frozen Scenario; every key checked by the schema, the
controller's tables by the configuration's own field types; "did you mean"; paths relative to the file."""
from __future__ import annotations

import dataclasses

import pytest

from lhl_mujoco.errors import ScenarioError
from lhl_mujoco.runs.scenario import Scenario, load_scenario, scenario_specs

BASE = """name = "s"
seeds = 2
[plant]
engine = "analytic"
{extra}
[[task]]
reference = "sinusoid"
steps = 20
"""


def write(tmp_path, extra="", top=""):
    p = tmp_path / "s.toml"
    p.write_text(top + "\n" + BASE.format(extra=extra))
    return p


def test_a_scenario_loads_into_a_typed_frozen_scenario(tmp_path):
    sc = load_scenario(write(tmp_path, extra="[controller.critic]\ninner_iterations = 3\nrbf_range = [-1.0, 1.0]\n"
                                              "[controller.overrides]\n\"actor.lambda_a\" = 2.0"))
    assert isinstance(sc, Scenario) and sc.seeds == (0, 1) and sc.n == 4 and sc.m == 2
    assert sc.config.critic.inner_iterations == 3 and sc.config.critic.rbf_range == (-1.0, 1.0) and sc.config.actor.lambda_a == 2.0
    assert dict(sc.overrides) == {"critic.inner_iterations": 3, "critic.rbf_range": (-1.0, 1.0), "actor.lambda_a": 2.0}
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.name = "t"
    short = sc.replace(tasks=tuple({**t, "steps": 5} for t in sc.tasks))
    specs, fam = scenario_specs(short)
    assert {s.steps for s in specs} == {(5,)} and list(fam) == ["s"]


@pytest.mark.parametrize("extra,top,needle", [
    ("", "gama = 0.9", "unknown key gama; did you mean 'gamma'?"),
    ("[noise]\nstdd = 1.0", "", "unknown key noise.stdd; did you mean 'std'?"),
    ("[controller.critic]\ninner_iteration = 3", "", "unknown key controller.critic.inner_iteration; did you mean 'inner_iterations'?"),
    ("[controller]\npreset = \"stabel\"", "", "unknown preset 'stabel'; did you mean 'stable'?"),
    ("[controller.overrides]\n\"critic.lspe_eat\" = 0.5", "", "did you mean 'critic.lspe_eta'?"),
    ("[controller.critic]\nreplay = \"false\"", "", "controller.critic.replay"),
    ("[controller.actor]\nlearn_window = [5, 2]", "", "ActorConfig.learn_window must be () or (start, stop)"),
    ("", "zzzzzz = 1", "valid keys here: name, seeds"),
])
def test_bad_keys_are_named_with_the_closest_valid_one(tmp_path, extra, top, needle):
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, extra=extra, top=top))
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_a_missing_model_says_paths_are_relative_to_the_scenario_file(tmp_path):
    p = write(tmp_path, extra='model = "arms/mine.xml"')  # in [plant]
    with pytest.raises(ScenarioError, match="relative to the scenario file"):
        load_scenario(p)


def test_the_learning_rows_are_diagnosed_unless_the_scenario_turns_it_off(tmp_path):
    from lhl_mujoco.runs.diagnostics import DEFAULT_EVERY
    specs, _ = scenario_specs(load_scenario(write(tmp_path, extra='[compare]\npresets = ["stable-no-lhl"]')))
    assert {(s.label, s.diagnose_every) for s in specs} == {("stable", DEFAULT_EVERY), ("stable-no-lhl", DEFAULT_EVERY),
                                                             ("u0", 0)}  # u0 learns nothing
    sc = load_scenario(write(tmp_path, extra="[diagnostics]\nevery = 0"))
    assert sc.diagnose == (0, 0, 0) and {s.diagnose_every for s in scenario_specs(sc)[0]} == {0}
    sc = load_scenario(write(tmp_path, extra="[diagnostics]\nevery = 50\nmc_states = 2\nfixed_point_steps = 300"))
    assert {(s.diagnose_every, s.diagnose_mc, s.diagnose_fixed_point) for s in scenario_specs(sc)[0]} == {(50, 2, 300), (0, 0, 0)}


@pytest.mark.parametrize("extra,needle", [
    ("[diagnostics]\nevry = 10", "unknown key diagnostics.evry; did you mean 'every'?"),
    ("[diagnostics]\nevery = -1", "diagnostics.every"),
    ("[diagnostics]\nevery = 0\nmc_states = 3", "diagnostics.mc_states = 3 needs the diagnostic on"),
])
def test_bad_diagnostics_keys_are_one_line_naming_the_key(tmp_path, extra, needle):
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, extra=extra))
    assert needle in str(info.value) and "\n" not in str(info.value)
