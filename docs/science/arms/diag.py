"""Round 6 diagnostic: the learned feed-forward u_hat against the gravity torque G(q) along the run.

    python docs/science/arms/diag.py SCENARIO.toml SEED [key=value ...]
Per 500-step window: RMS ||G(q)|| (the feed-forward error of PD alone), RMS ||u_hat - G(q)||, RMS ||e||.
"""
import ast
import sys

import numpy as np

from lhl_mujoco.plants.linear import holding_control
from lhl_mujoco.plants.model import load_model
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.spec import run_spec

sc = load_scenario(sys.argv[1])
ov = dict(sc["overrides"])
ov.update({k: ast.literal_eval(v) for k, v in (kv.split("=", 1) for kv in sys.argv[3:])})
sc["overrides"] = tuple(sorted(ov.items()))
spec = [s for s in scenario_specs(sc, [int(sys.argv[2])])[0] if s.label != "u0"][0]
rec = run_spec(spec)
model = load_model(sc["model"])
nq = model.nq
G = np.array([holding_control(model, x[:nq]) for x in rec.x[:-1]])
ff = rec.feedforward
for a in range(0, rec.n_steps, 500):
    sl = slice(a, a + 500)

    def r(v, sl=sl):
        return float(np.sqrt(np.mean(np.sum(v[sl] ** 2, 1))))
    print(f"{a:5d} |G| {r(G):6.2f} |u_hat - G| {r(ff - G):6.2f} |e| {r(rec.e):.3f} u_hat mean {np.round(ff[sl].mean(0), 1)}")
