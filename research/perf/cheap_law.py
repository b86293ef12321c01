"""What a cheaper LSPE law buys on the large arms: the bench's closed loop (``lhl-mujoco bench --arms``) with
stable's law as it is against variants of it, in one process.

    python research/perf/cheap_law.py [--arms "6-DoF Jaco" "7-DoF chain"] [--steps 2000] [--blocks 5]
        [--law L=10 --law L=0 --law L=10,tau=4 ...]

Each ``--law`` is a comma-separated list of ``L=<inner iterations>`` and ``tau=<critic.lspe_tolerance>`` (0 =
the automatic rule of D32, as stable runs); the first is the reference.  Per arm: the bare mj_step + PD loop,
then each law's closed loop on the callback route (every trace), interleaved in blocks as the bench does
(``runs.bench._interleaved``); the ratio to the bare loop of the same block, median over blocks, and the
number of exact refactorisations of the preconditioner the rollout made (a refresh fires whenever the
regulariser inside the factor has decayed below 1/sqrt(tau) of the exact one: every ~ln(tau) / ln(1/rho)
samples).  Quote the load average printed with it.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", nargs="+", default=["6-DoF Jaco", "7-DoF chain"], choices=B.ARMS)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--law", action="append", default=None)
    a = ap.parse_args()
    laws = [parse_law(t) for t in (a.law or ["L=10", "L=0"])]
    names = [",".join(f"{k}={v:g}" for k, v in law.items()) for law in laws]
    print(f"load average {os.getloadavg()[0]:.2f} / {os.getloadavg()[1]:.2f} / {os.getloadavg()[2]:.2f} (1 / 5 / 15 min) at start")
    with tempfile.TemporaryDirectory() as tmp:
        paths = B._arm_paths(tmp)
        for arm in a.arms:
            plant, cfg, ref, x0 = B.arm_setup(arm, paths[arm], 10)
            sched = ReferenceSchedule((Task(ref, a.steps),))
            xd = sched.xd_array()
            pd = B.PDController(plant.n, plant.m, cfg.kp, cfg.kd, np.diag(cfg.Q), np.diag(cfg.R))
            info = {}

            def bare(plant=plant, xd=xd, K=pd.K, x0=x0):
                t0 = time.perf_counter()
                B._bare_pd_loop(plant, xd, K, x0)
                return time.perf_counter() - t0, None

            loops = {"bare": bare}
            for name, law in zip(names, laws):
                c = law_config(cfg, law)

                def run(c=c, name=name, plant=plant, sched=sched, x0=x0, info=info):
                    ctrl = LHLController(c, plant, 0, backend="numba")
                    t0 = time.perf_counter()
                    rec = rollout(plant, ctrl, sched, x0, seed=0, callback_route=True)
                    wall = time.perf_counter() - t0
                    info[name] = (ctrl.cfeat.dim, ctrl.tolerance, rec)
                    return wall, rec

                loops[name] = run
            us, diverged = B._interleaved(loops, a.blocks, a.steps)
            print(f"{arm}: us per sample, median of {a.blocks} interleaved blocks of {a.steps} samples; load average "
                  f"{os.getloadavg()[0]:.2f} / {os.getloadavg()[1]:.2f}")
            print(f"  {'law':<22}{'p':>5}{'tau':>7}{'us':>9}{'ratio':>8}  inner iterations / sample")
            print(f"  {'bare mj_step + PD':<22}{'':>5}{'':>7}{np.median(us['bare']):9.1f}{1.0:7.2f}x")
            for name in names:
                p, tau, rec = info[name]
                r = float(np.median([v / b for v, b in zip(us[name], us["bare"])]))
                it = float(np.mean(rec.inner_iterations[: rec.valid_steps]))
                print(f"  {name:<22}{p:5d}{tau:7.3f}{np.median(us[name]):9.1f}{r:7.2f}x  {it:.2f}"
                      + (f"  DIVERGED at {diverged[name]}" if name in diverged else ""))


if __name__ == "__main__":
    main()
