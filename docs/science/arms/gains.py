"""Round 6: u0 gains for an arm.  Scale the paper's (kp, kd) = (100, 20) by s = lambda_min(M(qpos0)) of
the arm over the paper arm's (0.1716 kg m^2), so kd dt / m_min -- what sets the sampled loop's fast
eigenvalue -- is the paper's; then check the sampled loop over the scenario's reference poses.

    python docs/science/arms/gains.py SCENARIO.toml [kp kd ...]
"""
import sys

import mujoco
import numpy as np

from lhl_mujoco.plants.linear import _worst, sample_linearization
from lhl_mujoco.plants.model import ARM_XML, load_model
from lhl_mujoco.runs.scenario import load_scenario
from lhl_mujoco.runs.schedule import build_schedule


def lam_min(model):
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, M)
    return float(np.linalg.eigvalsh(M)[0])


sc = load_scenario(sys.argv[1])
model = load_model(sc["model"] or ARM_XML)
s = lam_min(model) / lam_min(load_model(ARM_XML))
xd = build_schedule(sc["tasks"]).xd_array()
poses = np.vstack([np.asarray(sc["x0"])[: model.nq], xd[::100, : model.nq]])
lins = [sample_linearization(model, q) for q in poses]
print(f"{sc['model']}: lambda_min(M(qpos0)) ratio s = {s:.4f} -> kp = {100 * s:.3g}, kd = {20 * s:.3g}; {len(poses)} poses")
pairs = [(100 * s, 20 * s), (100.0, 20.0)] + [tuple(map(float, sys.argv[i:i + 2])) for i in range(2, len(sys.argv), 2)]
for kp, kd in pairs:
    rho, i, j = _worst(lins, kp, kd)
    print(f"kp={kp:7.3g} kd={kd:6.3g}: max |lambda| = {rho:.5f} (joint {j + 1}, q = {np.round(poses[i], 2)})")
