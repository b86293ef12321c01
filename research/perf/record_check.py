"""Whether a speed change kept the numbers: the closed loop's records, saved on one code and compared on another.

    python research/perf/record_check.py --save FILE.npz       # on the code before the change
    python research/perf/record_check.py --compare FILE.npz    # on the code after it

Runs, on the callback route (the compiled closed loop, ``backend="numba"``), seed 0:
``stable`` at L = 10 on the paper arm (2000 samples: the actor's window 1000-2000 included),
``lifelong-rbf`` across a switch of the paper schedule (its first 2 tasks, 1200 samples each) and
``stable`` L = 10 on the bench's 6-DoF Jaco (400 samples), and saves every trace (state, control,
feed-forward, TD error, u~, norms, inner iterations).  ``--compare`` prints, per run and trace, the
largest |difference| relative to the trace's largest value, and whether the traces are equal to the bit.
"""
from __future__ import annotations

import argparse
import tempfile

import numpy as np

import lhl_mujoco
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs import bench as B
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task, paper_schedule

TRACES = ("x", "u", "feedforward", "td", "u_tilde", "critic_norm", "actor_norm", "inner_iterations")


def runs() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for arm, steps in (("paper arm", 2000), ("6-DoF Jaco", 400)):
            path = B._arm_paths(tmp)[arm] if arm != "paper arm" else None
            plant, cfg, ref, x0 = B.arm_setup(arm, path, 10)
            sched = ReferenceSchedule((Task(ref, steps),))
            rec = rollout(plant, LHLController(cfg, plant, 0), sched, x0, seed=0, callback_route=True)
            assert rec.meta.get("native_loop") == "on", rec.meta.get("native_loop")
            out[f"stable L=10, {arm}"] = rec
        plant, _, _, _ = B.arm_setup("paper arm", None, 10)
        full = paper_schedule()
        sched = ReferenceSchedule(tuple(Task(t.reference, 1200) for t in full.tasks[:2]))
        rec = rollout(plant, LHLController(get_preset("lifelong-rbf"), plant, 0), sched, None, seed=0, callback_route=True)
        out["lifelong-rbf, paper arm, a switch"] = rec
    return {f"{name}|{t}": np.asarray(getattr(rec, t), float) for name, rec in out.items() for t in TRACES}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save")
    g.add_argument("--compare")
    a = ap.parse_args()
    print(f"lhl_mujoco from {lhl_mujoco.__file__}")
    now = runs()
    if a.save:
        np.savez(a.save, **now)
        print(f"saved {len(now)} traces to {a.save}")
        return
    old = np.load(a.compare)
    worst = 0.0
    for key, v in now.items():
        w = old[key]
        same = v.shape == w.shape and np.array_equal(v, w, equal_nan=True)
        scale = np.nanmax(np.abs(w)) if w.size else 0.0
        rel = float(np.nanmax(np.abs(v - w)) / scale) if v.shape == w.shape and scale > 0 else (0.0 if same else np.inf)
        worst = max(worst, rel)
        print(f"  {key:<58} {'equal to the bit' if same else f'max |diff| / max |trace| = {rel:.2e}'}")
    print(f"largest relative difference: {worst:.2e}")


if __name__ == "__main__":
    main()
