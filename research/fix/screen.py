"""Screen a learner on a suite: one JSON per seed under research/fix/out/.

    python research/fix/screen.py [--suite S] [--steps N,...] [--fixed N] [--backend B] LABEL SEEDS PRESET [key=value ...]
SEEDS: '0-2' or '0,3,5'.  Suite: --suite conflict (default) | paper (the paper's schedule; --steps 3000: task 1 alone).
PRESET 'u0': the PD alone (deterministic).  The learners of round 8 are presets now (D33): lifelong-rbf
(the pinned e-e block and the target at zero error), lifelong-rbf-e0 (the target alone),
lifelong-rbf-paper-learner (neither), stable / stable-d33; or any preset with critic.ee_block=u0,
actor.target=greedy-at-zero-error overrides.  Options go before LABEL.
"""
import argparse
import json
import os
import time
import warnings

import numpy as np

from lhl_mujoco.runs.record import jsonable
from lhl_mujoco.runs.spec import RunSpec, run_spec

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


def run_one(label, seed, preset, overrides, suite, fixed, steps=None, backend="numba"):
    kw = {"suite": suite} if suite != "paper" else {}
    if steps:
        kw["steps"] = tuple(steps)
    learner = preset != "u0"
    spec = RunSpec(label, preset, seed=seed, overrides=tuple(overrides), backend=backend, cost_preset="" if learner else "lifelong-rbf",
                   diagnose_every=100 if learner else 0, diagnose_fixed_point=fixed, **kw)
    t = time.perf_counter()
    rec = run_spec(spec)
    diag = rec.meta.get("diagnostics")
    res = {"label": label, "seed": seed, "preset": preset, "overrides": overrides, "suite": suite, "backend": backend,
           "diverged_at": rec.diverged_at, "wall_s": time.perf_counter() - t, "tails": tails(rec), "rms": rms(rec),
           "frozen_blocks": frozen_error(rec), "diagnostics": diag}
    if diag is not None:
        res["samples"] = diag.pop("samples")
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("label")
    ap.add_argument("seeds")
    ap.add_argument("preset")
    ap.add_argument("--suite", default="conflict")
    ap.add_argument("--fixed", type=int, default=0)
    ap.add_argument("--backend", default="numba")
    ap.add_argument("--steps", default="", help="e.g. 3000 (the paper's task 1 alone) or 3000,3000,4000")
    ap.add_argument("rest", nargs="*")
    a = ap.parse_args()
    ov = [(k, value(v)) for k, v in (r.split("=", 1) for r in a.rest)]
    os.makedirs(OUT, exist_ok=True)
    for s in seeds_of(a.seeds):
        path = os.path.join(OUT, f"{a.suite}__{a.label}__{s}.json")
        if os.path.exists(path):
            continue
        r = run_one(a.label, s, a.preset, ov, a.suite, a.fixed, [int(v) for v in a.steps.split(",")] if a.steps else None, a.backend)
        with open(path, "w") as f:
            json.dump(jsonable(r), f)
        ops = r["diagnostics"]["operating_points"] if r["diagnostics"] else []
        ff = [np.round(op.get("feedforward", [np.nan]), 1).tolist() for op in ops]
        gk = [np.round(np.diag(np.asarray(op.get("greedy_gain_critic", np.full((2, 2), np.nan)))), 0).tolist() for op in ops]
        cf = [round(op.get("clipped_fraction") or -1, 2) for op in ops]
        print(f"{a.label} seed {s}: tails {np.round(r['tails'], 3).tolist()} ff {ff} gain_c {gk} clip {cf} ({r['wall_s']:.0f} s)", flush=True)
