"""Property tests (hypothesis) and per-preset determinism on both backends (issue 10).

* Generated scenario files: every outcome is a valid scenario (which then runs) or a one-line
  :class:`ScenarioError` -- never another exception, never a multi-line message.
* Generated controller inputs: learn() either steps or refuses with a one-line error, and a
  refusal leaves the state as it was.
* Determinism, as dm_control's domain tests do it: every preset, both backends, the same seed
  twice gives identical records, and the records are finite.
"""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from preset_cover import presets_to_test  # noqa: E402

from lhl_mujoco.core.controller import LHLController  # noqa: E402
from lhl_mujoco.core.presets import get_preset  # noqa: E402
from lhl_mujoco.errors import ControllerDiverged, ScenarioError  # noqa: E402
from lhl_mujoco.plants.plant import AnalyticPlant  # noqa: E402
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs  # noqa: E402
from lhl_mujoco.runs.spec import RunSpec, run_spec  # noqa: E402

# --------------------------------------------------------------------------- generated scenarios
weird = st.one_of(st.booleans(), st.integers(-3, 10**13), st.floats(allow_nan=True, allow_infinity=True),
                  st.text(max_size=6), st.lists(st.integers(-2, 5), max_size=3), st.just("false"), st.just([0.1, 0.2]))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if np.isnan(v) else ("inf" if v == np.inf else "-inf" if v == -np.inf else repr(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    return str(v)


KEYS = [("", "name"), ("", "seeds"), ("", "gamma"), ("", "dt"), ("", "R"), ("", "Q"), ("", "x0"), ("", "nope"),
        ("noise", "per_task"), ("noise", "std"), ("noise", "steps"), ("compare", "context"), ("compare", "presets"),
        ("controller", "kp"), ("controller", "policy"), ("controller.critic", "hidden"), ("controller.critic", "inner_iterations"),
        ("controller.actor", "error_clip"), ("controller.overrides", "divergence_weights"), ("controller.overrides", "divergence_state"),
        ("task", "steps"), ("task", "restart_clock"), ("task", "amplitude"), ("task", "frequency"), ("task", "position")]


@st.composite
def scenarios(draw):
    edits = draw(st.dictionaries(st.sampled_from(KEYS), weird, max_size=3))
    tables = {"": {"name": "p", "seeds": [0]}, "plant": {"engine": "analytic"}, "task": {"steps": 20}}
    for (table, key), v in edits.items():
        tables.setdefault(table, {})[key] = v
    lines = [f"{k} = {_toml_value(v)}" for k, v in tables.pop("").items()]
    task = tables.pop("task")
    for t, kv in tables.items():
        lines.append(f"[{t}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in kv.items()]
    lines.append("[[task]]")
    lines += [f"{k} = {_toml_value(v)}" for k, v in task.items()]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=scenarios())
def test_generated_scenarios_run_or_fail_with_one_named_line(tmp_path, text):
    p = tmp_path / "g.toml"
    p.write_text(text)
    try:
        sc = load_scenario(p)
    except ScenarioError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, msg
        return
    if sum(t["steps"] for t in sc.tasks) * len(sc.seeds) > 400 or len(sc.seeds) > 2:
        return  # valid, but too long for a property test
    specs, _ = scenario_specs(sc, backend="numpy")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for s in specs[:2]:
            rec = run_spec(s)  # a valid scenario runs: a record (diverged or not), no exception
            assert rec.x.shape[0] == sum(t["steps"] for t in sc.tasks) + 1


# --------------------------------------------------------------------------- generated controller inputs
vec = st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=0, max_size=5)


@settings(max_examples=80, deadline=None)
@given(x=vec, u=vec, x1=vec)
@example(x=[0.0, 0.0, 0.0, 5.64e102], u=[0.0, 0.0], x1=[0.0] * 4)  # a huge but finite state: the step fails half way
def test_generated_learn_inputs_step_or_refuse_cleanly(x, u, x1):
    p = AnalyticPlant()
    c = LHLController(get_preset("stable"), p, 0)
    xd = np.zeros(4)
    before = {k: np.copy(v) for k, v in c.state_dict().items() if isinstance(v, np.ndarray)}
    try:
        c.learn(np.array(x), xd, np.array(u), np.array(x1), xd)
    except (ValueError, ControllerDiverged) as exc:
        assert str(exc) and "\n" not in str(exc)
        if isinstance(exc, (ControllerDiverged, np.linalg.LinAlgError)):  # failed half way: never used again
            assert c.broken
            with pytest.raises(ControllerDiverged):
                c.learn(np.zeros(4), xd, np.zeros(2), np.zeros(4), xd)
        else:  # refused: nothing changed
            after = c.state_dict()
            assert c.k == 0 and all(np.array_equal(v, after[k], equal_nan=True) for k, v in before.items())
        return
    assert c.k == 1


# --------------------------------------------------------------------------- determinism, per preset and backend
@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("preset", presets_to_test())  # the pairwise cover of the presets' options
def test_same_seed_same_record(preset, backend):
    spec = RunSpec(label=preset, controller=preset, seed=4, plant="analytic", steps=(40, 40, 40), backend=backend)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba falls back to numpy for what it does not cover, with a warning
        a, b = run_spec(spec), run_spec(spec)
    for name in ("x", "u", "cost", "td", "u_tilde", "critic_norm", "actor_norm"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.diverged_at == b.diverged_at
    n = a.valid_steps
    assert np.all(np.isfinite(a.x[: n + 1])) and np.all(np.isfinite(a.u[:n])), "non-finite values before the end of the valid steps"


def test_actuator_limits_are_what_the_record_holds(tmp_path):
    from pathlib import Path

    from lhl_mujoco.plants.plant import MujocoPlant
    from lhl_mujoco.runs.baselines import PDController
    from lhl_mujoco.runs.rollout import rollout
    from lhl_mujoco.runs.schedule import single_task_schedule

    xml = (Path(__file__).resolve().parents[2] / "models" / "two_link_arm.xml").read_text()
    lim = tmp_path / "lim.xml"
    lim.write_text(xml.replace('<motor ctrllimited="false" gear="1"/>', '<motor ctrllimited="true" ctrlrange="-5 5" gear="1"/>'))
    for cb in (False, True):
        plant = MujocoPlant(lim)
        rec = rollout(plant, PDController(4, 2, 100, 20, np.eye(4), 0.01 * np.eye(2)), single_task_schedule(30), callback_route=cb)
        assert np.nanmax(np.abs(rec.u)) <= 5.0 and plant.clipped > 0
        assert np.allclose(plant.data.ctrl, rec.u[-1])  # what MuJoCo applied last


def test_a_model_with_contacts_gets_a_warning(tmp_path):
    from pathlib import Path

    from lhl_mujoco.plants.plant import MujocoPlant

    xml = (Path(__file__).resolve().parents[2] / "models" / "two_link_arm.xml").read_text()
    c = tmp_path / "contact.xml"
    c.write_text(xml.replace('<flag contact="disable"/>', "").replace('<geom contype="0" conaffinity="0" mass="0"/>',
                                                                       '<geom contype="1" conaffinity="1" mass="0"/>'))
    with pytest.warns(UserWarning, match="contacts"):
        MujocoPlant(c)
