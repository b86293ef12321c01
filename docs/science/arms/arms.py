"""Round 6 (issue 13, "any arm"): a scenario's `stable` against u0 alone, per seed and task.

    python docs/science/arms/arms.py SCENARIO.toml SEEDS OUT.json [key=value ...]

SEEDS "0-4" or "0,3".  Extra key=value pairs override the scenario's controller (Python literals),
e.g. kp=30.0 kd=6.0.  Runs sequentially (one process), writes per seed: task RMS ||e||, task
tail RMS (last 1000 steps), RMS per 1000-step window, diverged,
final feed-forward; prints a summary.
"""
import ast
import json
import sys
import time

import numpy as np

from lhl_mujoco.analysis.metrics import task_metrics
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.spec import run_spec


def seeds_of(s):
    if "-" in s:
        a, b = s.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(v) for v in s.split(",")]


def main():
    path, seeds, out = sys.argv[1], seeds_of(sys.argv[2]), sys.argv[3]
    extra = {}
    for kv in sys.argv[4:]:
        k, v = kv.split("=", 1)
        extra[k] = ast.literal_eval(v)
    sc = load_scenario(path)
    if extra:
        ov = dict(sc["overrides"])
        ov.update(extra)
        sc["overrides"] = tuple(sorted(ov.items()))
    specs, _ = scenario_specs(sc, seeds)
    rows = []
    for spec in specs:
        t0 = time.perf_counter()
        rec = run_spec(spec)
        m = task_metrics(rec)
        row = {"label": spec.label, "seed": spec.seed, "rms": [t["rms_error"] for t in m],
               "tail": [t["final_rms_error"] for t in m], "diverged": any(t["diverged"] for t in m),
               "diverged_at": rec.diverged_at, "ff": rec.meta.get("final_feedforward"), "wall_s": time.perf_counter() - t0,
               "win": [float(np.sqrt(np.mean(np.sum(rec.e[a:a + 1000] ** 2, 1)))) for a in range(0, rec.valid_steps - 999, 1000)]}
        rows.append(row)
        print(spec.label, spec.seed, np.round(row["rms"], 4), "win", np.round(row["win"], 3), "div" if row["diverged"] else "", f"{row['wall_s']:.1f}s", flush=True)
        json.dump({"scenario": path, "overrides": sc["overrides"], "seeds": seeds, "rows": rows}, open(out, "w"), indent=1)
    by = {}
    for r in rows:
        by.setdefault(r["label"], {})[r["seed"]] = r
    u0 = by.get("u0", {})
    for lab, d in by.items():
        R = np.array([d[s]["rms"] for s in sorted(d)], float)
        print(lab, "RMS per task mean", np.round(np.nanmean(R, 0), 4), "sd", np.round(np.nanstd(R, 0, ddof=1) if len(R) > 1 else 0 * R[0], 4),
              "diverged", sum(d[s]["diverged"] for s in d), "/", len(d))
        if lab != "u0" and u0:
            better = [[d[s]["rms"][i] < u0[s]["rms"][i] for s in sorted(d) if s in u0] for i in range(R.shape[1])]
            print("   seeds improved per task", [f"{sum(b)}/{len(b)}" for b in better])


if __name__ == "__main__":
    main()
