"""The closed loop: one controller on one plant over one reference schedule.

Per 10 ms sample k:  u(k) = controller.act(x(k), x_d(k));  x(k+1) = plant.step(u(k));
controller.learn(...);  at the first step of a new task, controller.task_switch() first.
Everything is written into a :class:`~lhl_mujoco.runs.record.Record`; a divergence (a non-finite or
runaway state, a diverged controller, a plant that blew up) ends the run early with
``diverged_at`` set and the arrays NaN-padded, so what was computed before is kept.
"""
from __future__ import annotations

import contextlib

import numpy as np

from lhl_mujoco.core.problem import PAPER_X0, stage_cost
from lhl_mujoco.errors import DIVERGED
from lhl_mujoco.runs.record import Record


def rollout(plant, controller, schedule, x0=None, *, label: str = "", seed: int = 0, progress=None,
            divergence_state: float = 1e3, callback_route: bool = False, Q=None, R=None) -> Record:
    """Run ``controller`` on ``plant`` over ``schedule`` and return the record.

    ``callback_route=True`` drives a MuJoCo plant through its control callback (the controller
    runs inside mj_step, latched once per sample) instead of writing data.ctrl."""
    K = schedule.total_steps
    n, m = plant.n, plant.m
    if schedule.n_state != n:
        raise ValueError(f"schedule references have {schedule.n_state} states but the plant has n={n}")
    xd = schedule.xd_array()
    xd_next = schedule.xd_next_array()  # the reference each transition continues (differs at switches)
    task = schedule.task_array()
    x0 = np.array(PAPER_X0 if x0 is None else x0, dtype=float)
    X = np.full((K + 1, n), np.nan)
    U = np.full((K, m), np.nan)
    td = np.full(K, np.nan)
    ut = np.full((K, m), np.nan)
    ff = np.full((K, m), np.nan)
    cn = np.full(K, np.nan)
    an = np.full(K, np.nan)
    rank = np.full(K, np.nan)
    smin = np.full(K, np.nan)
    iters = np.full(K, np.nan)
    X[0] = plant.reset(x0)
    diverged_at = None
    reason = None
    learn = getattr(controller, "learn", None)
    switch = set(schedule.switch_steps)
    stack = contextlib.ExitStack()
    cb = None
    if callback_route:
        if not hasattr(plant, "controlled_by"):
            raise ValueError(f"callback_route needs a MuJoCo plant, got {type(plant).__name__}")
        # the controller runs inside mj_step as MuJoCo's control callback, latched per sample
        cb = stack.enter_context(plant.controlled_by(lambda t, x: controller.act(x, xd[k], xd_next[k])))
    with stack:
            for k in range(K):
                if k in switch and hasattr(controller, "task_switch"):
                    controller.task_switch()
                try:
                    if cb is not None:
                        X[k + 1] = cb.step()
                        U[k] = cb.last_control
                    else:
                        U[k] = controller.act(X[k], xd[k], xd_next[k])
                        X[k + 1] = plant.step(U[k])
                    if not np.all(np.isfinite(X[k + 1])) or np.max(np.abs(X[k + 1])) > divergence_state:
                        raise FloatingPointError(f"state left |x| <= {divergence_state:g}: {X[k + 1]}")
                    if learn is not None:
                        d = learn(X[k], xd[k], U[k], X[k + 1], xd_next[k])
                        td[k] = d["td"]
                        ut[k] = d["u_tilde"]
                        ff[k] = d["feedforward"]
                        cn[k], an[k] = d["critic_norm"], d["actor_norm"]
                        rank[k], smin[k] = d["replay_rank"], d["replay_sigma_min"]
                        iters[k] = d["inner_iterations"]
                except DIVERGED as exc:
                    diverged_at, reason = k, str(exc)
                    X[k + 1:] = np.nan
                    U[k:] = np.nan
                    break
                if progress is not None:
                    progress(1)
    e = X[:-1] - xd[:-1]
    Q = getattr(controller, "Q", np.eye(n)) if Q is None else np.asarray(Q, float)
    R = getattr(controller, "R", 0.01 * np.eye(m)) if R is None else np.asarray(R, float)
    cost = stage_cost(e, U, Q, R)
    return Record(label=label, seed=seed, dt=schedule.dt, x=X, xd=xd, u=U, cost=cost, task=task,
                  td=td, u_tilde=ut, critic_norm=cn, actor_norm=an, replay_rank=rank, replay_sigma_min=smin,
                  feedforward=ff, inner_iterations=iters, diverged_at=diverged_at,
                  meta={"divergence_reason": reason})
