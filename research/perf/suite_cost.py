"""What one rollout of a suite study costs, in CPU seconds of one process, and where it goes.

    python research/perf/suite_cost.py [--suite conflict] [--seed 0] [--parts]

Runs each row of ``reproduce lifelong --suite SUITE`` once (seed ``--seed``, the specs the study
builds, numba backend) in this process and prints its CPU time (``time.process_time``: on a shared
machine it counts this process's work, not the wait for a core) and wall time.  With ``--parts``
each row runs again without the continual-learning probes and without the diagnostic, so the
difference is their cost.  An idle estimate of the study on W cores: the sum of the rows' CPU times
times the seeds, divided by W, plus the fresh learners and the report.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time

from lhl_mujoco.runs.spec import run_spec
from lhl_mujoco.runs.studies import build_specs
from lhl_mujoco.runs.suites import SUITES


def timed(spec):
    c0, w0 = time.process_time(), time.perf_counter()
    run_spec(spec)
    return time.process_time() - c0, time.perf_counter() - w0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="conflict")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parts", action="store_true")
    args = ap.parse_args(argv)
    fam = SUITES[args.suite].family
    specs, _ = build_specs("lifelong", [fam], [args.seed], plant="mujoco", backend="numba", suite=args.suite,
                           steps=SUITES[args.suite].steps)
    timed(specs[0])  # compile or load the step, first touches
    print(f"load average at start {os.getloadavg()}")
    head = f"{'row':<40}{'cpu s':>8}{'wall s':>8}" + (f"{'no probes':>11}{'no diag':>9}{'neither':>9}" if args.parts else "")
    print(head)
    total = [0.0, 0.0]
    for s in specs:
        cpu, wall = timed(s)
        total[0] += cpu
        total[1] += wall
        line = f"{s.label:<40}{cpu:>8.2f}{wall:>8.2f}"
        if args.parts:
            parts = [timed(dataclasses.replace(s, **kw))[0] for kw in
                     ({"probe_every": 0}, {"diagnose_every": 0}, {"probe_every": 0, "diagnose_every": 0})]
            line += "".join(f"{p:>{w}.2f}" for p, w in zip(parts, (11, 9, 9)))
        print(line)
    print(f"{'sum over the rows (one seed)':<40}{total[0]:>8.2f}{total[1]:>8.2f}")
    print(f"load average at end {os.getloadavg()}")


if __name__ == "__main__":
    main()
