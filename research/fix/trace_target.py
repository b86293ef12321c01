"""The actor's target over task 1's window (conflict suite, A), per step: the critic's greedy control at
zero error u*_0 (what the 'e0' target trains u_hat toward) against the true value's u*_0 (the closed
loop linearised at A, Lyapunov, the same transition), and u_hat at A.

    python research/fix/trace_target.py SEED [PRESET] [key=value ...]
PRESET: lifelong-rbf (default; D33's learner) or e.g. lifelong-rbf-e0, lifelong-rbf-paper-learner.
"""
import sys
import warnings

import numpy as np
from _args import seed_preset_overrides  # research/fix/_args.py (the script's own folder is on sys.path)

from lhl_mujoco.runs import diagnostics as D
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant
from lhl_mujoco.runs.suites import get_suite

warnings.simplefilter("ignore")
seed, preset, ov = seed_preset_overrides(sys.argv[1:])
spec = RunSpec("t", preset, seed=seed, suite="conflict", steps=(2000, 100, 100), overrides=ov)
sched = spec.schedule()
plant = make_plant(spec)
ctrl = make_controller(spec, plant, sched)
cfg = ctrl.config
mdl = D.linear_model(make_plant(spec), get_suite("conflict").points[0])
xd_all = sched.xd_array()
F = D.reference_dynamics(xd_all[1750:2001], mdl.x)
A_kin = np.eye(4)
A_kin[:2, 2:] = ctrl.dt * np.eye(2)
rows = []


class Obs:
    def steps(self, K):
        return list(range(1000, 2000))

    def observe(self, k, c, x, xd, u, x1, xd1):
        X1 = np.concatenate([x1 - xd1, xd1])
        e = x - xd
        d = np.zeros(8)
        d[:4] = A_kin @ e
        G = c.G(x)
        us0_c = D.critic_greedy(c, x, u, X1 - d, G)
        u_c, J_e, J_d = D.policy_linearization(lambda xs, xds: D._policy_batch(c, xs, xds), mdl.x, batch=True)
        pv = D.policy_value(mdl, F, u_c, J_e, J_d, np.diag(cfg.Q), np.diag(cfg.R), cfg.gamma)
        dt = np.zeros(8)
        dt[:4] = mdl.A @ e
        us0_t = pv.greedy(X1 - dt, u)
        uh = c.feedforward(np.concatenate([e, xd]))  # u_hat at the visited state: u~ before the clip is uh - us0_c
        rows.append([k, *us0_c, *us0_t, *c.policy(mdl.x, mdl.x)[1], *uh])

    def result(self, rec):
        return {}


rollout(plant, ctrl, sched, np.array(spec.x0), callback_route=True, diagnose=Obs())
R = np.array(rows)
print("holding", np.round(mdl.u_hold, 2))
for a in range(1000, 2000, 125):
    blk = R[(R[:, 0] >= a) & (R[:, 0] < a + 125)]
    print(f"k {a}-{a + 124}: u*0 critic mean {blk[:, 1:3].mean(0).round(1)} sd {blk[:, 1:3].std(0).round(1)} | "
          f"true mean {blk[:, 3:5].mean(0).round(1)} sd {blk[:, 3:5].std(0).round(1)} | ff {blk[-1, 5:7].round(1)} | "
          f"|u~| before the clip: median {np.median(np.linalg.norm(blk[:, 7:9] - blk[:, 1:3], axis=1)):.1f}, "
          f"share > clip {np.mean(np.linalg.norm(blk[:, 7:9] - blk[:, 1:3], axis=1) > cfg.actor.error_clip):.2f}")
