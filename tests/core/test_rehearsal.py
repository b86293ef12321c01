"""Actor rehearsal (core/rehearsal.py) and the wrapper that runs it and the switch detectors (core/continual.py)."""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.core.continual import ContinualController, unwrap, wrap
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.rehearsal import ActorRehearsal
from lhl_mujoco.runs.suites import BlendedSinusoid

G = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


def _controller(**changes):
    cfg = get_preset("lifelong-cl-hybrid-only").replace(**{"actor.learn_window": (0, 10**6), "noise_steps": 10**6, **changes})
    return LHLController(cfg, n=4, m=2, input_matrix=lambda x: 0.01 * G, seed=3)


def _drive(ctrl, ref, steps, k0=0, rng=None):
    """Feed ``steps`` transitions along ``ref`` (the arm a little off the reference), as a rollout would."""
    rng = rng or np.random.default_rng(0)
    for k in range(k0, k0 + steps):
        xd, xn = ref(k * 0.01), ref((k + 1) * 0.01)
        x = xd + 0.05 * rng.standard_normal(4)
        u = ctrl.act(x, xd, xn)
        ctrl.learn(x, xd, u, xn + 0.05 * rng.standard_normal(4), xn)


def test_memory_is_a_bounded_reservoir_with_targets_of_the_task_left():
    r = ActorRehearsal(per_step=2, memory=10, tasks=2, seed=0)
    for i in range(100):
        r.observe(np.full(3, float(i)))
    assert len(r.current) == 10 and len({float(x[0]) for x in r.current}) == 10
    assert max(float(x[0]) for x in r.current) > 20  # not just the first ten: a uniform sample of all 100
    r.on_switch(lambda x: np.array([x[0], -x[0]]))
    assert r.size == 10 and r.current == []
    np.testing.assert_allclose(r.T[:, 0], r.X[:, 0])
    for t in range(2):
        for i in range(5):
            r.observe(np.full(3, 1000.0 * (t + 1) + i))
        r.on_switch(lambda x: np.zeros(2))
    assert len(r.parts) == 2 and r.size == 10  # only the last two tasks are kept
    assert r.X[:, 0].min() >= 1000.0


def test_replayed_steps_pull_the_output_toward_the_targets():
    r = ActorRehearsal(per_step=1, memory=50, tasks=1, seed=0)
    phi = lambda x: x  # noqa: E731 -- the features are the state itself
    X = np.eye(3)
    for x in X:
        r.observe(x)
    r.on_switch(lambda x: x @ np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]))
    W = np.zeros((3, 2))
    for _ in range(400):
        W = r.step(W, phi, alpha_u=0.2, clip=np.inf, clip_mode="norm")
    np.testing.assert_allclose(W, [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], atol=1e-3)
    assert ActorRehearsal(1, 5, 1).step(W, phi, 0.2, np.inf, "norm") is W  # an empty memory leaves W alone


def test_wrap_only_when_the_config_asks():
    plain = _controller()
    assert wrap(plain) is plain and unwrap(plain) is plain
    w = wrap(_controller(**{"actor.rehearsal": 1}))
    assert isinstance(w, ContinualController) and isinstance(unwrap(w), LHLController)
    assert w.config is unwrap(w).config and w.n == 4  # everything else is the inner controller's
    assert isinstance(wrap(_controller(switch_detect="td")), ContinualController)


def test_rehearsal_keeps_the_task_left_and_the_given_switch_is_acted_on():
    A = BlendedSinusoid(point=(1.1, 0.4), start=(1.1, 0.4), blend=0.0, frequency=1.0)
    B = BlendedSinusoid(point=(-0.3, 0.3), start=(-0.3, 0.3), blend=0.0, frequency=1.0)
    out = {}
    for n in (0, 4):
        c = wrap(_controller(**{"actor.rehearsal": n})) if n else _controller()
        _drive(c, A, 100)
        c.W_a[...] = 0.0  # a known task-1 answer: a constant 5 N m feed-forward at A
        c.W_a[:, 0] = 5.0 / unwrap(c).afeat(np.r_[np.zeros(4), A(0.0)]).sum()
        fa = unwrap(c).feedforward(np.r_[np.zeros(4), A(0.0)])
        c.task_switch()
        assert unwrap(c).task == 1
        _drive(c, B, 250, 100)
        out[n] = (fa, unwrap(c).feedforward(np.r_[np.zeros(4), A(0.0)]))
    drift = {n: float(np.linalg.norm(b - a)) for n, (a, b) in out.items()}
    # without rehearsal training at B moves the answer at A (by ~0.5 N m of 5 with D34's target, > 1 with
    # D33's); rehearsal keeps it to less than half that
    assert drift[0] > 0.25 and drift[4] < 0.5 * drift[0], drift


def test_a_detected_switch_replaces_the_given_one():
    A = BlendedSinusoid(point=(1.1, 0.4), start=(1.1, 0.4), blend=0.0, frequency=1.0)
    B = BlendedSinusoid(point=(-0.3, 0.3), start=(1.1, 0.4), blend=2.0, frequency=1.0)
    c = wrap(_controller(switch_detect="reference", switch_holdoff=100))
    _drive(c, A, 400)
    c.task_switch()  # the schedule's switch is only recorded
    assert unwrap(c).task == 0 and c.given == [400]
    _drive(c, lambda t: B(t - 4.0), 200, 400)
    assert unwrap(c).task == 1 and c.detected == [401]
    log = c.switch_log()
    assert log["mode"] == "reference" and log["given"] == [400] and log["detected"] == [401]


@pytest.mark.parametrize("bad", [{"actor.rehearsal": -1}, {"actor.rehearsal_memory": 0}, {"actor.rehearsal_tasks": 0}])
def test_rehearsal_fields_are_checked(bad):
    with pytest.raises(ValueError, match="rehearsal"):
        get_preset("lifelong-cl").replace(**bad)
