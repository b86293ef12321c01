"""Model names, the motors added to an unactuated arm, and the model checks of issues 19 and 20 (item 8):
every bad model is one line naming the joint, actuator or option."""
import hashlib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from lhl_mujoco.plants.arms import actuated
from lhl_mujoco.plants.model import (
    ARM_XML,
    MAX_SUBSTEPS,
    check_model,
    compile_model,
    contact_pairs,
    is_paper_arm,
    load_model,
    resolve_model,
)
from lhl_mujoco.plants.plant import MujocoPlant, contact_warning

PAPER = ARM_XML.read_text()


def _variant(tmp_path, old, new, name="arm.xml"):
    assert old in PAPER
    p = tmp_path / name
    p.write_text(PAPER.replace(old, new))
    return p


def test_names_and_package_paths_resolve_in_place():
    jaco = resolve_model("jaco")
    assert jaco.name == "jaco_arm.xml" and jaco.parent.name == "kinova" and "dm_control" in jaco.parts
    assert resolve_model("package://dm_control/third_party/kinova/jaco_arm.xml") == jaco
    assert resolve_model("paper") == ARM_XML.resolve() and is_paper_arm("paper") and not is_paper_arm("jaco")
    assert resolve_model("three_link_arm").name == "three_link_arm.xml"
    assert resolve_model("") == ARM_XML.resolve()


def test_a_relative_path_resolves_from_base_and_the_error_says_so(tmp_path):
    (tmp_path / "m.xml").write_text(PAPER)
    assert resolve_model("m.xml", base=tmp_path) == (tmp_path / "m.xml").resolve()
    with pytest.raises(FileNotFoundError, match=r"nope\.xml.*read relative to the scenario file's folder .*jaco") as e:
        resolve_model("nope.xml", base=tmp_path)
    assert "\n" not in str(e.value)
    with pytest.raises(FileNotFoundError, match="no installed Python package 'no_such_pkg'"):
        resolve_model("package://no_such_pkg/arm.xml")
    with pytest.raises(FileNotFoundError, match="the package 'dm_control' is installed, the file is not in it"):
        resolve_model("package://dm_control/no/arm.xml")


def test_an_unactuated_arm_gets_a_motor_per_joint_and_the_10ms_rk4_step_file_unchanged():
    path = resolve_model("jaco")
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    raw = mujoco.MjModel.from_xml_path(str(path))
    assert raw.nu == 0 and raw.opt.timestep == 0.002  # as dm_control ships it
    model, changes = compile_model("jaco")
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    assert model.nu == model.nv == 6 and model.opt.timestep == 0.01
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert changes[0].startswith("added 6 torque motors (gear 1, unlimited) on joint_1, joint_2")
    assert "timestep 0.002 -> 0.01 s" in changes and "integrator euler -> rk4" in changes
    # each motor drives its joint with gear 1 and no limit; the meshes came from dm_control's folder
    np.testing.assert_array_equal(model.actuator_trnid[:, 0], np.arange(6))
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 1.0)
    assert not model.actuator_ctrllimited.any() and model.nmesh == raw.nmesh > 0
    np.testing.assert_array_equal(model.dof_armature, raw.dof_armature)  # nothing else changed
    np.testing.assert_array_equal(model.body_mass, raw.body_mass)
    assert compile_model(ARM_XML)[1] == ()  # an actuated model is compiled as it is


def test_actuated_jaco_steps_in_a_plant():
    model = actuated("jaco")
    assert (model.nq, model.nv, model.nu) == (6, 6, 6)
    with pytest.warns(UserWarning, match="can make self-contact"):
        plant = MujocoPlant("jaco", g_source="mujoco")
    q0 = np.array([0.0, 2.0, 3.0, 3.1, -1.4, 0.15])
    plant.reset(np.concatenate([q0, np.zeros(6)]))
    x = plant.step(np.zeros(6))
    assert plant.substeps == 1 and np.all(np.isfinite(x)) and plant.input_matrix().shape == (12, 6)


