"""Round 7: where joint 2's feed-forward bias comes from.  `stable` on seeds 0-9 with one RunSpec
field changed, printing the feed-forward at rest (mean over seeds, and relative to gravity).

    python r7b.py task1-only     (the run stops after task 1: the feed-forward task 1 leaves)
    python r7b.py g-mujoco       (g(x) from MuJoCo's mass matrix instead of the analytic model)
    python r7b.py analytic-plant (the analytic arm as the plant, the paper's equations)
"""
import sys

import numpy as np

from lhl_mujoco.plants.dynamics import gravity_torque
from lhl_mujoco.runs.spec import RunSpec, run_spec

VARIANTS = {"base": {}, "task1-only": {"steps": (3000,)}, "g-mujoco": {"g_source": "mujoco"},
            "analytic-plant": {"plant": "analytic"}}
G = gravity_torque(np.zeros(2))
for name in sys.argv[1:]:
    ffs = []
    for seed in range(10):
        rec = run_spec(RunSpec(label="stable", controller="stable", seed=seed, **VARIANTS[name]))
        ffs.append(rec.meta["final_feedforward"])
    ff = np.array(ffs)
    rel = 100 * (ff.mean(0) / G - 1)
    print(f"{name:16s} ff = ({ff[:, 0].mean():.1f}±{ff[:, 0].std(ddof=1):.1f}, {ff[:, 1].mean():.1f}±{ff[:, 1].std(ddof=1):.1f}) "
          f"N m, {rel[0]:+.1f} % / {rel[1]:+.1f} %", flush=True)
