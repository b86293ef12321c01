"""The arm tool's library (plants/arms.py): inspection, holding torques, the D29 gain rule with its
sampled-loop check, the noise scale, the operating points and the x0 check."""
import mujoco
import numpy as np
import pytest

from lhl_mujoco.plants import arms
from lhl_mujoco.plants.dynamics import gravity_torque, mass_matrix
from lhl_mujoco.plants.linear import check_pd, holding_control
from lhl_mujoco.plants.model import ARM_XML, load_model


def test_inspection_lists_joints_limits_and_what_changed():
    info = arms.inspect_arm("jaco")
    assert [j.name for j in info.joints] == [f"joint_{i}" for i in range(1, 7)]
    j2 = info.joints[1]
    assert j2.range == pytest.approx((0.820305, 5.462881)) and j2.armature == 4 and j2.frictionloss == 2
    assert info.joints[0].range is None and info.joints[3].armature == 2 and j2.actuator == "joint_2_motor" and j2.gear == 1
    assert info.timestep == 0.01 and info.integrator == "rk4" and len(info.changes) == 3
    text = "\n".join(info.lines())
    assert "joint_2        hinge  [0.82, 5.46]" in text and "contacts: 41 geom pairs can touch" in text
    paper = arms.inspect_arm(ARM_XML)
    assert paper.changes == () and paper.contact_pairs == () and "changed: nothing" in "\n".join(paper.lines())


def test_holding_torques_are_the_paper_arms_gravity_and_the_holding_control():
    model = load_model(ARM_XML)
    for q in ([0.0, 0.0], [0.3, -0.3], [1.6, 1.2]):
        np.testing.assert_allclose(arms.holding_torques(model, q), gravity_torque(np.array(q)), atol=1e-9)
        np.testing.assert_allclose(arms.holding_torques(model, q), holding_control(model, q), atol=1e-9)
    jaco = arms.actuated("jaco")
    tau = arms.holding_torques(jaco, [0.0, 2.0, 3.0, 3.1, -1.4, 0.15])
    assert abs(tau[0]) < 1e-9 and abs(tau[1]) > 1  # joint 1 is vertical: no gravity on it


def test_the_mass_matrix_is_mujocos_with_armature():
    model = load_model(ARM_XML)
    np.testing.assert_allclose(arms.mass_matrix(model, [0.2, 0.7]), mass_matrix(np.array([0.2, 0.7])), atol=1e-9)
    jaco = arms.actuated("jaco")
    M = arms.mass_matrix(jaco, [0.0, 2.0, 3.0, 3.1, -1.4, 0.15])
    assert np.all(np.diag(M) >= jaco.dof_armature) and np.allclose(M, M.T)


@pytest.mark.parametrize("name,kp,kd", [("three_link_arm", (490.0, 93.4, 61.2), (24.5, 4.67, 3.06)),
                                        ("two_link_arm_heavy_tip", (500.0, 117.6), (25.0, 5.88))])
def test_the_d29_rule_gives_the_example_scenarios_gains(name, kp, kd):
    """The gains of examples/scenario_three_link.toml and scenario_heavy_tip.toml come from this rule."""
    assert arms.inertia_gains(arms.actuated(name)) == (kp, kd)


def test_the_rule_scales_kd_by_the_inverse_apparent_inertia():
    model = load_model(ARM_XML)
    q = np.zeros(2)
    minv = np.diag(np.linalg.inv(mass_matrix(q)))
    kp, kd = arms.inertia_gains(model, q, damping=0.4, ratio=10.0)
    np.testing.assert_allclose(kd, 0.4 / (minv * 0.01), rtol=2e-3)
    np.testing.assert_allclose(kp, 10.0 * np.array(kd))
    # over several poses the lightest pose sets each joint's kd
    poses = np.array([[0.0, 0.0], [0.0, 2.5]])
    worst = np.max([np.diag(np.linalg.inv(mass_matrix(p))) for p in poses], axis=0)
    np.testing.assert_allclose(arms.inertia_gains(model, poses)[1], 0.5 / (worst * 0.01), rtol=2e-3)


def test_proposed_gains_pass_the_sampled_loop_check_and_shrink_when_they_would_not():
    model = arms.actuated("three_link_arm")
    poses = np.array([[0.0, 0.0, 0.0], [0.65, -0.4, -0.29]])
    g = arms.propose_gains(model, poses)
    assert g.damping == arms.GAIN_DAMPING and g.check.stable and "stable" in g.how
    # damping 3 (kd dt / m well past the RK4 limit) is unstable as given; the proposal lowers it
    assert not check_pd(model, *arms.inertia_gains(model, poses, damping=3.0), poses).stable
    g = arms.propose_gains(model, poses, damping=3.0)
    assert g.check.stable and g.damping < 3.0 and "lowered from 3" in g.how
    assert check_pd(model, g.kp, g.kd, poses).stable


