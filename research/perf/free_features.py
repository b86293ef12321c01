"""The cost of D33's pinned learner on the bench's arms, its LSPE over all p features (the layout before,
the pinned ones as zero rows) against its LSPE over the p_free unpinned ones, in one process.

    python research/perf/free_features.py [--arms ...] [--preset stable] [--steps 2000] [--blocks 5]
        [--law L=10 --law L=3,tau=16 ...]

Per arm: the bare mj_step + PD loop, ``stable`` as the bench runs it (its e-e block learned; the reference
row), then for each ``--law`` (``L=<inner iterations>``, ``tau=<critic.lspe_tolerance>``, 0 = D32's rule;
default today's L = 10 and D38's L = 3, tau = 16) the pinned preset's closed loop with the full layout
(``core.step.COMPRESS_PINNED = False``) and with the free one, on the callback route with every trace
(the bench's loop, ``runs.bench._closed_loops`` / ``_interleaved``): us per sample, its ratio to the bare
loop of the same block (median over blocks), p and p_free, and whether the two layouts' weights agree at
the end (relative difference of w_c).  Quote the load average printed with it.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from lhl_mujoco.core import step
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.runs import bench as B
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task


def parse_law(text: str) -> dict:
    law = {"L": 10, "tau": 0.0}
    for part in text.split(","):
        k, v = part.split("=")
        law[k.strip()] = int(v) if k.strip() == "L" else float(v)
    return law


def law_config(cfg, law):
    return cfg.replace(**{"critic.inner_iterations": law["L"], "critic.lspe_tolerance": law["tau"]})


def controller(cfg, plant, compress):
    old = step.COMPRESS_PINNED
    step.COMPRESS_PINNED = compress
    try:
        return LHLController(cfg, plant, 0, backend="numba")
    finally:
        step.COMPRESS_PINNED = old


def load() -> str:
    a = os.getloadavg()
    return f"{a[0]:.2f} / {a[1]:.2f} / {a[2]:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", nargs="+", default=list(B.ARMS), choices=B.ARMS)
    ap.add_argument("--preset", default="stable")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--law", action="append", default=None)
    a = ap.parse_args()
    laws = [parse_law(t) for t in (a.law or ["L=10", "L=3,tau=16"])]
    names = [",".join(f"{k}={v:g}" for k, v in law.items()) for law in laws]
    print(f"load average {load()} (1 / 5 / 15 min) at start; pinned preset {a.preset}")
    with tempfile.TemporaryDirectory() as tmp:
        paths = B._arm_paths(tmp)
        for arm in a.arms:
            plant, cfg, ref, x0 = B.arm_setup(arm, paths[arm], 10, a.preset)
            _, ref_cfg, _, _ = B.arm_setup(arm, paths[arm], 10, "stable-critic")
            sched = ReferenceSchedule((Task(ref, a.steps),))
            xd = sched.xd_array()
            pd = B.PDController(plant.n, plant.m, cfg.kp, cfg.kd, np.diag(cfg.Q), np.diag(cfg.R))
            info = {}

            def bare(plant=plant, xd=xd, K=pd.K, x0=x0):
                t0 = time.perf_counter()
                B._bare_pd_loop(plant, xd, K, x0)
                return time.perf_counter() - t0, None

            loops = {"bare": bare}
            runs = [("stable (learned e-e), " + names[0], law_config(ref_cfg, laws[0]), True)]
            for name, law in zip(names, laws):
                runs += [(f"{name} full", law_config(cfg, law), False), (f"{name} free", law_config(cfg, law), True)]
            for name, c, compress in runs:
                def run(c=c, name=name, compress=compress, plant=plant, sched=sched, x0=x0, info=info):
                    ctrl = controller(c, plant, compress)
                    t0 = time.perf_counter()
                    rec = rollout(plant, ctrl, sched, x0, seed=0, callback_route=True)
                    wall = time.perf_counter() - t0
                    info[name] = (ctrl.cfeat.dim, ctrl.state.sums.dim, ctrl.w_c.copy())
                    return wall, rec

                loops[name] = run
            us, diverged = B._interleaved(loops, a.blocks, a.steps)
            print(f"{arm}: us per sample, median of {a.blocks} interleaved blocks of {a.steps} samples; load average {load()}")
            print(f"  {'loop':<34}{'p':>5}{'p_free':>7}{'us':>10}{'ratio':>8}  w_c full vs free")
            print(f"  {'bare mj_step + PD':<34}{'':>12}{np.median(us['bare']):>10.1f}")
            for name, _, _ in runs:
                ratio = float(np.median([v / b for v, b in zip(us[name], us["bare"])]))
                p, pf, w = info[name]
                agree = ""
                if name.endswith(" free"):
                    wf = info[name[:-5] + " full"][2]
                    agree = f"{float(np.max(np.abs(w - wf)) / max(np.max(np.abs(wf)), 1e-300)):.1e}"
                dv = f"  diverged at {diverged[name]}" if name in diverged else ""
                print(f"  {name:<34}{p:>5}{pf:>7}{np.median(us[name]):>10.1f}{ratio:>7.2f}x  {agree}{dv}")
            print(flush=True)


if __name__ == "__main__":
    main()
