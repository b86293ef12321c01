"""Each learner's noise-free tail (RMS ||e|| over a task's last 1000 steps) against u0's, from a study's metrics.json.

    python research/diagnostic/tails.py docs/results/suite_conflict/metrics.json
"""
import collections
import json
import sys

import numpy as np

m = json.load(open(sys.argv[1]))
tails, rms = collections.defaultdict(list), collections.defaultdict(list)
for r in m["runs"]:
    if r.get("diverged_at") is None:
        tails[r["label"]].append([t["final_rms_error"] for t in r["tasks"]])
        rms[r["label"]].append([t["rms_error"] for t in r["tasks"]])
u0 = next(k for k in tails if k.startswith("u0"))
U, UR = np.array(tails[u0][0]), np.array(rms[u0][0])
print(f"{u0}: tail {np.round(U, 3).tolist()}, task RMS {np.round(UR, 3).tolist()}")
for lab in tails:
    if lab.startswith(("u0", "computed-torque", "lq")):
        continue
    T, R = np.array(tails[lab]), np.array(rms[lab])
    print(f"{lab} (n = {len(T)}): tail {' / '.join(f'{a:.3f} ± {b:.3f}' for a, b in zip(T.mean(0), T.std(0, ddof=1)))}, "
          f"seeds with a tail below u0's {'/'.join(str(int(v)) for v in (T < U).sum(0))}; "
          f"seeds with a task RMS below u0's {'/'.join(str(int(v)) for v in (R < UR).sum(0))}")
