"""Where the actor's target comes from, at the visited states of tasks 1 (A) and 2 (B) of the
conflict suite, per 125-step block of each learning window (issue 17, round 12):

* ``critic``: the critic's greedy control at zero error u*_0 (D33's target, what u_hat is trained toward);
* ``model``: the greedy control of the pinned block alone (u0's value e^T P_ee e, D33) at the same
  zero-error transition: (R + gamma g^T P_ee g)^-1 gamma g^T P_ee (g u(k) - e_inc), e_inc = e(k+1) - A_kin e(k).
  The critic's target minus this one is what the critic's fitted (non-pinned) terms add;
* ``critic_frozen``: ``critic`` with the critic's weights held at the last quarter's start (what is left is the
  target's dependence on the visited state; ``critic`` minus it is the refit's share);
* ``drift``: u(k) - g^+ e_inc, the torque that the measured drift f(x(k)) = x(k+1) - g u(k) says holds the
  arm at x(k) (R = 0 of ``model``);
* ``hold_visited``: MuJoCo's holding torque at the visited pose q(k) (at rest), against ``drift``;
* ``u_hat``: the actor's output at the visited state; the holding torque at the point (MuJoCo, at rest);
* the share of steps whose |u_hat - target| exceeds the clip (the actor's clipped fraction; the target is
  ``critic`` or, with actor.target 'observed-drift' (D34), ``drift``), and u_hat at the point (e = 0, at rest).

    python research/fix/target_sources.py SEED [PRESET] [key=value ...]
"""
import json
import sys
import warnings

import numpy as np
from _args import seed_preset_overrides  # research/fix/_args.py (the script's own folder is on sys.path)

from lhl_mujoco.core import laws
from lhl_mujoco.plants.linear import holding_control
from lhl_mujoco.runs import diagnostics as D
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant
from lhl_mujoco.runs.suites import get_suite

warnings.simplefilter("ignore")
seed, preset, ov = seed_preset_overrides(sys.argv[1:])
spec = RunSpec("t", preset, seed=seed, suite="conflict", steps=(2000, 2000, 100), overrides=ov)
sched = spec.schedule()
plant = make_plant(spec)
ctrl = make_controller(spec, plant, sched)
cfg = ctrl.config
points = get_suite("conflict").points
hold = [D.linear_model(make_plant(spec), points[i]).u_hold for i in (0, 1)]
n, m = ctrl.n, ctrl.m
nq = n // 2
A_kin = np.eye(n)
A_kin[:nq, nq:] = ctrl.dt * np.eye(nq)
clip = cfg.actor.error_clip
gmodel = make_plant(spec).model
rows = []
snap = [None]


class Obs:
    def steps(self, K):
        return list(range(1000, 2000)) + list(range(3000, 4000))

    def observe(self, k, c, x, xd, u, x1, xd1):
        X1 = np.concatenate([x1 - xd1, xd1])
        e = x - xd
        d = np.zeros(2 * n)
        d[:n] = A_kin @ e
        G = c.G(x)
        g = G[:n]
        e_inc = X1[:n] - d[:n]
        t_c = D.critic_greedy(c, x, u, X1 - d, G)
        if k in (1750, 3750):  # the critic's weights at the last quarter's start
            snap[0] = c.w_c.copy()
        w_now = c.w_c.copy()
        c.w_c = snap[0] if snap[0] is not None else w_now
        t_f = D.critic_greedy(c, x, u, X1 - d, G)  # the same target with the critic frozen at the quarter's start
        c.w_c = w_now
        P = laws.u0_error_value(g, c.K0, np.diag(c.Q), np.diag(c.R), cfg.gamma, c.dt)
        H = cfg.gamma * g.T @ P @ g
        t_m = np.linalg.solve(c.R + H, H @ u - cfg.gamma * g.T @ P @ e_inc)
        t_d = u - np.linalg.lstsq(g, e_inc, rcond=None)[0]
        uh = c.feedforward(np.concatenate([e, xd]))
        t_a = t_d if cfg.actor.target == "observed-drift" else t_c  # the target the actor is trained toward
        p = points[0] if k < 2000 else points[1]
        ffp = c.policy(np.concatenate([p, 0 * p]), np.concatenate([p, 0 * p]))[1]
        hv = holding_control(gmodel, x[:nq])  # the holding torque at the visited pose
        rows.append([k, *t_c, *t_m, *t_d, *uh, np.linalg.norm(uh - t_a) > clip, *ffp, *hv, *(x[:nq] - p), *t_f])

    def result(self, rec):
        return {}


rollout(plant, ctrl, sched, np.array(spec.x0), callback_route=True, diagnose=Obs())
R = np.array(rows)
for task, (a0, hb) in enumerate(((1000, hold[0]), (3000, hold[1]))):
    print(f"seed {seed} task {task + 1} holding torque {np.round(hb, 2)}")
    print("  block | critic target mean (sd) | model target mean (sd) | drift mean (sd) | u_hat end | clipped | u_hat at the point")
    for a in range(a0, a0 + 1000, 125):
        b = R[(R[:, 0] >= a) & (R[:, 0] < a + 125)]

        def ms(j, b=b):
            return f"{np.round(b[:, j:j + 2].mean(0), 1)} ({np.round(b[:, j:j + 2].std(0), 1)})"
        print(f"  {a - a0:4d} | {ms(1)} | {ms(3)} | {ms(5)} | {np.round(b[-1, 7:9], 1)} | {b[:, 9].mean():.2f} | {np.round(b[-1, 10:12], 1)}")
    q = R[(R[:, 0] >= a0 + 750) & (R[:, 0] < a0 + 1000)]
    out = {"seed": seed, "task": task + 1, "holding": hb.tolist(),
           "critic_mean": q[:, 1:3].mean(0).tolist(), "critic_sd": q[:, 1:3].std(0).tolist(),
           "model_mean": q[:, 3:5].mean(0).tolist(), "model_sd": q[:, 3:5].std(0).tolist(),
           "drift_mean": q[:, 5:7].mean(0).tolist(), "drift_sd": q[:, 5:7].std(0).tolist(),
           "hold_visited_mean": q[:, 12:14].mean(0).tolist(), "drift_minus_hold_visited": (q[:, 5:7] - q[:, 12:14]).mean(0).tolist(),
           "drift_minus_hold_visited_sd": (q[:, 5:7] - q[:, 12:14]).std(0).tolist(), "q_minus_point_mean": q[:, 14:16].mean(0).tolist(),
           "uhat_end": q[-1, 7:9].tolist(), "clipped": float(q[:, 9].mean()), "ff_point_end": q[-1, 10:12].tolist(),
           "critic_minus_model_sd": (q[:, 1:3] - q[:, 3:5]).std(0).tolist(),
           "critic_frozen_mean": q[:, 16:18].mean(0).tolist(), "critic_frozen_sd": q[:, 16:18].std(0).tolist(),
           "critic_minus_frozen_sd": (q[:, 1:3] - q[:, 16:18]).std(0).tolist()}
    print("  LAST QUARTER", json.dumps({k: np.round(v, 2).tolist() if isinstance(v, list) else v for k, v in out.items()}))
