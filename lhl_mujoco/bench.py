"""``lhl-mujoco bench``: microseconds per controller step and closed-loop real-time factors.

Controller step = act + learn on the states of a real closed loop (the arm under the preset),
timed after a warm-up, for L = 0, 1, 3, 10 inner critic iterations.  The real-time factor is
simulated time / wall time of a whole rollout (plant + controller + recording) on each plant.
"""
from __future__ import annotations

import json
import platform
import time

import numpy as np

from .controller import LHLController
from .presets import get_preset


def time_controller(preset: str, L: int, steps: int = 2000, seed: int = 0, warmup: int = 200) -> dict:
    from .plants import AnalyticPlant

    cfg = get_preset(preset).replace(**{"critic.inner_iterations": int(L)})
    plant = AnalyticPlant()
    ctrl = LHLController(cfg, plant.n, plant.m, plant.input_matrix, seed)
    from .trajectories import single_task

    xd = single_task(steps + warmup).xd_array()
    x = plant.reset(np.array([0.0, 1.0, 1.0, 0.0]))
    t_ctrl = 0.0
    for k in range(steps + warmup):
        t0 = time.perf_counter()
        u = ctrl.act(x, xd[k])
        t1 = time.perf_counter()
        x1 = plant.step(u)
        t2 = time.perf_counter()
        ctrl.learn(x, xd[k], u, x1, xd[k + 1])
        t3 = time.perf_counter()
        if k >= warmup:
            t_ctrl += (t1 - t0) + (t3 - t2)
        x = x1
    return {"preset": preset, "L": int(L), "steps": steps, "us_per_step": 1e6 * t_ctrl / steps}


def realtime_factor(preset: str, plant_kind: str, steps: int = 3000, seed: int = 0) -> dict:
    from .studies import RunSpec, run_spec

    spec = RunSpec(label=preset, controller=preset, seed=seed, plant=plant_kind, steps=(steps,))
    t0 = time.perf_counter()
    run_spec(spec)
    wall = time.perf_counter() - t0
    return {"preset": preset, "plant": plant_kind, "steps": steps, "wall_s": wall, "realtime_factor": steps * 0.01 / wall}


def run_bench(presets=("stable", "paper-hybrid"), L_values=(0, 1, 3, 10), steps: int = 2000) -> dict:
    out = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(), "controller": [], "closed_loop": []}
    for p in presets:
        for L in L_values:
            out["controller"].append(time_controller(p, L, steps))
    for p in presets:
        for plant in ("mujoco", "analytic"):
            out["closed_loop"].append(realtime_factor(p, plant, max(steps, 1000)))
    return out


def format_bench(res: dict) -> str:
    lines = ["controller step (act + learn), analytic arm:", f"  {'preset':<14}{'L':>4}{'us/step':>12}"]
    for r in res["controller"]:
        lines.append(f"  {r['preset']:<14}{r['L']:>4}{r['us_per_step']:>12.1f}")
    lines += ["closed loop (plant + controller + record):", f"  {'preset':<14}{'plant':<10}{'steps':>7}{'wall s':>9}{'x real time':>13}"]
    for r in res["closed_loop"]:
        lines.append(f"  {r['preset']:<14}{r['plant']:<10}{r['steps']:>7}{r['wall_s']:>9.2f}{r['realtime_factor']:>13.1f}")
    return "\n".join(lines)


def main(args) -> int:
    res = run_bench(steps=args.steps)
    print(format_bench(res))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0
