"""The lifelong-conflict study on a suite, one process, seeds outer (docs/lifelong-suite.md).

usage: python docs/science/suite/study.py SUITE SEEDS OUTDIR [ROW ...]  (ROW: preset[,preset...] or one preset+key=value+...)
Writes OUTDIR/<label>_s<seed>.npz per run (skips runs already there) and prints one line per run;
summarise with docs/science/suite/summarize.py OUTDIR."""
import ast
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from lhl_mujoco.analysis.continual import continual_metrics
from lhl_mujoco.core.presets_lifelong import LIFELONG_CONFLICT_ROWS
from lhl_mujoco.runs.spec import RunSpec, run_spec

warnings.simplefilter("ignore", RuntimeWarning)


def main():
    suite, out = sys.argv[1], Path(sys.argv[3])
    seeds = [int(s) for s in sys.argv[2].split(",")] if "-" not in sys.argv[2] else list(range(int(sys.argv[2].split("-")[0]), int(sys.argv[2].split("-")[1]) + 1))
    rows = [r for a in sys.argv[4:] for r in (a.split(",") if "+" not in a else [a])] or ["u0", *LIFELONG_CONFLICT_ROWS]
    out.mkdir(parents=True, exist_ok=True)
    for s in seeds:
        for ctrl in rows:
            path = out / f"{ctrl}_s{s}.npz"
            if path.exists():
                continue
            t0 = time.time()
            # a row is a preset name, optionally with overrides: preset+key=value+key=value (value a Python literal)
            name, *ovs = ctrl.split("+")
            ov = tuple((k, ast.literal_eval(v)) for k, v in (o.split("=", 1) for o in ovs))
            rec = run_spec(RunSpec(label=ctrl, controller=name, seed=s, overrides=ov, cost_preset="lifelong-conflict", suite=suite))
            rec.save_npz(path)
            m = continual_metrics(rec)
            print(f"{ctrl:44s} s{s} rms {m['rms_t1']} {m['rms_t2']} {m['rms_t3']} ret {m['return_rms']} fgt {m['forgetting']} "
                  f"ff_end {np.round(m['ff_end'], 1) if m['ff_end'] else None} ff_rec {np.round(m['ff_recall'], 1) if m['ff_recall'] else None} "
                  f"div {rec.diverged_at} {rec.meta.get('backend')} {time.time() - t0:.0f}s", flush=True)


main()
