"""Screen the continual-learning rows on a revisit suite: one record per (row, seed) and the fresh
learners of each first visit, saved as npz (resumable: a record already there is not re-run).

    python research/continual/screen.py SUITE SEEDS OUTDIR [ROW ...]

ROW: a preset name, optionally with overrides joined by "+"
("lifelong-cl-hybrid-only+actor.rehearsal=2"); default the lifelong-cl family's rows.  FRESH=0 in
the environment skips the fresh learners (no forward transfer for those rows).
Then ``python research/continual/report.py OUTDIR`` prints the tables.
"""
from __future__ import annotations

import ast
import os
import sys
import time
from pathlib import Path

from lhl_mujoco.core.presets_lifelong import LIFELONG_CL_ROWS
from lhl_mujoco.runs.probes import DEFAULT_EVERY
from lhl_mujoco.runs.spec import RunSpec, run_spec
from lhl_mujoco.runs.suites import get_suite


def parse_row(text: str):
    name, *parts = text.split("+")
    ov = []
    for p in parts:
        k, v = p.split("=", 1)
        try:
            v = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            pass
        ov.append((k, v))
    return text, name, tuple(ov)


def seeds_arg(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def main(argv):
    suite, seeds, out = argv[0], seeds_arg(argv[1]), Path(argv[2])
    rows = argv[3:] or list(LIFELONG_CL_ROWS["lifelong-cl"])
    out.mkdir(parents=True, exist_ok=True)
    s = get_suite(suite)
    first_visits = [i for i, r in enumerate(s.revisits) if not r and i > 0]
    for seed in seeds:
        for row in rows:
            label, name, ov = parse_row(row)
            jobs = [(-1, out / f"{label}__s{seed}.npz")]
            if os.environ.get("FRESH", "1") != "0":
                jobs += [(i, out / f"{label}__s{seed}__fresh{i}.npz") for i in first_visits]
            for seg, path in jobs:
                if path.exists():
                    continue
                t = time.time()
                spec = RunSpec(label=label, controller=name, seed=seed, overrides=ov, suite=suite, segment=seg, steps=s.steps,
                               probe_every=DEFAULT_EVERY)
                rec = run_spec(spec)
                rec.meta["suite"] = suite
                rec.save_npz(path)
                print(f"{path.name}: {time.time() - t:.0f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