def test_the_noise_scale_is_the_smallest_inertia_over_the_paper_arms():
    assert arms.noise_scale(load_model(ARM_XML)) == 1.0
    assert arms.noise_scale(arms.actuated("three_link_arm")) == 0.24  # the example's 0.25 (D29)
    assert arms.noise_scale(arms.actuated("two_link_arm_heavy_tip")) == 0.56


def test_check_x0_names_the_joint_outside_its_range():
    jaco = arms.actuated("jaco")
    with pytest.raises(ValueError, match=r"x0: joint 'joint_2' starts at 0, outside its range \[0.8203, 5.463\]"):
        arms.check_x0(jaco, np.zeros(12))
    arms.check_x0(jaco, np.r_[[0.0, 2.0, 3.0, 3.1, -1.4, 0.15], np.zeros(6)])


def test_operating_points_conflict_inside_limits_and_clear_of_contact():
    jaco = arms.actuated("jaco")
    op = arms.operating_points(jaco)
    assert op == arms.operating_points(jaco)  # deterministic
    lo, hi = arms.joint_ranges(jaco)
    for p in op.points:
        p = np.array(p)
        assert np.all(p - arms.SUITE_AMPLITUDE > lo) and np.all(p + arms.SUITE_AMPLITUDE < hi)
        for s in np.linspace(-1, 1, 9):  # the suite's sinusoid around it stays clear
            assert arms.min_contact_distance(jaco, p + s * arms.SUITE_AMPLITUDE) > 0.01
    A, B = (np.array(t) for t in op.torques)
    assert A[1] * B[1] < 0 and min(abs(A[1]), abs(B[1])) > 2  # joint 2's gravity changes sign between the points
    assert np.abs(np.subtract(*op.points)).max() <= 1.5 and op.clearance > 0.02 and "Sobol" in op.how
    # on the paper arm: opposite gravity on both joints, and the largest difference of all candidates
    paper = load_model(ARM_XML)
    op = arms.operating_points(paper)
    A, B = (np.array(t) for t in op.torques)
    assert np.all(A * B < 0) and np.linalg.norm(A) >= np.linalg.norm(B)
    sim = arms.operating_points(paper, "similar")
    A2, B2 = (np.array(t) for t in sim.torques)
    assert np.linalg.norm(A2 - B2) < 0.2 * np.linalg.norm(A - B)


def test_operating_points_refuse_an_arm_with_no_room(tmp_path):
    xml = ARM_XML.read_text().replace('<joint name="shoulder"/>', '<joint name="shoulder" limited="true" range="0 0.1"/>')
    p = tmp_path / "tight.xml"
    p.write_text(xml)
    op = arms.operating_points(load_model(p))  # too narrow for the sinusoid: the middle of the range is used
    assert all(v[0] == pytest.approx(0.05) for v in op.points)
    with pytest.raises(ValueError, match="kind must be"):
        arms.operating_points(load_model(p), "other")


def test_min_contact_distance_sees_a_collision():
    jaco = arms.actuated("jaco")
    d = mujoco.MjData(jaco)
    q = np.array([0.0, 2.0, 3.0, 3.1, -1.4, 0.15])
    assert arms.min_contact_distance(jaco, q, d) > 0
    rng = np.random.default_rng(1)
    dists, cons = [], []
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 6)
        dists.append(arms.min_contact_distance(jaco, q, d))
        d.qpos[:] = q
        mujoco.mj_forward(jaco, d)
        cons.append(d.ncon)
    dists, cons = np.array(dists), np.array(cons)
    assert np.all(dists[cons > 0] <= 1e-3) and (cons > 0).any()  # MuJoCo's contacts where the distance says so


def test_holding_torque_is_a_picklable_many_pose_holding_torques():
    import pickle

    from lhl_mujoco.plants.model import resolve_model

    f = pickle.loads(pickle.dumps(arms.HoldingTorque(str(resolve_model("jaco")))))
    q = np.array([[0.0, 2.0, 3.0, 3.1, -1.4, 0.15], [0.3, 3.0, 2.0, 2.0, -2.0, 0.0]])
    jaco = arms.actuated("jaco")
    np.testing.assert_allclose(f(q), [arms.holding_torques(jaco, p) for p in q], atol=1e-12)
