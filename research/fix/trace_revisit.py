"""Why the feed-forward at A' (task 1 of the ``revisit`` suite, holding torque (9.58, 0.69) N m) ends
short (issue 17, round 13). Over task 1's learning window, per 125-step block and over the last quarter:

* ``target``: the actor's target (D34: u(k) - g^+ (e(k+1) - A_kin e(k)), the torque the measured drift asks
  for; D33's u*_0 for the other targets), against ``inv``, MuJoCo's inverse dynamics at the visited state
  (mj_inverse at q(k), q_dot(k) with the acceleration the transition took: the exact torque of the step,
  so ``target - inv`` is the drift estimate's own error) and ``hold_visited``, the holding torque at q(k);
* ``u_hat`` at the visited state, the share of steps whose |u_hat - target| exceeds the clip, and the
  feed-forward at the point (u_hat at q_d = A', e = 0, what metrics.json's ``feedforward`` reports);
* ``ls``: the basis' own answer: the least-squares fit of W_a to the window's targets at the visited
  features (what the LMS law would settle at with an unclipped, small step), read at the point, and the
  same fit to the noise-free inverse dynamics along the reference (``ls_ref``: mj_inverse at x_d, x_d's
  acceleration), so that representation, drift estimate and convergence are told apart.

* ``ls_anchored``: with the actor's consolidation (D18), the fixed point of the anchored law over the
  window's samples, unclipped: (Phi'Phi / N + lambda_a F) W = Phi'T / N + lambda_a F W*, read at the point,
  and every fit's and the end's feed-forward at the suite's other points (``*_at_points``: what the
  fit would do to them);
* ``avg_from_S``: the feed-forward at the point that the iterates' average over [S, stop) of the window
  would give (S task-local), so that the averaging span can be chosen from the trace, not a run per span.

    python research/fix/trace_revisit.py SEED [PRESET] [steps=N] [task=T] [key=value ...]

PRESET: lifelong-cl (default) or any preset; ``steps=N`` sets task 1's length (default the suite's 2400;
longer with a longer ``actor.learn_window``); ``task=T`` traces task T (1-based, default 1; the tasks
before it run whole, 2400 steps each). Prints one JSON line per run (``LAST QUARTER``).
"""
import json
import sys
import warnings

import mujoco
import numpy as np
from _args import seed_preset_overrides  # research/fix/_args.py (the script's own folder is on sys.path)

from lhl_mujoco.plants.linear import holding_control
from lhl_mujoco.runs import diagnostics as D
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant
from lhl_mujoco.runs.suites import get_suite

warnings.simplefilter("ignore")
argv = [a for a in sys.argv[1:] if not a.startswith(("steps=", "task="))]
steps1 = next((int(a.split("=", 1)[1]) for a in sys.argv[1:] if a.startswith("steps=")), 2400)
task = next((int(a.split("=", 1)[1]) for a in sys.argv[1:] if a.startswith("task=")), 1)
seed, preset, ov = seed_preset_overrides(argv, default="lifelong-cl")
lengths = tuple([2400] * (task - 1) + [steps1 if task == 1 else 2400] + [100] * (5 - task))
spec = RunSpec("t", preset, seed=seed, suite="revisit", steps=lengths, overrides=ov)
off = sum(lengths[:task - 1])  # the traced task's first global step
sched = spec.schedule()
plant = make_plant(spec)
ctrl = make_controller(spec, plant, sched)
cfg = ctrl.config
ac = cfg.actor
w0, w1 = ac.learn_window
q_mid = quarter = (w1 - w0) // 4
point = np.asarray(get_suite("revisit").points[task - 1])
model = make_plant(spec).model
data = mujoco.MjData(model)
hold = holding_control(model, point)
n, m = ctrl.n, ctrl.m
nq = n // 2
A_kin = np.eye(n)
A_kin[:nq, nq:] = ctrl.dt * np.eye(nq)
dt = ctrl.dt
xd_all = sched.xd_array()
rows, feats, feats_ref, inv_ref, Ws, anchor = [], [], [], [], [], {}


