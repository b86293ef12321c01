"""The forgetting figure (analysis/figures/continual.plot_forgetting) of a directory of records: one
written by screen.py, or the rollouts/ that ``lhl-mujoco reproduce`` keeps while it runs (copied aside
before the run completes and removes them).

    python research/continual/figure.py OUTDIR PNG [suite=NAME] [ROW ...]

ROW: the labels to draw (default every row on given switches); mean ± sd over the seeds found. The fresh
learners (screen.py's ``__fresh`` files, or a record with ``meta['segment']``) are left out.
"""
from __future__ import annotations

import sys
from pathlib import Path

from lhl_mujoco.analysis.figures.continual import plot_forgetting
from lhl_mujoco.runs.record import Record


def main(argv):
    out, png, rows = Path(argv[0]), argv[1], [a for a in argv[2:] if not a.startswith("suite=")]
    named = next((a.split("=", 1)[1] for a in argv[2:] if a.startswith("suite=")), "")
    recs = [Record.load_npz(p) for p in sorted(out.glob("*.npz")) if "__fresh" not in p.name]
    recs = [r for r in recs if (r.meta or {}).get("segment") is None]
    recs = [r for r in recs if (r.label in rows if rows else "-detect-" not in r.label)]
    seeds = sorted({r.seed for r in recs})
    suite = named or (recs[0].meta or {}).get("suite", "")
    plot_forgetting(recs, png, subtitle=f"suite {suite}, seeds {','.join(map(str, seeds))}")
    print(png)


if __name__ == "__main__":
    main(sys.argv[1:])
