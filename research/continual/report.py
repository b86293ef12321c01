"""The continual-learning tables of a directory written by screen.py.

    python research/continual/report.py OUTDIR [BASELINE]

BASELINE: the row every other is paired with (default lifelong-cl-hybrid-only, or the first row
ending in -hybrid-only); rows with a switch detector are also paired with the same row on given
switches.
"""
from __future__ import annotations

import sys
from pathlib import Path

from lhl_mujoco.analysis.continual import suite_markdown, suite_summary
from lhl_mujoco.core.presets_lifelong import SWITCH_SUFFIXES
from lhl_mujoco.runs.record import Record


def main(argv):
    out = Path(argv[0])
    recs, fresh = [], []
    for p in sorted(out.glob("*.npz")):
        r = Record.load_npz(p)
        (fresh if "__fresh" in p.name else recs).append(r)
    labels = sorted({r.label for r in recs})
    base = argv[1] if len(argv) > 1 else next((lab for lab in labels if lab == "lifelong-cl-hybrid-only"),
                                               next((lab for lab in labels if lab.endswith("-hybrid-only")), None))
    given_of = {}
    for lab in labels:
        for suf in SWITCH_SUFFIXES.values():
            if suf and suf in lab:
                g = lab.replace(suf, "")
                if g in labels:
                    given_of[lab] = g
    suite = (recs[0].meta or {}).get("suite", "") if recs else ""
    print(suite_markdown(suite_summary(recs, fresh, base, given_of), suite))


if __name__ == "__main__":
    main(sys.argv[1:])
