"""Plants: MuJoCo and analytic engines agree; bad models and inputs are rejected by name."""
import re

import numpy as np
import pytest

from lhl_mujoco.plants import dynamics as D
from lhl_mujoco.plants.plant import (
    AnalyticPlant,
    MujocoPlant,
    Plant,
    PlantDiverged,
    load_model,
    make_plant,
    mujoco_input_matrix,
)

X0 = np.array([0.0, 1.0, 1.0, 0.0])


def pd_policy(t, x):
    """Nonlinear state feedback with an explicit time dependence."""
    return np.array([-40 * np.sin(x[0] - 0.5) - 8 * x[2] + np.cos(3 * t), -25 * x[1] ** 3 - 5 * x[3]])


def rollout(plant, steps, policy=None):
    plant.reset(X0)
    xs = [plant.state]
    for _ in range(steps):
        u = np.zeros(plant.m) if policy is None else policy(plant.time, plant.state)
        xs.append(plant.step(u))
    return np.array(xs)


ARM_BODY = """
<mujoco>
  <option timestep="{timestep}"/>
  <worldbody>
    <body>
      <joint name="j1" type="{type1}" axis="0 -1 0"/>
      <inertial pos="1 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
      <body pos="1 0 0">
        <joint name="j2" type="hinge" axis="0 -1 0"/>
        <inertial pos="1 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
      </body>
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>
"""
TWO_MOTORS = '<motor joint="j1"/><motor joint="j2"/>'


def write_xml(tmp_path, name="arm.xml", timestep=0.01, type1="hinge", actuators=TWO_MOTORS):
    path = tmp_path / name
    path.write_text(ARM_BODY.format(timestep=timestep, type1=type1, actuators=actuators))
    return path


# ---------------------------------------------------------------- engines agree


def test_plants_implement_the_interface():
    for plant in (MujocoPlant(), AnalyticPlant(), make_plant("mujoco"), make_plant("analytic", integrator="euler")):
        assert isinstance(plant, Plant)
        assert (plant.n, plant.m, plant.dt) == (4, 2, 0.01)
        assert plant.input_matrix().shape == (4, 2)
    with pytest.raises(ValueError, match="unknown plant engine 'bullet'"):
        make_plant("bullet")


def test_rk4_vs_rk4_agree_after_one_second():
    gap_open = np.abs(rollout(MujocoPlant(integrator="rk4"), 100) - rollout(AnalyticPlant("rk4"), 100)).max()
    gap_pd = np.abs(rollout(MujocoPlant(), 100, pd_policy) - rollout(AnalyticPlant(), 100, pd_policy)).max()
    assert gap_open <= 1e-10 and gap_pd <= 1e-10, (gap_open, gap_pd)


@pytest.mark.parametrize("mj_integrator", ["euler", "implicitfast"])
def test_euler_pairs_agree(mj_integrator):
    mj, an = MujocoPlant(integrator=mj_integrator), AnalyticPlant("euler")
    assert mj.integrator == mj_integrator
    assert np.abs(rollout(mj, 100) - rollout(an, 100)).max() <= 1e-10
    assert np.abs(rollout(mj, 300, pd_policy) - rollout(an, 300, pd_policy)).max() <= 1e-10


def test_time_accumulates_identically():
    mj, an = MujocoPlant(), AnalyticPlant()
    rollout(mj, 250), rollout(an, 250)
    assert mj.time == an.time


def test_state_is_a_copy():
    plant = MujocoPlant(x0=X0)
    s = plant.state
    s[:] = 99.0
    assert np.array_equal(plant.state, X0)
    assert np.array_equal(plant.reset(), np.zeros(4)) and plant.time == 0.0


def test_mujoco_input_matrix_equals_analytic_g():
    plant = MujocoPlant(g_source="mujoco")
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = np.r_[rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)]
        assert np.abs(plant.input_matrix(x) - D.input_matrix(x)).max() <= 1e-12
    # the plant's own data was not touched
    assert np.array_equal(plant.state, np.zeros(4))


