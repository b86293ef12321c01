"""Scenarios on other arms: model names, paths relative to the scenario, x0 inside the joint
limits, blended tasks, and the conflict suite built for another arm."""
from pathlib import Path

import numpy as np
import pytest

from lhl_mujoco.errors import ScenarioError
from lhl_mujoco.plants.arms import actuated, holding_torques
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.schedule import Blended, DecayingSinusoid, build_schedule
from lhl_mujoco.runs.studies import build_specs
from lhl_mujoco.runs.suites import SUITES, BlendedSinusoid, arm_suite, get_suite, suite_schedule

JACO = """name = "j"
{x0}
[plant]
model = "{model}"
[[task]]
reference = "setpoint"
position = [0.0, 2.0, 3.0, 3.1, -1.4, 0.15]
steps = 20
"""


def test_a_start_outside_a_joint_limit_is_refused_naming_the_joint(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(JACO.format(x0="", model="jaco"))
    with pytest.raises(ScenarioError, match=r"x0 \(left out\): joint 'joint_2' starts at 0, outside its range \[0.8203, 5.463\]"):
        load_scenario(p)
    p.write_text(JACO.format(x0="x0 = [0.0, 2.0, 6.2, 3.1, -1.4, 0.15, 0, 0, 0, 0, 0, 0]", model="jaco"))
    with pytest.raises(ScenarioError, match="x0: joint 'joint_3' starts at 6.2"):
        load_scenario(p)
    p.write_text(JACO.format(x0="x0 = [0.0, 2.0, 3.0, 3.1, -1.4, 0.15, 0, 0, 0, 0, 0, 0]", model="package://dm_control/third_party/kinova/jaco_arm.xml"))
    sc = load_scenario(p)
    assert sc.n == 12 and sc.model.endswith("kinova/jaco_arm.xml")


def test_a_missing_model_says_where_it_was_looked_for(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(JACO.format(x0="", model="arms/nope.xml"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert msg.startswith("plant.model: MJCF model file not found: ") and str(tmp_path / "arms" / "nope.xml") in msg
    assert "relative to the scenario file's folder" in msg and "\n" not in msg


def test_blended_equals_the_suites_blended_sinusoid():
    start, point, amp = (0.1, -0.2, 0.4), (1.0, 0.5, -0.3), (0.2, 0.1, 0.3)
    ref = Blended(DecayingSinusoid(frequency=1.3, decay=0.0, amplitude=amp, phase=(0.0,) * 3, offset=point), start, 2.5)
    suite = BlendedSinusoid(point=point, start=start, blend=2.5, amplitude=amp, frequency=1.3, phase=(0.0,) * 3)
    t = np.linspace(0, 6, 601)
    np.testing.assert_allclose(ref(t), suite(t), atol=1e-12)
    np.testing.assert_allclose(ref(0.0)[:3], start, atol=1e-12)
    # the velocity is the position's derivative
    h = 1e-6
    np.testing.assert_allclose((ref(1.0 + h)[:3] - ref(1.0 - h)[:3]) / (2 * h), ref(1.0)[3:], atol=1e-6)


def test_scenario_tasks_blend_from_the_previous_tasks_centre(tmp_path):
    p = tmp_path / "b.toml"
    p.write_text("""name = "b"
x0 = [0.3, -0.3, 0.0, 0.0]
[plant]
engine = "analytic"
[[task]]
reference = "sinusoid"
frequency = 3.141592653589793
decay = 0.0
amplitude = [0.1, 0.1]
phase = [0.0, 0.0]
offset = [0.3, -0.3]
steps = 400
[[task]]
reference = "setpoint"
position = [1.0, 0.5]
blend = 2.0
steps = 400
[[task]]
reference = "sinusoid"
frequency = 3.141592653589793
decay = 0.0
amplitude = [0.1, 0.1]
phase = [0.0, 0.0]
offset = [0.3, -0.3]
blend = 2.0
steps = 400
""")
    sc = load_scenario(p)
    assert sc.tasks[1]["start"] == (0.3, -0.3) and sc.tasks[2]["start"] == (1.0, 0.5)
    xd = build_schedule(sc.tasks).xd_array()
    np.testing.assert_allclose(xd[400, :2], [0.3, -0.3], atol=1e-12)  # task 2 starts where task 1's centre is
    np.testing.assert_allclose(xd[799, :2], [1.0, 0.5], atol=1e-12)  # and reaches its setpoint
    assert np.abs(np.diff(xd[:, :2], axis=0)).max() < 0.02  # no jump anywhere (each sinusoid task is two whole periods)
    p.write_text(p.read_text().replace("blend = 2.0", "blend = -1.0", 1))
    with pytest.raises(ScenarioError, match=r"task\[2\].blend"):
        load_scenario(p)


def test_the_paper_arms_suite_is_unchanged_and_another_arm_gets_its_own():
    assert get_suite("conflict") is SUITES["conflict"] and get_suite("conflict", "paper") is SUITES["conflict"]
    np.testing.assert_array_equal(suite_schedule("conflict").xd_array(), SUITES["conflict"].schedule().xd_array())
    suite = arm_suite("conflict", "three_link_arm")
    assert suite is arm_suite("conflict", "three_link_arm")  # cached
    assert suite.points.shape == (3, 3) and np.allclose(suite.points[0], suite.points[2])
    model = actuated("three_link_arm")
    ta, tb = holding_torques(model, suite.points[0]), holding_torques(model, suite.points[1])
    assert np.all(ta * tb < 0)  # gravity changes sign on every joint between A and B
    xd = suite_schedule("conflict", (600, 600, 600), model="three_link_arm").xd_array()
    np.testing.assert_allclose(xd[0, :3], suite.points[0], atol=1e-12)  # starts at A: x0 = x_d(0)


def test_build_specs_puts_the_arms_settings_on_every_row():
    ov = (("Q", (1.0,) * 6), ("R", (1e-4,) * 3), ("kp", (1.0, 2.0, 3.0)), ("kd", (0.1, 0.2, 0.3)))
    specs, fam = build_specs("lifelong", ["stable"], [0], suite="conflict", model_path="three_link_arm", g_source="mujoco",
                             x0=(0.0,) * 6, overrides=ov)
    assert all(s.overrides[:4] == ov and s.x0 == (0.0,) * 6 for s in specs)
    assert fam["stable"]["overrides"] == ov
    assert specs[0].config().kp == (1.0, 2.0, 3.0)
    u0 = next(s for s in specs if s.controller == "u0")
    assert dict(u0.overrides)["kd"] == (0.1, 0.2, 0.3)


def test_the_three_link_example_still_loads():
    sc = load_scenario(Path(__file__).resolve().parents[2] / "examples" / "scenario_three_link.toml")
    specs, _ = scenario_specs(sc, [0])
    assert sc.model_changes == () and specs[0].model_path.endswith("three_link_arm.xml")
