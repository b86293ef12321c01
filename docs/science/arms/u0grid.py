"""Round 6: u0 alone (PD, no noise) over a grid of gains on a scenario's arm and tasks: task RMS ||e||
and the sampled loop's max |lambda| over the reference poses.

    python docs/science/arms/u0grid.py SCENARIO.toml "30,50,80,116" "4,5,6,7,8"
"""
import sys

import numpy as np

from lhl_mujoco.analysis.metrics import task_metrics
from lhl_mujoco.plants.linear import _worst, sample_linearization
from lhl_mujoco.plants.model import ARM_XML, load_model
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.schedule import build_schedule
from lhl_mujoco.runs.spec import run_spec

sc = load_scenario(sys.argv[1])
kps = [float(v) for v in sys.argv[2].split(",")]
kds = [float(v) for v in sys.argv[3].split(",")]
model = load_model(sc["model"] or ARM_XML)
xd = build_schedule(sc["tasks"]).xd_array()
poses = np.vstack([np.asarray(sc["x0"])[: model.nq], xd[::100, : model.nq]])
lins = [sample_linearization(model, q) for q in poses]
specs, _ = scenario_specs(sc, [0])
base = [s for s in specs if s.label == "u0"][0]
for kp in kps:
    for kd in kds:
        rho = _worst(lins, kp, kd)[0]
        if rho >= 1.0:
            print(f"kp={kp:5g} kd={kd:4g} rho={rho:.4f} unstable")
            continue
        ov = dict(base.overrides)
        ov.update(kp=kp, kd=kd)
        rec = run_spec(base.__class__(**{**base.__dict__, "overrides": tuple(sorted(ov.items()))}))
        m = task_metrics(rec)
        r = [t["rms_error"] for t in m]
        print(f"kp={kp:5g} kd={kd:4g} rho={rho:.4f} RMS per task {np.round(r, 4)} mean {np.mean(r):.4f} "
              f"tail {np.round([t['final_rms_error'] for t in m], 3)}", flush=True)