def inverse(q, v, a):
    """mj_inverse's actuator torque at (q, v, a) (the arm is fully actuated, gear 1)."""
    data.qpos[:], data.qvel[:], data.qacc[:] = q, v, a
    mujoco.mj_inverse(model, data)
    return data.qfrc_inverse.copy()


class Obs:
    def steps(self, K):
        return list(range(off + w0, off + w1))

    def observe(self, k, c, x, xd, u, x1, xd1):
        X = np.concatenate([x - xd, xd])
        X1 = np.concatenate([x1 - xd1, xd1])
        e = x - xd
        g = c.G(x)[:n]
        e_inc = X1[:n] - A_kin @ e
        if ac.target == "observed-drift":
            t = u - np.linalg.lstsq(g, e_inc, rcond=None)[0]
        else:
            d = np.zeros(2 * n)
            d[:n] = A_kin @ e
            t = D.critic_greedy(c, x, u, X1 - d, c.G(x))
        uh = c.feedforward(X)
        ff = c.policy(np.concatenate([point, 0 * point]), np.concatenate([point, 0 * point]))[1]
        inv = inverse(x[:nq], x[nq:], (x1[nq:] - x[nq:]) / dt)  # the step's own torque (semi-implicit Euler)
        hv = holding_control(model, x[:nq])
        clipped = np.linalg.norm(uh - t) > ac.error_clip
        rows.append([k, *t, *uh, clipped, *ff, *inv, *hv, *x[:nq]])
        feats.append(c.afeat(X))
        Ws.append(np.array(c.W_a, copy=True))
        if not anchor and c.config.actor.consolidation:  # the anchor the window's law pulls toward (D18)
            ew = c.state.actor_ewc
            anchor.update(F=ew.fisher[0].copy(), W=ew.anchor_values[0].copy(), active=bool(ew.active))
        xr = xd_all[k]  # global step
        xr1 = xd_all[k + 1]
        inv_ref.append(inverse(xr[:nq], xr[nq:], (xr1[nq:] - xr[nq:]) / dt))
        feats_ref.append(c.afeat(np.concatenate([0 * xr, xr])))

    def result(self, rec):
        return {}


rec = rollout(plant, ctrl, sched, np.array(spec.x0), callback_route=True, diagnose=Obs())
UT = np.asarray(rec.u_tilde)[off + w0:off + w1]  # the recorded u~ of the window (clipped as the law used it)
R = np.array(rows)
Phi, Phi_r, T_r = np.array(feats), np.array(feats_ref), np.array(inv_ref)
phi_p = ctrl.afeat(np.concatenate([0 * point, 0 * point, point, 0 * point]))
j = dict(t=1, uh=1 + m, clip=1 + 2 * m, ff=2 + 2 * m, inv=2 + 3 * m, hv=2 + 4 * m, q=2 + 5 * m)


def col(name, b):
    return b[:, j[name]:j[name] + m]


def fit(P, T, ridge=1e-8):
    return np.linalg.solve(P.T @ P + ridge * np.eye(P.shape[1]), P.T @ T)


R[:, 0] -= off  # task-local steps from here on
print(f"task {task} seed {seed} preset {preset} window {ac.learn_window} average_from {ac.average_from} clip {ac.error_clip} "
      f"holding torque at A' {np.round(hold, 3)}")
print("  block | target mean (sd) | target - inv mean (sd) | u_hat visited mean | clipped | ff at A'")
for a in range(w0, w1, 125):
    b = R[(R[:, 0] >= a) & (R[:, 0] < a + 125)]

    def ms(v):
        return f"{np.round(v.mean(0), 2)} ({np.round(v.std(0), 2)})"
    print(f"  {a:5d} | {ms(col('t', b))} | {ms(col('t', b) - col('inv', b))} | {np.round(col('uh', b).mean(0), 2)} | "
          f"{b[:, j['clip']].mean():.2f} | {np.round(b[-1, j['ff']:j['ff'] + m], 2)}")
