"""Each update law on a small case that can be checked by hand."""
import numpy as np
import pytest

from lhl_mujoco.core import laws


def test_utility_eq7():
    assert laws.utility(np.array([1.0, 2.0]), np.array([1.0]), np.eye(2), np.array([[2.0]])) == pytest.approx(7.0)


def test_td_error_eq14():
    E, dphi = laws.td_error(1.0, np.array([1.0, 2.0]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), 0.5)
    assert np.allclose(dphi, [-1.0, 0.5])
    assert E == pytest.approx(1.0 + (-1.0 + 1.0))
    # vectorised over a replay stack (20)
    Ej, _ = laws.td_error(np.array([1.0, 0.0]), np.array([1.0, 2.0]), np.eye(2), np.eye(2)[::-1], 0.5)
    assert np.allclose(Ej, [1.0 + (-1 + 1.0), 0.0 + (0.5 - 2.0)])


def test_critic_output_step_eq21_with_replay_and_ewc():
    w = np.array([1.0, 2.0])
    dphi = np.array([-1.0, 0.5])
    out = laws.critic_output_step(w, dphi, 1.0, 0.1)
    assert np.allclose(out, w - 0.1 * dphi / 2.25)
    dj = np.array([[1.0, 0.0], [0.0, 2.0]])
    Ej = np.array([2.0, -1.0])
    out = laws.critic_output_step(w, dphi, 1.0, 0.1, dj, Ej, ewc_grad=np.array([0.3, 0.0]))
    expect = w - 0.1 * (dphi / 2.25 + np.array([2.0 / 2, 0.0]) + np.array([0.0, -2.0 / 5]) + np.array([0.3, 0.0]))
    assert np.allclose(out, expect)


def test_hidden_law_literal_scales_along_phi_by_one_minus_norm():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(3, 2))
    h = np.array([1.0, 1.0, 0.5])  # |h|^2 = 2.25 > 2: the literal law diverges
    out = laws.hidden_step(V, h, 0.0, np.zeros(2), 1.0, form="literal", sign=-1.0)
    assert np.allclose(out.T @ h, (1 - h @ h) * (V.T @ h))
    out = laws.hidden_step(V, h, 0.0, np.zeros(2), 1.0, form="normalized", sign=-1.0)
    assert np.allclose(out.T @ h, (V.T @ h) / (1 + h @ h))
    # the actor's printed '+' sign multiplies by (1 + |h|^2): always grows
    out = laws.hidden_step(V, h, np.zeros(2), np.zeros((2, 2)), 1.0, form="literal", sign=+1.0)
    assert np.allclose(out.T @ h, (1 + h @ h) * (V.T @ h))


def test_hidden_law_error_term_and_matrix_B():
    V = np.zeros((2, 3))
    h = np.array([1.0, 0.0])
    out = laws.hidden_step(V, h, 2.0, np.full(3, 0.01), 1.0, form="literal", sign=-1.0)
    assert np.allclose(out, -np.outer(h, np.full(3, 0.02)))
    B = np.full((3, 2), 0.01)  # B2 (width x m) times k_v u~ (D6)
    out = laws.hidden_step(V, h, np.array([1.0, 1.0]), B, 2.0, form="literal", sign=+1.0)
    assert np.allclose(out, np.outer(h, np.full(3, 0.04)))


def test_greedy_control_eq10():
    G = np.array([[1.0], [2.0]])
    grad = np.array([0.5, 1.0])
    u = laws.greedy_control(G, grad, np.array([[1 / 0.01]]), 0.5)
    assert np.allclose(u, -0.25 * 100 * 2.5)


def test_implicit_greedy_is_the_exact_minimiser():
    rng = np.random.default_rng(5)
    d, m = 4, 2
    A = rng.normal(size=(d + 1, d + 1))
    P = A @ A.T + np.eye(d + 1)
    G = rng.normal(size=(d, m))
    R = np.diag([0.3, 0.7])
    X_meas = rng.normal(size=d)
    u_app = rng.normal(size=m)
    u, ok = laws.greedy_control_implicit_quadratic(P, X_meas, G, u_app, R, 0.9)
    assert ok

    def H(v):
        z = np.r_[X_meas + G @ (v - u_app), 1.0]
        return v @ R @ v + 0.9 * z @ P @ z

    for _ in range(20):
        dv = 1e-3 * rng.normal(size=m)
        assert H(u) <= H(u + dv) + 1e-12


