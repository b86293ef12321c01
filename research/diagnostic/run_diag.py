"""One run with the issue-17 diagnostic; prints each task's operating-point summary.

    python research/diagnostic/run_diag.py PRESET SUITE SEED [--mc N] [--fixed N] [key=value ...]
SUITE: a suite name (conflict, similar) or 'paper' (the paper's three tasks).  numpy backend.
"""
import argparse
import json
import time
import warnings

import numpy as np

from lhl_mujoco.runs.diagnostics import Diagnoser
from lhl_mujoco.runs.record import jsonable
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant
from lhl_mujoco.runs.suites import get_suite

warnings.simplefilter("ignore")


def parse_value(v):
    try:
        return json.loads(v)
    except json.JSONDecodeError:
        return v


def run(preset, suite, seed, overrides=(), mc=0, fixed=0, steps=None, out=None):
    kw = {"suite": suite} if suite != "paper" else {}
    if steps:
        kw["steps"] = tuple(steps)
    spec = RunSpec("diag", preset, seed=seed, overrides=tuple(overrides), backend="numpy", **kw)
    sched = spec.schedule()
    plant = make_plant(spec)
    ctrl = make_controller(spec, plant, sched)
    points = get_suite(suite).points if suite != "paper" else None
    diag = Diagnoser(sched, make_plant(spec), ctrl.config, points=points, mc_states=mc, fixed_point_steps=fixed)
    t = time.perf_counter()
    rec = rollout(plant, ctrl, sched, np.array(spec.x0), seed=seed, callback_route=True, diagnose=diag,
                  divergence_state=ctrl.config.divergence_state)
    rec.meta["wall_s"] = time.perf_counter() - t
    if out:
        with open(out, "w") as f:
            json.dump(jsonable({"preset": preset, "suite": suite, "seed": seed, "overrides": overrides,
                                "diverged_at": rec.diverged_at, "wall_s": rec.meta["wall_s"],
                                "diagnostics": rec.meta["diagnostics"], "tails": tails(rec)}), f)
    return rec


def tails(rec, window=1000):
    e = rec.x[:-1] - rec.xd[:-1]
    out = []
    for a, b in rec.task_bounds:
        seg = e[max(a, b - window):b]
        out.append(float(np.sqrt(np.mean(np.sum(seg * seg, axis=1)))))
    return out


def show(rec):
    d = rec.meta["diagnostics"]
    np.set_printoptions(precision=2, suppress=True, linewidth=150)
    print(f"wall {rec.meta['wall_s']:.1f} s, diverged {rec.diverged_at}, tails {np.round(tails(rec), 4)}")
    for op in d["operating_points"]:
        print(f"task {op['task']} q {np.asarray(op['q'])} quarter {op['quarter']} n {op['n_samples']}")
        for key in ("feedforward", "holding_torque", "feedforward_change_in_quarter", "greedy_critic", "greedy_true",
                    "clipped_fraction", "mean_u_tilde", "value_critic", "value_true"):
            print(f"   {key:30s} {np.asarray(op.get(key))}")
        print("   gain critic (full)\n", np.asarray(op["greedy_gain_critic_full"]))
        print("   gain true (full)\n", np.asarray(op["greedy_gain_true_full"]))
        if "monte_carlo" in op:
            mc = op["monte_carlo"]
            print("   MC value / lyapunov / critic", np.round(mc["value_mc"], 3), np.round(mc["value_true"], 3), np.round(mc["value_critic"], 3))
        if "fixed_point" in op:
            fp = op["fixed_point"]
            ff = np.asarray(fp["feedforward"])
            print("   fixed point: ff every", fp["steps"][1], "steps:", ff[::4].round(1).tolist(), "clipped last q", fp["clipped_fraction_last_quarter"])


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("preset")
    ap.add_argument("suite")
    ap.add_argument("seed", type=int)
    ap.add_argument("--mc", type=int, default=0)
    ap.add_argument("--fixed", type=int, default=0)
    ap.add_argument("--steps", type=str, default="")
    ap.add_argument("--out", type=str, default="")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    ov = [(k, parse_value(v)) for k, v in (o.split("=", 1) for o in a.overrides)]
    steps = [int(s) for s in a.steps.split(",")] if a.steps else None
    show(run(a.preset, a.suite, a.seed, ov, a.mc, a.fixed, steps, a.out or None))
