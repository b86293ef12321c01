"""Quick closed-loop exploration on a suite (docs/lifelong-suite.md).
usage: python docs/science/suite/explore.py SUITE SEEDS VARIANT[,VARIANT...]  (one process, numpy/numba as covered)"""
import sys
import time
import warnings

import numpy as np

from lhl_mujoco.plants.dynamics import gravity_torque
from lhl_mujoco.runs.spec import RunSpec, run_spec
from lhl_mujoco.runs.suites import get_suite

warnings.simplefilter("ignore", RuntimeWarning)
BASE = (("actor.activation", "tanh"), ("actor.input_bias", True), ("actor.init_range", (-1.0, 1.0)),
        ("actor.error_clip_mode", "norm"))
V = {
    "u0": ("u0", ()),
    "sig": ("stable", ()),
    "sig-nolhl": ("stable", (("critic.inner_iterations", 0), ("actor.consolidation", False))),
    "tanh": ("stable", BASE),
    "tanh-nolhl": ("stable", BASE + (("critic.inner_iterations", 0), ("actor.consolidation", False))),
    "tanh-hyb": ("stable", BASE + (("actor.consolidation", False),)),
    "trig": ("stable", BASE + (("critic.features", "quadratic+trig"),)),
    "trig-nolhl": ("stable", BASE + (("critic.features", "quadratic+trig"), ("critic.inner_iterations", 0), ("actor.consolidation", False))),
    "trig-hyb": ("stable", BASE + (("critic.features", "quadratic+trig"), ("actor.consolidation", False))),
    "trig-cewc": ("stable", BASE + (("critic.features", "quadratic+trig"), ("critic.ewc", True))),
}
extra = {}
for a in sys.argv[4:]:
    k, v = a.split("=")
    extra[k] = eval(v)


def main():
    suite, seeds, names = sys.argv[1], [int(s) for s in sys.argv[2].split(",")], sys.argv[3].split(",")
    pts = get_suite(suite).points
    print("gravity at points", [np.round(gravity_torque(p), 1).tolist() for p in pts])
    for name in names:
        ctrl, ov = V[name]
        ov = tuple(ov) + tuple(extra.items()) if ctrl != "u0" else ov
        for s in seeds:
            t0 = time.time()
            r = run_spec(RunSpec(label=name, controller=ctrl, seed=s, overrides=ov, cost_preset="stable", suite=suite))
            rms = []
            for a, b in r.task_bounds:
                e = r.e[a:b]
                rms.append(np.sqrt(np.nanmean(np.sum(e * e, 1))))
            b3 = r.task_bounds[2][0]
            e = r.e[b3:b3 + 500]
            ret = np.sqrt(np.nanmean(np.sum(e * e, 1)))
            ff = r.feedforward
            f1 = np.nanmean(ff[2500:3000], 0) if ff is not None else [np.nan] * 2
            f2 = np.nanmean(ff[5500:6000], 0) if ff is not None else [np.nan] * 2
            f3 = np.nanmean(ff[b3 + 300:b3 + 1000], 0) if ff is not None else [np.nan] * 2
            print(f"{name:12s} s{s} rms {rms[0]:.3f} {rms[1]:.3f} {rms[2]:.3f} ret500 {ret:.3f} cost {np.nansum(r.cost):.0f} "
                  f"ff1 {np.round(f1,1)} ff2 {np.round(f2,1)} ff3ret {np.round(f3,1)} div {r.diverged_at} "
                  f"be {r.meta.get('backend')} {time.time() - t0:.1f}s", flush=True)


main()
