"""Per row of a suite study, the learned feed-forward at each task's end against the holding torque, the
clipped fraction of the last quarter and the noise-free tails (mean over seeds), from RUN_DIR/metrics.json
(issue 17, science-notes round 15).

    python research/fix/ff_points.py RUN_DIR [ROW_SUBSTRING]
"""
import json
import sys
from collections import defaultdict

import numpy as np

m = json.load(open(sys.argv[1] + "/metrics.json"))
want = sys.argv[2] if len(sys.argv) > 2 else ""
rows = defaultdict(list)
for r in m["runs"]:
    if want in r["label"] and r.get("operating_points"):
        rows[r["label"]].append(r)
for lab, runs in rows.items():
    ops = [r["operating_points"] for r in runs]
    n = len(ops[0])
    ff = np.array([[o[i]["feedforward"] for i in range(n)] for o in ops])  # seeds x tasks x m
    hold = np.array(ops[0][i]["holding_torque"] for i in range(n)) if False else np.array([ops[0][i]["holding_torque"] for i in range(n)])
    cl = np.array([[o[i]["clipped_fraction"] for i in range(n)] for o in ops], float)
    tails = np.array([[t["final_rms_error"] for t in r["tasks"]] for r in runs])
    print(f"{lab} (n={len(runs)})")
    for i in range(n):
        rel = (ff[:, i] - hold[i]) / np.abs(hold[i]) * 100
        print(f"  task {i + 1}: ff ({ff[:, i, 0].mean():.2f}, {ff[:, i, 1].mean():.2f}) vs ({hold[i][0]:.2f}, {hold[i][1]:.2f}) "
              f"[{rel[:, 0].mean():+.1f} / {rel[:, 1].mean():+.1f} %]; clipped {cl[:, i].mean():.2f}; tail {tails[:, i].mean():.3f}")
