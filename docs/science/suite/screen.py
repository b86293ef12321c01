"""Mean per-row measures of a study.py directory (screens: no pairing, no sd): python docs/science/suite/screen.py OUTDIR"""
import sys
from pathlib import Path

import numpy as np

from lhl_mujoco.analysis.continual import continual_metrics
from lhl_mujoco.runs.record import Record

rows = {}
for p in sorted(Path(sys.argv[1]).glob("*.npz")):
    r = Record.load_npz(p)
    rows.setdefault(r.label, {})[r.seed] = continual_metrics(r)
keys = ["rms_t1", "rms_t2", "rms_t3", "return_rms", "recall_rms", "ff_drift", "total_cost", "cost_t3"]
for lab in sorted(rows):
    d = rows[lab]
    vals = [np.mean([d[s][k] if d[s][k] is not None else np.nan for s in sorted(d)]) for k in keys]
    print(f"{lab} n{len(d)} seeds {sorted(d)} " + " ".join(f"{k}={v:.3f}" if v < 10 else f"{k}={v:.0f}" for k, v in zip(keys, vals)))
