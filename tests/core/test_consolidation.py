import numpy as np
import pytest

from lhl_mujoco.core.consolidation import OnlineEWC
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.plants.plant import AnalyticPlant
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task, paper_reference


def test_fisher_anchor_and_penalty():
    ewc = OnlineEWC([(2,), (2, 2)], [True, False], [1.0, 2.0])
    assert not ewc.active and ewc.grad(0, np.ones(2)) is None
    ewc.observe([np.array([1.0, 0.0]), np.ones((2, 2))])
    ewc.observe([np.array([0.0, 1.0]), 3 * np.ones((2, 2))])
    ewc.consolidate([np.zeros(2), np.zeros((2, 2))])
    assert np.allclose(ewc.fisher[0], 0.5 * np.eye(2))  # E[J J^T]
    assert np.allclose(ewc.fisher[1], 5.0)  # E[J^2] elementwise: (1 + 9) / 2
    assert np.allclose(ewc.grad(0, np.array([2.0, 0.0])), [1.0, 0.0])
    assert np.allclose(ewc.grad(1, np.ones((2, 2))), 10.0)
    assert ewc.penalty([np.array([2.0, 0.0]), np.zeros((2, 2))]) == pytest.approx(0.5 * 1.0 * 2.0)


def test_online_ewc_accumulates_over_tasks():
    ewc = OnlineEWC([(1,)], True, 1.0, decay=0.5)
    for v in (2.0, 4.0):
        ewc.observe([np.array([v])])
        ewc.consolidate([np.array([v])])
    assert ewc.fisher[0][0, 0] == pytest.approx(0.5 * 4.0 + 16.0)
    assert ewc.anchors[0][0] == 4.0 and ewc.tasks_consolidated == 2


def test_bad_lambda_is_rejected():
    with pytest.raises(ValueError, match="lambda"):
        OnlineEWC([(1,)], True, -1.0)


def _run(cfg, seed=0):
    plant = AnalyticPlant()
    ctrl = LHLController(cfg, plant, seed)
    rollout(plant, ctrl, ReferenceSchedule((Task(paper_reference(1.0), 400), Task(paper_reference(2.0), 400))), seed=seed)
    return ctrl


def test_critic_ewc_holds_weights_nearer_their_anchor():
    """Same plant, seed and noise; only the EWC term differs.  Anchors are the task-1 weights.
    (Measured in the Fisher norm of (31): directions the old task never excited are free,
    and the Euclidean distance can even grow.)"""
    base = get_preset("stable").replace(**{"critic.inner_iterations": 0, "actor.alpha_u": 0.0})
    with_ewc = _run(base.replace(**{"critic.ewc": True, "critic.lambda_w": 5.0}))
    without = _run(base.replace(**{"critic.ewc": True, "critic.lambda_w": 0.0}))  # anchors recorded, no pull
    a1, a0 = with_ewc.critic_ewc.anchors[0], without.critic_ewc.anchors[0]
    assert np.allclose(a1, a0)  # task 1 is identical up to the first switch
    F = without.critic_ewc.fisher[0]  # the same task-1 Fisher in both runs

    def dist(c):  # the distance (31) penalises: |w - w*|_F
        d = c.w_c - c.critic_ewc.anchors[0]
        return float(np.sqrt(d @ F @ d))

    assert np.allclose(with_ewc.critic_ewc.fisher[0], F)
    assert dist(with_ewc) < 0.5 * dist(without)