def test_mujoco_input_matrix_handles_gear_and_slide_joints(tmp_path):
    """For Euler the discrete map is exactly affine in u, so g is its exact u-Jacobian."""
    acts = '<motor joint="j1" gear="2.5"/><motor joint="j2" gear="-0.5"/>'
    plant = MujocoPlant(write_xml(tmp_path, type1="slide", actuators=acts), integrator="euler", g_source="mujoco")
    x = np.array([0.2, 0.7, -0.3, 1.1])
    g = plant.input_matrix(x)
    fd = np.empty((4, 2))
    for j in range(2):
        du = np.zeros(2)
        du[j] = 1.0
        plant.reset(x)
        plus = plant.step(du)
        plant.reset(x)
        minus = plant.step(-du)
        fd[:, j] = (plus - minus) / 2
    assert np.allclose(g, fd, rtol=1e-9, atol=1e-14)
    assert np.allclose(g, mujoco_input_matrix(plant.model, None, x, 0.01), rtol=0, atol=0)


def test_substeps(tmp_path):
    plant = MujocoPlant(write_xml(tmp_path, timestep=0.0025), integrator="euler")
    assert plant.substeps == 4
    plant.step([0.0, 0.0])
    assert plant.time == pytest.approx(0.01)


# ---------------------------------------------------------------- bad models


def test_missing_file_names_the_path(tmp_path):
    missing = tmp_path / "nope.xml"
    with pytest.raises(FileNotFoundError, match="nope.xml"):
        MujocoPlant(missing)


def test_malformed_xml_names_the_file_and_mujocos_message(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"broken\.xml.*(?s:XML)"):
        load_model(bad)


def test_underactuated_model(tmp_path):
    with pytest.raises(ValueError, match="not fully actuated: 1 actuator"):
        MujocoPlant(write_xml(tmp_path, actuators='<motor joint="j1"/>'))


def test_ball_joint_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="joint 'j1' is a ball joint"):
        MujocoPlant(write_xml(tmp_path, type1="ball"))


def test_strict_joint_count(tmp_path):
    with pytest.raises(ValueError, match="expected 3 joints, got 2"):
        MujocoPlant(write_xml(tmp_path), expect_joints=3)


def test_timestep_must_divide_dt(tmp_path):
    with pytest.raises(ValueError, match="not an integer multiple of the model timestep 0.003"):
        MujocoPlant(write_xml(tmp_path, timestep=0.003))


def test_bad_options():
    with pytest.raises(ValueError, match="unknown MuJoCo integrator 'rk45'"):
        MujocoPlant(integrator="rk45")
    with pytest.raises(ValueError, match="unknown g_source 'guess'"):
        MujocoPlant(g_source="guess")
    with pytest.raises(ValueError, match="unknown analytic integrator 'rk2'"):
        AnalyticPlant("rk2")


def test_analytic_g_needs_the_paper_arm(tmp_path):
    path = tmp_path / "one.xml"
    path.write_text('<mujoco><worldbody><body><joint name="j" type="hinge"/><inertial pos="1 0 0" mass="1" '
                    'diaginertia="1 1 1"/></body></worldbody><actuator><motor joint="j"/></actuator></mujoco>')
    with pytest.raises(ValueError, match="g_source='mujoco'"):
        MujocoPlant(path)
    assert MujocoPlant(path, g_source="mujoco").input_matrix().shape == (2, 1)