def test_implicit_greedy_falls_back_when_not_convex():
    P = -np.eye(3)
    u, ok = laws.greedy_control_implicit_quadratic(P, np.zeros(2), np.eye(2), np.zeros(2), 1e-3 * np.eye(2), 0.9)
    assert not ok and np.all(np.isfinite(u))


def test_actor_error_and_output_step_eq25_29():
    ut = laws.actor_error([1.0, -5.0], [0.0, 0.0], clip=3.0)
    assert np.allclose(ut, [1.0, -3.0])
    W = np.zeros((2, 2))
    phi = np.array([1.0, 1.0])
    out = laws.actor_output_step(W, phi, np.array([3.0, 0.0]), 0.3)
    assert np.allclose(out, -0.3 * np.outer(phi, [3.0, 0.0]) / 3.0)


def test_actor_error_norm_clip_keeps_direction_elementwise_does_not():
    """D16: the norm clip scales u~ of (25) to |u~| = clip along its own direction; the elementwise
    clip saturates each component and so turns u~ toward the diagonal."""
    u_hat, u_star = np.array([2.0, 0.5]), np.array([-10.0, -1.0])
    raw = u_hat - u_star  # (12, 1.5)
    n = laws.actor_error(u_hat, u_star, clip=3.0, mode="norm")
    assert np.isclose(np.linalg.norm(n), 3.0)
    assert np.allclose(n / np.linalg.norm(n), raw / np.linalg.norm(raw))
    e = laws.actor_error(u_hat, u_star, clip=3.0, mode="elementwise")
    assert np.allclose(e, [3.0, 1.5])
    assert not np.allclose(e / np.linalg.norm(e), raw / np.linalg.norm(raw), atol=1e-3)
    # inside the ball, or without a clip, both leave u~ alone
    small = np.array([1.0, -2.0])
    for mode in ("norm", "elementwise"):
        assert np.allclose(laws.actor_error(small, 0 * small, clip=3.0, mode=mode), small)
        assert np.allclose(laws.actor_error(u_hat, u_star, clip=None, mode=mode), raw)
    with pytest.raises(ValueError, match="clip mode"):
        laws.actor_error(u_hat, u_star, clip=3.0, mode="max")


def test_actor_error_clip_mode_is_validated_in_the_config():
    from lhl_mujoco.core.config import ActorConfig

    with pytest.raises(ValueError, match="error_clip_mode"):
        ActorConfig(error_clip_mode="max")
    assert ActorConfig(error_clip_mode="norm").error_clip_mode == "norm"


def test_lspe_converges_to_the_lstd_fixed_point():
    rng = np.random.default_rng(6)
    p = 5
    Phi = rng.normal(size=(200, p))
    Phi1 = rng.normal(size=(200, p)) * 0.3
    L = rng.normal(size=200) ** 2
    gamma = 0.9
    dphi = gamma * Phi1 - Phi
    S_ff, S_fd, S_fL = Phi.T @ Phi, Phi.T @ dphi, Phi.T @ L
    chol = np.linalg.cholesky(S_ff).T  # the upper factor R, R^T R = S_ff
    w = np.zeros(p)
    for _ in range(200):
        w, _ = laws.lspe_step(w, chol, S_fL, S_fd, 1.0)
    assert np.allclose(w, -np.linalg.solve(S_fd, S_fL), atol=1e-8)


def test_ewc_gradients():
    F = np.array([[2.0, 0.0], [0.0, 1.0]])
    assert np.allclose(laws.ewc_grad_vector(F, np.array([1.0, 1.0]), np.zeros(2), 0.5), [1.0, 0.5])
    assert np.allclose(laws.ewc_grad_diagonal(np.full((2, 2), 2.0), np.ones((2, 2)), np.zeros((2, 2)), 0.5), np.ones((2, 2)))
