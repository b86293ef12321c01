"""Why `stable` does or does not beat u0 on an arm: the learned feed-forward against the torque the
reference needs, per task and joint, from a competence run's stored records (seed 0).

    python research/arms/diag.py docs/results/arms/jaco [more run directories]

Per task, over the noise-free tail (the last 1000 steps): the mean of the actor's û, the mean of
the inverse-dynamics torque along the reference (tau_id = M(q_d) q̈_d + bias(q_d, q̇_d), MuJoCo's
mj_rne; the feed-forward that makes e = 0; joint friction loss not included), the RMS of
û - tau_id, and the RMS of tau_id itself (what there is to learn); then u0's tail error, the share
of it a perfect feed-forward would remove (u0 alone: e ~ K^-1 tau_id), the friction loss per
joint, and the noise's cost in the task RMS (steps before the tail).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from lhl_mujoco.plants.model import ARM_XML, load_model
from lhl_mujoco.runs.record import Record

TAIL = 1000


def inverse_dynamics(model, xd: np.ndarray, dt: float) -> np.ndarray:
    nq = model.nq
    d = mujoco.MjData(model)
    qacc = np.gradient(xd[:, nq:], dt, axis=0)
    out = np.empty((len(xd), model.nv))
    for k in range(len(xd)):
        d.qpos[:], d.qvel[:] = xd[k, :nq], xd[k, nq:]
        mujoco.mj_fwdPosition(model, d)
        mujoco.mj_fwdVelocity(model, d)
        tau = np.zeros(model.nv)
        d.qacc[:] = qacc[k]
        mujoco.mj_rne(model, d, 1, tau)
        out[k] = tau - d.qfrc_passive
    return out


def diagnose(run: Path) -> None:
    m = json.loads((run / "metrics.json").read_text())
    model_path = m["options"].get("scenario")
    from lhl_mujoco.runs.scenario import load_scenario  # a research script: the scenario names the model

    sc = load_scenario(model_path)
    model = load_model(sc.model or ARM_XML)
    recs = {p.stem: Record.load_npz(p) for p in sorted((run / "records").glob("*seed0.npz"))}
    st = next(r for k, r in recs.items() if k.endswith("_stable_seed0"))
    u0 = next(r for k, r in recs.items() if k.endswith("_u0_seed0"))
    tau = inverse_dynamics(model, st.xd[:-1], st.dt)
    fr = model.dof_frictionloss
    kp, kd = np.broadcast_to(sc.config.kp, (model.nv,)), np.broadcast_to(sc.config.kd, (model.nv,))
    print(f"== {run.name}: {Path(sc.model or ARM_XML).name}, kp {np.round(kp, 1)}, kd {np.round(kd, 2)}, noise {sc.config.noise_std}")
    print(f"   friction loss per joint {np.round(fr, 2)} N m")
    for i, (s, e) in enumerate(st.task_bounds):
        tail = slice(max(s, e - TAIL), e)
        uh = st.feedforward[tail] if st.feedforward is not None else np.full((e - s, model.nv), np.nan)
        need = tau[tail]
        print(f"   task {i + 1}: mean û {np.round(np.nanmean(uh, 0), 2)}")
        print(f"           mean tau_id {np.round(need.mean(0), 2)}; RMS tau_id {np.round(np.sqrt((need ** 2).mean(0)), 2)}")
        print(f"           RMS(û - tau_id) {np.round(np.sqrt(np.nanmean((uh - need) ** 2, 0)), 2)}")
        eu = np.sqrt(np.mean(np.sum(u0.e[tail] ** 2, 1)))
        es = np.sqrt(np.mean(np.sum(st.e[tail] ** 2, 1)))
        # u0 alone: the steady error that tau_id forces on the PD law, joint by joint (positions)
        pos_u0 = np.sqrt(np.mean(u0.e[tail, :model.nq] ** 2, 0))
        pos_pred = np.sqrt(np.mean((need / kp) ** 2, 0))
        print(f"           tail ||e||: stable {es:.4f}, u0 {eu:.4f}; u0 position error per joint {np.round(pos_u0, 4)} "
              f"(tau_id / kp: {np.round(pos_pred, 4)})")
        head = slice(s, max(s, e - TAIL))
        if head.stop > head.start:
            hs = np.sqrt(np.mean(np.sum(st.e[head] ** 2, 1)))
            hu = np.sqrt(np.mean(np.sum(u0.e[head] ** 2, 1)))
            print(f"           before the tail (noise on): ||e|| RMS stable {hs:.4f}, u0 {hu:.4f}")


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        diagnose(Path(arg))