# ---------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("make", [MujocoPlant, AnalyticPlant])
@pytest.mark.parametrize("method, arg, match", [
    ("step", [1.0, 2.0, 3.0], "control must have 2 entries, got 3"),
    ("step", [1.0, np.nan], "control contains NaN at index 1"),
    ("step", [np.inf, 0.0], "control contains inf at index 0"),
    ("step", 1.0, "control must be a vector of 2 entries, got a scalar"),
    ("reset", [0.0, 1.0, 1.0], "state must have 4 entries, got 3"),
    ("reset", [0.0, np.nan, 1.0, 0.0], "state contains NaN"),
    ("input_matrix", np.zeros((2, 3)), r"state must be a vector of 4 entries, got shape \(2, 3\)"),
])
def test_bad_inputs_are_named(make, method, arg, match):
    plant = make()
    with pytest.raises(ValueError, match=match):
        getattr(plant, method)(arg)


@pytest.mark.parametrize("make", [MujocoPlant, AnalyticPlant])
def test_divergence_raises_and_keeps_the_last_good_state(make):
    plant = make(x0=X0)
    plant.step([1.0, 1.0])
    good, t = plant.state, plant.time
    with pytest.raises(PlantDiverged, match="diverged") as info:
        plant.step([1e300, 1e300])
    assert np.array_equal(plant.state, good) and plant.time == t
    assert np.array_equal(info.value.state, good)


def test_mujoco_step_without_control_needs_a_callback():
    with pytest.raises(ValueError, match="control is required"):
        MujocoPlant().step()


def test_a_copied_mujoco_plant_steps_on_its_own_data():
    """The plant caches views of its MjData (qpos, qvel, ctrl, warnings) for the step; a deep copy
    or a pickle binds them to its own data: it continues identically and leaves the original alone."""
    import copy
    import pickle

    a = MujocoPlant(x0=X0)
    a.step([1.0, -1.0])
    for b in (copy.deepcopy(a), pickle.loads(pickle.dumps(a))):
        before = a.state
        xb = [b.step([0.5, 0.2]) for _ in range(5)]
        assert np.array_equal(a.state, before)
        ref = MujocoPlant(x0=X0)
        ref.step([1.0, -1.0])
        assert np.array_equal(np.array(xb), np.array([ref.step([0.5, 0.2]) for _ in range(5)]))
        with pytest.raises(PlantDiverged):
            b.step([1e300, 1e300])
        assert np.array_equal(b.state, xb[-1])


@pytest.mark.parametrize("v", [np.array([1.0, 2.0]), [1.0, 2.0], np.array([1, 2]), np.array([[1.0], [2.0]]),
                               np.array([np.nan, 0.0]), np.array([0.0, -np.inf]), np.array([1e308, 1e308]),
                               np.array([1.0, 2.0, 3.0]), np.float32([1.0, 2.0]), 3.0])
def test_the_fast_vector_check_is_check_vector(v):
    """checked_vector (the plant's and the callback's fast path) returns what check_vector returns
    and raises what it raises, for every kind of input."""
    from lhl_mujoco.core.checks import check_vector
    from lhl_mujoco.plants.callback import checked_vector, is_finite_vector

    try:
        want = check_vector(v, 2, "control")
    except ValueError as exc:
        with pytest.raises(ValueError, match=re.escape(str(exc))):
            checked_vector(v, (2,), "control")
        assert not is_finite_vector(v, (2,))
        return
    got = checked_vector(v, (2,), "control")
    assert got.dtype == want.dtype and np.array_equal(got, want) and got is not v


def test_the_runaway_test_matches_numpy():
    from lhl_mujoco.plants.model import MAX_VALUE
    from lhl_mujoco.plants.plant import _runaway

    for x in ([0.0, 1.0], [np.nan, 1.0], [1.0, np.nan], [np.inf, 0.0], [0.0, -np.inf], [MAX_VALUE, -MAX_VALUE],
              [np.nextafter(MAX_VALUE, np.inf), 0.0], [0.0, -np.nextafter(MAX_VALUE, np.inf)], [1e308, 1e308], [5e9] * 4):
        x = np.array(x)
        assert _runaway(x) == (not np.all(np.isfinite(x)) or bool(np.any(np.abs(x) > MAX_VALUE))), x
