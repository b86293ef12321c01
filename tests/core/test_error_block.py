"""D33: the critic's e-e block pinned to u0's value (``critic.ee_block = 'u0'``) and the actor's
target at zero error (``actor.target = 'greedy-at-zero-error'``), on cases whose answer is known."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from lhl_mujoco.core import laws
from lhl_mujoco.core.checks import pd_gain
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.errors import ConfigError, ControllerDiverged

DT = 0.01
MINV = np.array([[2.0, -0.5], [-0.5, 4.0]])


class DoubleIntegrator:
    """x(k+1) = A_kin x + g u + c with A_kin = [[I, dt I], [0, I]], g = [0; dt M^-1] and a constant
    'gravity' c: the plant whose error dynamics under u0 the pinned block describes exactly."""

    n, m, dt = 4, 2, DT

    def __init__(self):
        self.A = np.eye(4)
        self.A[:2, 2:] = DT * np.eye(2)
        self.g = np.vstack([np.zeros((2, 2)), DT * MINV])
        self.c = np.array([0.0, 0.0, -0.3, 0.2])

    def input_matrix(self, x):
        return self.g.copy()

    def step_from(self, x, u):
        return self.A @ x + self.g @ u + self.c


def _scipy_block(cfg, g, dt=DT):
    K0 = pd_gain(cfg.kp, cfg.kd, 4, 2)
    A = np.eye(4)
    A[:2, 2:] = dt * np.eye(2)
    S = np.diag(cfg.Q) + K0.T @ np.diag(cfg.R) @ K0
    return scipy.linalg.solve_discrete_lyapunov(np.sqrt(cfg.gamma) * (A - g @ K0).T, S)


def test_the_lyapunov_kernel_is_scipys_answer():
    rng = np.random.default_rng(0)
    for _ in range(5):
        A = rng.normal(size=(4, 4))
        A *= 0.97 / max(abs(np.linalg.eigvals(A)))
        S = rng.normal(size=(4, 4))
        S = S @ S.T + np.eye(4)
        P, T, U = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
        assert laws.discrete_lyapunov_into(A.copy(), S, P, T, U)
        np.testing.assert_allclose(P, scipy.linalg.solve_discrete_lyapunov(A.T, S), rtol=1e-10)
    # an unstable loop has no value: the kernel says so instead of returning a sum
    assert not laws.discrete_lyapunov_into(1.01 * np.eye(4), np.eye(4), P, T, U)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_pinned_block_is_u0s_value_on_the_double_integrator(backend):
    """After any learning step the critic's e-e block equals dlyap(sqrt(gamma)(A_kin - g K0)', Q + K0'RK0)
    (scipy), whatever the data; the free features are learned around it."""
    p = DoubleIntegrator()
    cfg = get_preset("lifelong-rbf").replace(**{"critic.ee_block": "u0", "critic.learn_only_with_noise": False})
    ctrl = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=1, backend=backend)
    rng = np.random.default_rng(2)
    x, xd = rng.normal(scale=0.1, size=4), np.array([0.3, -0.3, 0.0, 0.0])
    for _ in range(30):
        u = ctrl.act(x, xd)
        x1 = p.step_from(x, u)
        ctrl.learn(x, xd, u, x1, xd)
        x = x1
    P = ctrl.cfeat.to_matrix(ctrl.w_c)
    ref = _scipy_block(cfg, p.g)
    np.testing.assert_allclose(P[:4, :4], ref, rtol=1e-9)
    # the block is what sets the critic's greedy gain: it is a negative feedback on each position error
    # (at an e-independent x_d the implicit greedy u* is affine in e with this slope)
    G = np.vstack([p.g, np.zeros((4, 2))])
    Kc = -np.linalg.solve(np.diag(cfg.R) + cfg.gamma * G.T @ P[:8, :8] @ G, cfg.gamma * G.T @ P[:8, :4]) @ p.A
    assert np.all(np.diag(Kc[:, :2]) < 0)


def test_the_learned_block_is_not_pinned():
    """The paper's critic ('learned') fits the same block freely: it ends elsewhere than u0's value."""
    p = DoubleIntegrator()
    cfg = get_preset("lifelong-rbf").replace(**{"critic.ee_block": "learned", "critic.learn_only_with_noise": False})
    ctrl = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=1, backend="numpy")
    x, xd = np.full(4, 0.05), np.array([0.3, -0.3, 0.0, 0.0])
    for _ in range(30):
        u = ctrl.act(x, xd)
        x1 = p.step_from(x, u)
        ctrl.learn(x, xd, u, x1, xd)
        x = x1
    P = ctrl.cfeat.to_matrix(ctrl.w_c)[:4, :4]
    assert np.max(np.abs(P - _scipy_block(cfg, p.g))) > 1e-3 * np.max(np.abs(P))


def _fixed_critic(target, backend="numpy"):
    """A controller whose critic does not learn (no noise, learn_only_with_noise) with random quadratic
    weights convex in u, an actor of x_d alone (RBFs) inside its window, alpha_u 0 (u~ is read, W_a kept)."""
    p = DoubleIntegrator()
    cfg = get_preset("lifelong-rbf").replace(**{"actor.target": target, "noise_std": 0.0, "actor.alpha_u": 0.0,
                                                 "actor.learn_window": (0, 10**6), "actor.error_clip": float("inf")})
    ctrl = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=0, backend=backend)
    rng = np.random.default_rng(5)
    M = rng.normal(size=(9, 9))
    w = ctrl.cfeat.from_matrix(M @ M.T + 9 * np.eye(9))
    w[ctrl.cfeat.n_quad:] = rng.normal(size=ctrl.cfeat.dim - ctrl.cfeat.n_quad)
    ctrl.w_c = w
    ctrl.W_a = rng.normal(size=ctrl.W_a.shape)
    return p, ctrl


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_target_at_zero_error_does_not_depend_on_the_error(backend):
    """For a quadratic critic the greedy control of the transition at zero error is the same whatever
    e(k) and the applied u are, so u~ = u_hat(x_d) - u*_0 is too; the paper's target moves with e."""
    xd, xd1 = np.array([0.3, -0.3, 0.1, 0.0]), np.array([0.301, -0.3, 0.1, 0.0])
    out = {}
    for target in ("greedy-at-zero-error", "greedy"):
        p, ctrl = _fixed_critic(target, backend)
        uts = []
        for e in (np.zeros(4), np.array([0.05, -0.02, 0.3, 0.1]), np.array([-0.2, 0.1, -0.5, 0.4])):
            x = xd + e
            u = np.array([3.0, -1.0]) + 50 * e[:2]
            d = ctrl.learn(x, xd, u, p.step_from(x, u), xd1)
            uts.append(d["u_tilde"])
        out[target] = np.array(uts)
    z = out["greedy-at-zero-error"]
    np.testing.assert_allclose(z - z[0], 0.0, atol=1e-9 * np.max(np.abs(z)))
    assert np.max(np.abs(out["greedy"] - out["greedy"][0])) > 1e-2


