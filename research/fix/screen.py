"""Screen a prototype learner on a suite: one JSON per seed under research/fix/out/.

    python research/fix/screen.py LABEL SEEDS PRESET [ee=model] [target=e0] [key=value ...]
SEEDS: '0-2' or '0,3,5'.  Suite: --suite conflict (default) | paper (the paper's schedule; --steps 3000: task 1 alone).
PRESET 'u0': the PD alone (deterministic).  Options go before LABEL.
"""
import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from learners import FixLHL, copy_fix  # noqa: E402

from lhl_mujoco.core.presets import get_preset  # noqa: E402
from lhl_mujoco.runs.diagnostics import Diagnoser  # noqa: E402
from lhl_mujoco.runs.record import jsonable  # noqa: E402
from lhl_mujoco.runs.rollout import rollout  # noqa: E402
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant  # noqa: E402
from lhl_mujoco.runs.suites import get_suite  # noqa: E402

warnings.simplefilter("ignore")
OUT = os.path.join(os.path.dirname(__file__), "out")


def seeds_of(s):
    if "-" in s:
        a, b = s.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(v) for v in s.split(",")]


def value(v):
    try:
        return json.loads(v)
    except json.JSONDecodeError:
        return v


def tails(rec, window=1000):
    e = rec.x[:-1] - rec.xd[:-1]
    return [float(np.sqrt(np.mean(np.sum(e[max(a, b - window):b] ** 2, axis=1)))) for a, b in rec.task_bounds]


def rms(rec):
    e = rec.x[:-1] - rec.xd[:-1]
    return [float(np.sqrt(np.mean(np.sum(e[a:b] ** 2, axis=1)))) for a, b in rec.task_bounds]


def frozen_error(rec, quarter_len=250):
    """RMS ||e|| per 250-step block over each task's [1000, 2000) window: the climb-back measure."""
    e = rec.x[:-1] - rec.xd[:-1]
    out = []
    for a, b in rec.task_bounds:
        out.append([float(np.sqrt(np.mean(np.sum(e[a + s:a + s + quarter_len] ** 2, axis=1)))) for s in range(1000, min(3000, b - a), quarter_len)])
    return out


def run_one(label, seed, preset, opts, overrides, suite, fixed, steps=None):
    kw = {"suite": suite} if suite != "paper" else {}
    if steps:
        kw["steps"] = tuple(steps)
    spec = RunSpec(label, preset, seed=seed, overrides=tuple(overrides), backend="numpy", **kw)
    sched = spec.schedule()
    plant = make_plant(spec)
    if preset == "u0":
        ctrl = make_controller(spec, plant, sched)
        diag = None
    else:
        cfg = get_preset(preset).replace(**dict(overrides))
        ctrl = FixLHL(cfg, plant.n, plant.m, plant.input_matrix, seed, **opts)
        points = get_suite(suite).points if suite != "paper" else None
        diag = Diagnoser(sched, make_plant(spec), cfg, points=points, fixed_point_steps=fixed, copy_controller=copy_fix)
    t = time.perf_counter()
    rec = rollout(plant, ctrl, sched, np.array(spec.x0), seed=seed, callback_route=True, diagnose=diag,
                  divergence_state=1e3)
    res = {"label": label, "seed": seed, "preset": preset, "opts": opts, "overrides": overrides, "suite": suite,
           "diverged_at": rec.diverged_at, "wall_s": time.perf_counter() - t, "tails": tails(rec), "rms": rms(rec),
           "frozen_blocks": frozen_error(rec), "diagnostics": rec.meta.get("diagnostics")}
    if diag is not None:
        res["samples"] = res["diagnostics"].pop("samples")
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("label")
    ap.add_argument("seeds")
    ap.add_argument("preset")
    ap.add_argument("--suite", default="conflict")
    ap.add_argument("--fixed", type=int, default=0)
    ap.add_argument("--steps", default="", help="e.g. 3000 (the paper's task 1 alone) or 3000,3000,4000")
    ap.add_argument("rest", nargs="*")
    a = ap.parse_args()
    opts, ov = {}, []
    for r in a.rest:
        k, v = r.split("=", 1)
        if k in ("ee", "target"):
            opts[k] = v
        else:
            ov.append((k, value(v)))
    os.makedirs(OUT, exist_ok=True)
    for s in seeds_of(a.seeds):
        path = os.path.join(OUT, f"{a.suite}__{a.label}__{s}.json")
        if os.path.exists(path):
            continue
        r = run_one(a.label, s, a.preset, opts, ov, a.suite, a.fixed, [int(v) for v in a.steps.split(",")] if a.steps else None)
        with open(path, "w") as f:
            json.dump(jsonable(r), f)
        ops = r["diagnostics"]["operating_points"] if r["diagnostics"] else []
        ff = [np.round(op.get("feedforward", [np.nan]), 1).tolist() for op in ops]
        gk = [np.round(np.diag(np.asarray(op.get("greedy_gain_critic", np.full((2, 2), np.nan)))), 0).tolist() for op in ops]
        cf = [round(op.get("clipped_fraction") or -1, 2) for op in ops]
        print(f"{a.label} seed {s}: tails {np.round(r['tails'], 3).tolist()} ff {ff} gain_c {gk} clip {cf} ({r['wall_s']:.0f} s)", flush=True)
