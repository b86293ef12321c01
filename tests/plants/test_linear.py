"""The sampled-loop check of u0 (lhl_mujoco.plants.linear): MuJoCo's linearisation matches the
analytic arm's, and the check flags gains that are unstable on the three-link arm."""
import mujoco
import numpy as np
import pytest

from lhl_mujoco.plants import dynamics as D
from lhl_mujoco.plants.linear import check_pd, holding_control, pd_closed_loop, sample_linearization, u0_warning
from lhl_mujoco.plants.model import ARM_XML, MODELS_DIR, load_model
from lhl_mujoco.runs.schedule import paper_schedule

THREE = MODELS_DIR / "three_link_arm.xml"
POSES = [np.zeros(2), np.array([0.3, 1.0]), np.array([-1.0, 0.5])]


@pytest.mark.parametrize("q", POSES)
@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_mujoco_linearisation_matches_the_analytic_arm(q, integrator):
    model = load_model(ARM_XML)
    if integrator == "euler":  # mjd_transitionFD; RK4 takes centred differences over mj_step
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_allclose(holding_control(model, q), D.gravity_torque(q), atol=1e-12)
    A, B = sample_linearization(model, q)
    Aa, Ba = D.linearize(np.r_[q, 0.0, 0.0], D.gravity_torque(q), integrator=integrator)
    np.testing.assert_allclose(A, Aa, atol=1e-6)
    np.testing.assert_allclose(B, Ba, atol=1e-6)
    ev = np.sort_complex(np.linalg.eigvals(pd_closed_loop(A, B, 100.0, 20.0)))
    ev_a = np.sort_complex(np.linalg.eigvals(pd_closed_loop(Aa, Ba, 100.0, 20.0)))
    np.testing.assert_allclose(ev, ev_a, atol=1e-6)
    assert np.abs(ev).max() < 1.0  # the paper's gains are stable on the paper's arm


def test_substeps_are_chained_as_the_plant_runs_them():
    model = load_model(ARM_XML)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.opt.timestep = 0.005  # two mj_step calls per 10 ms sample
    q = np.array([0.3, 1.0])
    A, B = sample_linearization(model, q, method="transitionFD")
    A2, B2 = sample_linearization(model, q, method="step")
    np.testing.assert_allclose(A, A2, atol=1e-7)
    np.testing.assert_allclose(B, B2, atol=1e-9)
    A1, B1 = sample_linearization(model, q, dt=0.005, method="transitionFD")  # one substep
    assert not np.allclose(A, A1)  # a 5 ms sample is not a 10 ms one


def test_paper_gains_pass_on_the_paper_arm_over_its_reference():
    xd = paper_schedule().xd_array()
    res = check_pd(load_model(ARM_XML), 100.0, 20.0, xd[::500, :2])
    assert res.stable and res.rho < 1.0 and res.hint == ""
    assert u0_warning(ARM_XML, 100.0, 20.0, xd, (0.0, 1.0, 1.0, 0.0)) is None


def test_paper_gains_are_flagged_on_the_three_link_arm():
    res = check_pd(load_model(THREE), 100.0, 20.0, np.zeros((1, 3)))
    assert not res.stable and res.rho > 3.0
    assert res.joint == 2  # the light outer link
    assert res.hint.startswith("try kd <= ")
    kd_max = float(res.hint.split("<=")[1])
    assert 0.0 < kd_max < 20.0
    assert check_pd(load_model(THREE), 100.0, 0.95 * kd_max, np.zeros((1, 3))).stable
    line = u0_warning(THREE, 100.0, 20.0, None, np.zeros(6))
    assert line.startswith("warning: u0 (kp=100, kd=20) makes the sampled loop unstable at the linearisation of three_link_arm.xml")
    assert "on joint 3 (j3)" in line and "\n" not in line


def test_the_three_link_scenario_gains_pass():
    assert check_pd(load_model(THREE), 30.0, 6.0, [[0, 0, 0], [0, 1, 0], [1, -1, 1]]).stable
