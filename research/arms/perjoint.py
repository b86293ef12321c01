"""Per-joint u0 gains scaled by each joint's apparent inertia: kd_j = c / (M^-1(0)_jj dt) and
kp_j = r kd_j, so that every joint's sampled PD loop sits at the same normalised damping
c = kd_j M^-1_jj dt (the rule is library code now: lhl_mujoco.plants.arms.inertia_gains, D29).
Prints u0 alone's task RMS ||e|| and the sampled loop's max |lambda| over the reference poses,
for a grid of (c, r).

    python research/arms/perjoint.py SCENARIO.toml "0.3,0.5,0.7" "5,10,20"
"""
import dataclasses
import sys

import numpy as np

from lhl_mujoco.analysis.metrics import task_metrics
from lhl_mujoco.plants.arms import inertia_gains, mass_matrix
from lhl_mujoco.plants.linear import _worst, sample_linearization
from lhl_mujoco.plants.model import ARM_XML, load_model
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.schedule import build_schedule
from lhl_mujoco.runs.spec import run_spec

sc = load_scenario(sys.argv[1])
cs = [float(v) for v in sys.argv[2].split(",")]
rs = [float(v) for v in sys.argv[3].split(",")]
model = load_model(sc.model or ARM_XML)
q0 = np.zeros(model.nq)  # the stretched-out pose: the lightest apparent inertias
print("M^-1 diagonal at q = 0:", np.round(np.diag(np.linalg.inv(mass_matrix(model, q0))), 3))
xd = build_schedule(sc.tasks).xd_array()
poses = np.vstack([np.asarray(sc.x0)[: model.nq], xd[::100, : model.nq]])
lins = [sample_linearization(model, q) for q in poses]
specs, _ = scenario_specs(sc, [0])
base = [s for s in specs if s.label == "u0"][0]
for c in cs:
    for r in rs:
        kp, kd = inertia_gains(model, q0, damping=c, ratio=r)
        rho = _worst(lins, kp, kd)[0]
        if rho >= 1.0:
            print(f"c={c} r={r} kp={kp} kd={kd} rho={rho:.4f} unstable")
            continue
        ov = dict(base.overrides)
        ov.update(kp=kp, kd=kd)
        rec = run_spec(dataclasses.replace(base, overrides=tuple(sorted(ov.items()))))
        m = task_metrics(rec)
        rms = [t["rms_error"] for t in m]
        print(f"c={c} r={r} kp={kp} kd={kd} rho={rho:.4f} RMS per task {np.round(rms, 4)} mean {np.mean(rms):.4f}", flush=True)
