"""D34: the actor trained toward the torque the measured transition asks for
(``actor.target = 'observed-drift'``), on a plant whose holding torque is known."""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.core import laws
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.errors import ConfigError

DT = 0.01
MINV = np.array([[2.0, -0.5], [-0.5, 4.0]])


class DoubleIntegrator:
    """x(k+1) = A_kin x + g u + c, A_kin = [[I, dt I], [0, I]], g = [0; dt M^-1], a constant 'gravity' c
    in g's range: its holding torque is known, -g^+ c."""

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

XD = np.array([0.3, -0.3, 0.0, 0.0])  # a pose at rest: x_d(k+1) = A_kin x_d(k)


def _holding(p):
    """The input that cancels the plant's constant drift c: g u = -c (c lies in g's range)."""
    return np.linalg.lstsq(p.g, -p.c, rcond=None)[0]


def test_the_drift_torque_is_the_holding_torque_whatever_the_error_and_the_input():
    p = DoubleIntegrator()
    rng = np.random.default_rng(0)
    for _ in range(5):
        e = rng.normal(scale=0.2, size=4)
        u = rng.normal(scale=20.0, size=2)
        x = XD + e
        e1 = p.step_from(x, u) - XD
        np.testing.assert_allclose(laws.drift_torque(p.g, e1 - p.A @ e, u), _holding(p), rtol=1e-9)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_actor_error_is_the_feedforward_against_the_holding_torque(backend):
    """u~ = u_hat(X_a) - u_hold exactly, for any e(k) and any applied input (probing noise included);
    the critic does not enter it (its weights are random)."""
    p = DoubleIntegrator()
    cfg = get_preset("lifelong-rbf").replace(**{"actor.alpha_u": 0.0, "actor.learn_window": (0, 10**6),
                                                       "actor.error_clip": float("inf"), "noise_std": 0.0})
    ctrl = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=0, backend=backend)
    rng = np.random.default_rng(3)
    ctrl.W_a = rng.normal(size=ctrl.W_a.shape)
    ctrl.w_c = rng.normal(size=ctrl.w_c.shape)
    for _ in range(4):
        e = rng.normal(scale=0.1, size=4)
        x = XD + e
        u = rng.normal(scale=10.0, size=2)
        d = ctrl.learn(x, XD, u, p.step_from(x, u), XD)
        np.testing.assert_allclose(d["u_tilde"], ctrl.feedforward(np.concatenate([e, XD])) - _holding(p), rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("preset, converges", [("lifelong-rbf", True), ("lifelong-rbf-d33", False)])
def test_the_learned_feedforward_settles_on_the_holding_torque(preset, converges):
    """In closed loop with probing noise, 3000 steps: with the drift target (D34) u_hat at x_d ends
    within 1 % of the holding torque (it is exact to 1e-2 N m) and the last quarter's steps are not
    clipped; D33's target, refitted by a critic from these samples, ends 1-16 % off on a joint
    (seeds 1-2: (14.35, -2.71) and (14.19, -3.34) against (14.19, -3.23))."""
    p = DoubleIntegrator()
    cfg = get_preset(preset).replace(**{"actor.learn_window": (500, 3000), "actor.average_last": 0.0, "noise_steps": 3000})
    ctrl = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=1, backend="numba")
    x = XD.copy()
    ut = []
    for _ in range(3000):
        u = ctrl.act(x, XD)
        x1 = p.step_from(x, u)
        ut.append(ctrl.learn(x, XD, u, x1, XD)["u_tilde"])
        x = x1
    ff = ctrl.feedforward(np.concatenate([np.zeros(4), XD]))
    h = _holding(p)
    clipped = np.mean(np.linalg.norm(np.array(ut[-625:]), axis=1) >= cfg.actor.error_clip * (1 - 1e-9))
    err = np.max(np.abs(ff - h) / np.abs(h))
    if converges:
        assert err < 0.01 and clipped < 0.1
    else:
        assert err > 0.01 or clipped > 0.1


def test_the_drift_target_needs_the_residual_policy():
    with pytest.raises(ConfigError, match=r"ActorConfig\.target='observed-drift' needs policy='residual'"):
        get_preset("lifelong-rbf").replace(**{"actor.target": "observed-drift", "critic.ee_block": "learned",
                                               "policy": "replace"})


def _flat(cfg, prefix=""):
    out = {}
    for k, v in cfg.to_dict().items() if not isinstance(cfg, dict) else cfg.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@pytest.mark.parametrize("base, row, changed", [
    ("lifelong-rbf", "lifelong-rbf-d33", {"actor.target", "actor.average_last"}),
    ("lifelong-rbf", "lifelong-rbf-drift-no-average", {"actor.average_last"}),
    ("lifelong-rbf", "lifelong-rbf-d33-average", {"actor.target"}),
    ("stable", "stable-drift", {"critic.ee_block"}),
    # D40: the default is the critic-driven learner with D33's pinned block and D34's target and average
    ("stable-critic", "stable", {"critic.ee_block", "actor.target", "actor.average_last"}),
    ("stable-critic", "stable-d33", {"critic.ee_block", "actor.target"}),
])
def test_each_comparison_row_differs_only_in_the_feature_under_study(base, row, changed):
    a, b = _flat(get_preset(base)), _flat(get_preset(row))
    assert {k for k in a if a[k] != b[k] and k != "name"} == changed