BAD = [  # (what, old, new, the message names)
    ('timestep="0"', 'timestep="0.01"', 'timestep="0"', "option timestep must be a positive number of seconds, got 0"),
    ('timestep="-0.01"', 'timestep="0.01"', 'timestep="-0.01"', "option timestep must be a positive"),
    ('timestep="1e-7"', 'timestep="0.01"', 'timestep="1e-7"', f"1e+05 MuJoCo steps per 0.01 s sample (at most {MAX_SUBSTEPS})"),
    ('timestep="0.003"', 'timestep="0.01"', 'timestep="0.003"', "not an integer multiple of the model timestep 0.003"),
    ("two motors on one joint", '<motor name="elbow" joint="elbow"/>', '<motor name="elbow" joint="shoulder"/>',
     "joint 'shoulder' is driven by 2 actuators (shoulder, elbow) and joint 'elbow' has no actuator"),
    ("a joint with no actuator", '<motor name="elbow" joint="elbow"/>', "", "joint 'elbow' has no actuator"),
    ("a ball joint", '<joint name="elbow"/>', '<joint name="elbow" type="ball"/>', "joint 'elbow' is a ball joint"),
    ("a free joint", '<joint name="shoulder"/>', '<freejoint name="shoulder"/>', "joint 'shoulder' is a free joint"),
    ("activation dynamics", '<motor name="elbow" joint="elbow"/>', '<general name="elbow" joint="elbow" dyntype="filter" dynprm="0.1"/>',
     "actuator 'elbow' has activation dynamics"),
]


@pytest.mark.parametrize("what,old,new,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_models_are_one_line_naming_the_joint_or_option(tmp_path, what, old, new, needle):
    path = _variant(tmp_path, old, new)
    with pytest.raises(ValueError) as e:
        check_model(load_model(path), name=path.name)
    assert needle in str(e.value) and "\n" not in str(e.value) and str(e.value).startswith("arm.xml: ")
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)").replace("+", r"\+")):
        MujocoPlant(path, g_source="mujoco")  # the plant refuses it too, before it steps


def test_a_tendon_that_couples_two_joints_passes_when_the_moment_matrix_has_full_rank(tmp_path):
    tendon = '<tendon><fixed name="t"><joint joint="shoulder" coef="1"/><joint joint="elbow" coef="1"/></fixed></tendon><actuator>'
    path = tmp_path / "t.xml"
    path.write_text(PAPER.replace("<actuator>", tendon).replace('<motor name="elbow" joint="elbow"/>', '<motor name="elbow" tendon="t"/>'))
    check_model(load_model(path))
    path.write_text(PAPER.replace("<actuator>", tendon).replace('<motor name="elbow" joint="elbow"/>', '<motor name="elbow" tendon="t"/>')
                    .replace('<motor name="shoulder" joint="shoulder"/>', '<motor name="shoulder" tendon="t"/>'))
    with pytest.raises(ValueError, match="cannot drive joint .* independently"):
        check_model(load_model(path))


def test_a_model_with_no_actuator_and_a_ball_joint_names_the_ball_joint(tmp_path):
    path = _variant(tmp_path, '<joint name="elbow"/>', '<joint name="elbow" type="ball"/>')
    path.write_text(path.read_text().replace('<motor name="shoulder" joint="shoulder"/>', "").replace('<motor name="elbow" joint="elbow"/>', ""))
    model, changes = compile_model(path)
    assert changes and "on shoulder" in changes[0]  # the hinge got its motor, the ball joint none
    with pytest.raises(ValueError, match="joint 'elbow' is a ball joint"):
        check_model(model)


def test_contact_pairs_hold_every_contact_mujoco_makes_and_the_warning_names_them():
    model = actuated("jaco")
    pairs = {frozenset(p) for p in contact_pairs(model)}
    assert frozenset(("base", "link_1")) not in pairs  # the model's <exclude>
    assert frozenset(("link_1", "link_2")) not in pairs  # parent and child
    assert frozenset(("link_1", "link_3")) in pairs
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(300):  # random poses, many in collision: every contact is one of the listed pairs
        d.qpos[:] = rng.uniform(-np.pi, np.pi, 6)
        mujoco.mj_forward(model, d)
        for c in d.contact[: d.ncon]:
            pair = frozenset(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in (c.geom1, c.geom2))
            assert pair in pairs, pair
            seen.add(pair)
    assert len(seen) >= 5
    line = contact_warning(model, "jaco_arm.xml")
    assert line.startswith(f"jaco_arm.xml can make self-contact between its own links ({len(pairs)} geom pairs: base/link_2,")
    assert "\n" not in line
    assert contact_warning(load_model(ARM_XML), "two_link_arm.xml") is None


def test_the_models_folder_and_names_agree():
    here = Path(__file__).resolve().parents[2] / "models"
    for name in ("two_link_arm", "three_link_arm", "two_link_arm_heavy_tip"):
        assert resolve_model(name) == (here / f"{name}.xml").resolve()
