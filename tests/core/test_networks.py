import numpy as np
import pytest

from lhl_mujoco.core.networks import MLPFeatures, QuadraticFeatures


def fd_jacobian(f, X, h=1e-6):
    return np.stack([(f(X + h * e) - f(X - h * e)) / (2 * h) for e in np.eye(len(X))], axis=1)


@pytest.mark.parametrize("widths,acts,bias", [((11, 11), "sigmoid", False), ((36,), "tanh", False), ((5, 7, 3), ("tanh", "sigmoid", "square"), True), ((4,), "linear", True)])
def test_mlp_input_jacobian_matches_finite_differences(widths, acts, bias):
    rng = np.random.default_rng(1)
    f = MLPFeatures(8, widths, acts, rng, (-1, 1), bias)
    for _ in range(5):
        X = rng.normal(size=8)
        assert np.allclose(f.jacobian(X), fd_jacobian(f, X), atol=1e-7)


def test_mlp_weight_gradients_match_finite_differences():
    rng = np.random.default_rng(2)
    f = MLPFeatures(3, (4, 5), ("tanh", "sigmoid"), rng, (-1, 1))
    X, w = rng.normal(size=3), rng.normal(size=5)
    grads = f.weight_gradients(X, w)
    h = 1e-6
    for V, G in zip(f.weights, grads):
        num = np.zeros_like(V)
        for idx in np.ndindex(V.shape):
            V[idx] += h
            p = w @ f(X)
            V[idx] -= 2 * h
            mm = w @ f(X)
            V[idx] += h
            num[idx] = (p - mm) / (2 * h)
        assert np.allclose(G, num, atol=1e-8)


def test_mlp_batch_equals_single():
    rng = np.random.default_rng(3)
    f = MLPFeatures(8, (11, 11), "sigmoid", rng, (0, 1))
    Xs = rng.normal(size=(6, 8))
    assert np.allclose(f(Xs), np.stack([f(x) for x in Xs]))


def test_quadratic_features_hold_any_quadratic_form():
    rng = np.random.default_rng(4)
    q = QuadraticFeatures(8)
    assert q.dim == 45
    P = rng.normal(size=(9, 9))
    P = P + P.T
    w = q.from_matrix(P)
    assert np.allclose(q.to_matrix(w), P)
    X = rng.normal(size=8)
    z = np.r_[X, 1.0]
    assert w @ q(X) == pytest.approx(z @ P @ z)
    assert np.allclose(q.jacobian(X), fd_jacobian(q, X), atol=1e-7)
    assert np.allclose(q.jacobian(X).T @ w, 2 * (P @ z)[:8])


def test_bad_network_input_is_named():
    rng = np.random.default_rng(0)
    f = MLPFeatures(8, (3,), "sigmoid", rng)
    with pytest.raises(ValueError, match="network input must have 8"):
        f(np.zeros(5))
    with pytest.raises(ValueError, match="unknown activation"):
        MLPFeatures(8, (3,), "relu6", rng)
    with pytest.raises(ValueError, match="one activation per hidden layer"):
        MLPFeatures(8, (3, 3), ("tanh",), rng)
