"""The analytic arm (38)-(40) and the MJCF model agree; analytic sanity checks."""
import mujoco
import numpy as np
import pytest

from lhl_mujoco import ARM_XML
from lhl_mujoco.plants import dynamics as D


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-5, 5, (n, 2))], axis=1)


def energy(x):
    """Kinetic + potential energy of the point-mass arm (masses 1 kg at the link tips)."""
    q1, q2 = x[..., 0], x[..., 1]
    qd = x[..., 2:]
    T = 0.5 * np.einsum("...i,...ij,...j->...", qd, D.mass_matrix(x[..., :2]), qd)
    V = D.GRAVITY * (2 * np.sin(q1) + np.sin(q1 + q2))
    return T + V


def test_mjcf_mass_matrix_and_bias_equal_analytic_over_1000_states():
    model = mujoco.MjModel.from_xml_path(str(ARM_XML))
    data = mujoco.MjData(model)
    X = random_states(1000)
    M = np.zeros((2, 2))
    dM = dN = 0.0
    for x, M_ref, N_ref in zip(X, D.mass_matrix(X[:, :2]), D.bias_forces(X)):
        data.qpos[:], data.qvel[:] = x[:2], x[2:]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, M)
        dM = max(dM, np.abs(M - M_ref).max())
        dN = max(dN, np.abs(data.qfrc_bias - N_ref).max())
    assert dM <= 1e-9 and dN <= 1e-9, (dM, dN)


def test_mass_matrix_symmetric_positive_definite_and_inverse():
    X = random_states(500, seed=1)
    M = D.mass_matrix(X[:, :2])
    assert np.array_equal(M, np.swapaxes(M, -1, -2))
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert np.allclose(D.mass_matrix_inverse(X[:, :2]) @ M, np.eye(2), atol=1e-12)


def _energy_drift(dt, seconds=1.0):
    x = np.array([0.0, 1.0, 1.0, 0.0])
    E0 = energy(x)
    drift = 0.0
    for _ in range(round(seconds / dt)):
        x = D.step_rk4(x, np.zeros(2), dt)
        drift = max(drift, abs(energy(x) - E0))
    return drift, E0


def test_energy_conserved_with_zero_torque_under_rk4():
    drift, E0 = _energy_drift(0.01)  # 1 s at the paper's 10 ms: ~4e-4 J of ~10 J
    assert drift < 1e-4 * abs(E0), drift
    drift_half, _ = _energy_drift(0.005)  # the drift is RK4 truncation error: fourth order
    assert drift / drift_half > 10, (drift, drift_half)


def test_gravity_torque_holds_the_arm_still():
    for q in random_states(20, seed=2)[:, :2]:
        x0 = np.concatenate([q, np.zeros(2)])
        x = x0.copy()
        for _ in range(100):
            x = D.step_rk4(x, D.gravity_torque(q))
        assert np.abs(x - x0).max() < 1e-12


def test_batch_equals_single():
    X = random_states(7, seed=3)
    U = np.random.default_rng(3).normal(size=(7, 2))
    batch = D.step_rk4(X, U)
    assert np.array_equal(batch, np.stack([D.step_rk4(x, u) for x, u in zip(X, U)]))


def test_euler_input_matrix_is_exact_for_euler_and_close_for_rk4():
    x = np.array([0.3, -0.7, 1.2, -0.4])
    g = D.input_matrix(x)
    assert g.shape == (4, 2)
    u = np.array([2.0, -1.0])
    assert np.allclose(D.step_euler(x, u) - D.step_euler(x, np.zeros(2)), g @ u, atol=1e-13)
    assert np.abs(D.input_matrix(x, method="rk4") - g).max() < 0.01 * np.abs(g).max()  # O(dt) relative


@pytest.mark.parametrize("bad, match", [
    (np.zeros(3), "last dimension 4"),
    (np.array([0, np.nan, 0, 0]), "NaN"),
])
def test_dynamics_rejects_bad_state(bad, match):
    with pytest.raises(ValueError, match=match):
        D.step_rk4(bad, np.zeros(2))