lq = slice(len(R) - quarter, len(R))
b = R[lq]
W_t, W_inv, W_ref = fit(Phi, col("t", R)), fit(Phi, col("inv", R)), fit(Phi_r, T_r)
out = {"seed": seed, "preset": preset, "window": list(ac.learn_window), "holding": hold.tolist(),
       "ff_end": ctrl.policy(np.concatenate([point, 0 * point]), np.concatenate([point, 0 * point]))[1].tolist(),
       "ff_last_quarter_start": b[0, j["ff"]:j["ff"] + m].tolist(),
       "clipped_last_quarter": float(b[:, j["clip"]].mean()),
       "target_mean": col("t", b).mean(0).tolist(), "target_sd": col("t", b).std(0).tolist(),
       "target_minus_inv_mean": (col("t", b) - col("inv", b)).mean(0).tolist(),
       "target_minus_inv_sd": (col("t", b) - col("inv", b)).std(0).tolist(),
       "hold_visited_min": col("hv", R).min(0).tolist(), "hold_visited_max": col("hv", R).max(0).tolist(),
       "ls_target_at_point": (phi_p @ W_t).tolist(), "ls_inv_at_point": (phi_p @ W_inv).tolist(),
       "ls_ref_at_point": (phi_p @ W_ref).tolist(),
       **{f"avg_from_{a}": (phi_p @ np.mean(Ws[a - w0:], axis=0)).tolist() for a in range(w0, w1, 100)},
       **{f"ls_target_from_{a}": (phi_p @ fit(Phi[a - w0:], col("t", R)[a - w0:])).tolist() for a in range(w0, w1, 300)},
       "ls_target_resid_sd": (col("t", R) - Phi @ W_t).std(0).tolist(),
       "phi_point_norm2": float(phi_p @ phi_p), "phi_visited_norm2_mean": float((Phi ** 2).sum(1).mean())}
out["clipped_recorded_window"] = float(np.mean(D._clipped(UT, ac.error_clip, ac.error_clip_mode)))
out["clipped_recorded_last_quarter"] = float(np.mean(D._clipped(UT[-quarter:], ac.error_clip, ac.error_clip_mode)))
out["net_clipped_last_quarter"] = D.clipped_net(UT[-quarter:], ac.error_clip, ac.error_clip_mode)
out["net_clipped_window"] = D.clipped_net(UT, ac.error_clip, ac.error_clip_mode)
out["net_clipped_per_block"] = [round(D.clipped_net(UT[a:a + 125], ac.error_clip, ac.error_clip_mode), 2) for a in range(0, len(UT), 125)]
pts = np.asarray(get_suite("revisit").points)
phis = np.array([ctrl.afeat(np.concatenate([0 * p, 0 * p, p, 0 * p])) for p in pts])
out["points"] = pts.tolist()
out["ls_target_at_points"] = (phis @ W_t).tolist()
out["avg_end_at_points"] = (phis @ Ws[-1]).tolist() if Ws else None
if anchor.get("active"):
    N = len(Phi)
    lam = ac.lambda_a
    Wl = np.linalg.solve(Phi.T @ Phi / N + lam * anchor["F"] + 1e-10 * np.eye(Phi.shape[1]),
                         Phi.T @ col("t", R) / N + lam * anchor["F"] @ anchor["W"])
    out["ls_anchored_at_point"] = (phi_p @ Wl).tolist()
    out["ls_anchored_at_points"] = (phis @ Wl).tolist()
    out["anchor_at_points"] = (phis @ anchor["W"]).tolist()
print("  LAST QUARTER", json.dumps({k: np.round(v, 3).tolist() if isinstance(v, list) else v for k, v in out.items()}))