def test_the_target_at_zero_error_is_the_greedy_target_where_the_error_is_zero():
    """At e(k) = 0 the two targets agree (u0(0) = 0 and the shift A_kin e vanishes)."""
    xd, xd1 = np.array([0.3, -0.3, 0.1, 0.0]), np.array([0.301, -0.3, 0.1, 0.0])
    uts = []
    for target in ("greedy-at-zero-error", "greedy"):
        p, ctrl = _fixed_critic(target)
        u = np.array([3.0, -1.0])
        uts.append(ctrl.learn(xd, xd, u, p.step_from(xd, u), xd1)["u_tilde"])
    np.testing.assert_allclose(uts[0], uts[1], rtol=1e-12, atol=1e-12)


def test_an_unstable_u0_loop_is_a_named_error():
    """kp so large that the sampled loop of u0 is unstable: no value to pin, a one-line error."""
    p = DoubleIntegrator()
    cfg = get_preset("lifelong-rbf").replace(**{"critic.ee_block": "u0", "kp": 1e5, "critic.learn_only_with_noise": False})
    ctrl = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=0, backend="numpy")
    x, xd = np.full(4, 0.01), np.zeros(4)
    u = ctrl.act(x, xd)
    with pytest.raises(ControllerDiverged, match="ee_block 'u0'"):
        ctrl.learn(x, xd, u, p.step_from(x, u), xd)


@pytest.mark.parametrize("changes, needle", [
    ({"critic.ee_block": "u0", "critic.law": "gradient", "critic.kind": "quadratic"}, "CriticConfig.ee_block='u0' needs law='lspe'"),
    ({"critic.ee_block": "u0", "policy": "replace"}, "CriticConfig.ee_block='u0' needs policy='residual'"),
    ({"critic.ee_block": "learned", "actor.target": "greedy-at-zero-error", "policy": "replace"},
     "ActorConfig.target='greedy-at-zero-error' needs policy='residual'"),
    ({"actor.target": "zero"}, "ActorConfig.target"),
    ({"critic.ee_block": "model"}, "CriticConfig.ee_block"),
])
def test_the_options_rules_name_the_field(changes, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(".", r"\.")):
        get_preset("lifelong-rbf").replace(**changes)
