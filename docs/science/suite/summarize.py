"""Summarise a study directory of study.py: python docs/science/suite/summarize.py OUTDIR [METHOD [BASELINE,...]]"""
import sys
from pathlib import Path

from lhl_mujoco.analysis.continual import continual_markdown, continual_summary
from lhl_mujoco.runs.record import Record

out = Path(sys.argv[1])
method = sys.argv[2] if len(sys.argv) > 2 else "lifelong-conflict"
base = sys.argv[3].split(",") if len(sys.argv) > 3 else ["lifelong-conflict-no-lhl", "lifelong-conflict-hybrid-only", "u0"]
recs = [Record.load_npz(p) for p in sorted(out.glob("*.npz"))]
seeds_of = {}
for r in recs:
    seeds_of.setdefault(r.label, set()).add(r.seed)
common = set.intersection(*seeds_of.values())
recs = [r for r in recs if r.seed in common]  # complete seeds only
print(f"seeds {sorted(common)}")
print(continual_markdown(continual_summary(recs, method, base)))
