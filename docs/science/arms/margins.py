"""Round 6: gain margins of u0 over a scenario's reference poses: kd_max(kp) (the largest kd with a stable
sampled loop) and kp_min(kd) (the smallest kp that holds the arm against gravity), by bisection.

    python docs/science/arms/margins.py SCENARIO.toml kp kd
"""
import sys

import numpy as np

from lhl_mujoco.plants.linear import _worst, sample_linearization
from lhl_mujoco.plants.model import ARM_XML, load_model
from lhl_mujoco.runs.scenario import load_scenario
from lhl_mujoco.runs.schedule import build_schedule


def bisect(f, lo, hi, n=50):  # f(lo) True, f(hi) False
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) else (lo, mid)
    return lo


sc = load_scenario(sys.argv[1])
kp, kd = float(sys.argv[2]), float(sys.argv[3])
model = load_model(sc["model"] or ARM_XML)
xd = build_schedule(sc["tasks"]).xd_array()
poses = np.vstack([np.asarray(sc["x0"])[: model.nq], xd[::100, : model.nq]])
lins = [sample_linearization(model, q) for q in poses]
ok = lambda p, d: _worst(lins, p, d)[0] < 1.0  # noqa: E731
kd_max = bisect(lambda d: ok(kp, d), kd if ok(kp, kd) else 0.0, 1e3)
kp_min = 1e3 - bisect(lambda p: ok(1e3 - p, kd), 1e3 - kp, 1e3) if ok(kp, kd) else float("nan")
print(f"{sc['model'] or 'paper arm'} kp={kp:g} kd={kd:g}: stable={ok(kp, kd)} rho={_worst(lins, kp, kd)[0]:.5f} "
      f"kd_max={kd_max:.4g} (kd/kd_max={kd / kd_max:.3f}) kp_min={kp_min:.4g} (kp/kp_min={kp / kp_min:.3f})")
