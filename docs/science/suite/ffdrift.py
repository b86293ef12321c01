"""Actor forgetting per seed: mean feed-forward over the last period of task 1 vs over task 3's first period
after the blend (window 600 = one 6 s period, skip 300).  python docs/science/suite/ffdrift.py OUTDIR"""
import sys
from pathlib import Path

import numpy as np

from lhl_mujoco.analysis.continual import continual_metrics
from lhl_mujoco.runs.record import Record

rows = {}
for p in sorted(Path(sys.argv[1]).glob("*.npz")):
    r = Record.load_npz(p)
    if r.feedforward is None or np.all(np.isnan(r.feedforward)):
        continue
    m = continual_metrics(r, window=600, skip=300)
    b2 = r.task_bounds[1]
    ff2 = np.nanmean(r.feedforward[b2[1] - 600:b2[1]], axis=0)
    rows.setdefault(r.label, []).append((r.seed, m["ff_drift"], m["ff_end"], ff2.tolist(), m["ff_recall"], r.diverged_at))
for label, v in rows.items():
    v.sort()
    d = [x[1] for x in v if x[1] is not None]
    print(f"{label:44s} n {len(v)} ff_drift mean {np.mean(d):5.1f} sd {np.std(d, ddof=1) if len(d) > 1 else 0:5.1f} "
          f"min {np.min(d):5.1f} max {np.max(d):5.1f}")
    for s, dr, fe, f2, fr, dv in v:
        print(f"    s{s} drift {dr if dr is None else round(dr, 1)} ff_end {np.round(fe, 1) if fe else None} "
              f"ff_task2 {np.round(f2, 1)} ff_recall {np.round(fr, 1) if fr else None} div {dv}")
