"""Round 6: markdown rows from arms.py outputs: task RMS mean ± sd (n), tails, seeds improved over u0, diverged.

    python docs/science/arms/summ6.py docs/science/arms/out/three_C.json ...
"""
import json
import sys

import numpy as np

for path in sys.argv[1:]:
    d = json.load(open(path))
    by = {}
    for r in d["rows"]:
        by.setdefault(r["label"], {})[r["seed"]] = r
    u0 = by["u0"]
    ov = {k: v for k, v in d["overrides"] if k in ("kp", "kd", "noise_std") or k.startswith("actor.learn")}
    for lab, rows in by.items():
        seeds = sorted(rows)
        R = np.array([rows[s]["rms"] for s in seeds])
        T = np.array([rows[s]["tail"] for s in seeds])
        n = len(seeds)
        cells = [f"{m:.4f} ± {sd:.4f}" for m, sd in zip(R.mean(0), R.std(0, ddof=1))]
        imp = ["—"] * R.shape[1] if lab == "u0" else [f"{sum(rows[s]['rms'][i] < u0[s]['rms'][i] for s in seeds)}/{n}" for i in range(R.shape[1])]
        div = sum(rows[s]["diverged"] for s in seeds)
        print(f"| {path.split('/')[-1]} {ov} | {lab} | {n} | " + " | ".join(cells) + " | " + " / ".join(f"{t:.3f}" for t in T.mean(0))
              + " | " + ", ".join(imp) + f" | {div}/{n} |")
