"""The LSPE factor's refresh rule (D32) against the exact factor every sample, on a study's learner rows.

    python research/perf/lspe_tolerance.py [--suite conflict] [--family lifelong-rbf] [--seeds 0-9]
        [--workers 2] [--tolerance 1] [--out DIR]

Runs the study's rows (those of ``reproduce lifelong``: the suite's family, or the paper schedule's
``stable`` / ``paper`` families without ``--suite``; no context rows, which have no critic) twice on
the same seeds, noise and code: once with ``critic.lspe_tolerance = --tolerance`` (1 = the exact
factor of M_k every sample, the law before D32) and once with the default rule (0 = automatic).
Prints, per row and measure (task RMS error and tail per task, total cost), n, mean +- sd of each,
the difference of the means in units of the seed-to-seed sd (the mean of the two sds), and the
paired per-seed difference.  With ``--out`` each variant's rollouts are kept there (a rerun
resumes) and the table is written to ``DIR/table.md``.  ``--default-run RUN`` reads the default
rule's per-run metrics from the metrics.json of a finished ``lhl-mujoco reproduce lifelong`` run of
the same code, suite and seeds (the same task_metrics / total_metrics), so they are not run twice.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from lhl_mujoco.analysis.metrics import task_metrics, total_metrics
from lhl_mujoco.cli._common import open_run
from lhl_mujoco.runs.studies import RolloutStore, run_study
from lhl_mujoco.runs.suites import SUITES

MEASURES = ("rms_error", "final_rms_error")


def seeds_of(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    if "," in text:
        return [int(s) for s in text.split(",")]
    return list(range(int(text)))


def rows_of(records) -> dict:
    """{label: {seed: {measure key: value}}} for the learner rows."""
    out: dict = {}
    for r in records:
        per = task_metrics(r)
        vals = {f"task {i + 1} {m}": t[m] for i, t in enumerate(per) for m in MEASURES}
        vals["total cost"] = total_metrics(r)["cost"]
        out.setdefault(r.label, {})[int(r.seed)] = vals
    return out


def run_variant(tol: float, args, seeds) -> dict:
    kw = dict(plant="mujoco", backend="numba", context=False)
    if args.suite:
        kw.update(suite=args.suite, steps=SUITES[args.suite].steps)
    fams = args.family.split(",") if args.family else ([SUITES[args.suite].family] if args.suite else ["stable", "paper"])
    if tol:
        kw["overrides"] = (("critic.lspe_tolerance", float(tol)),)
    t0 = time.perf_counter()
    if not tol and args.default_run:  # the per-run metrics of a finished reproduce run (metrics.json)
        import json

        from lhl_mujoco.runs.studies import build_specs

        specs, _ = build_specs("lifelong", fams, seeds, **kw)
        want = {(s.label, s.seed) for s in specs}
        runs = [r for r in json.loads(Path(args.default_run, "metrics.json").read_text())["runs"]
                if (r["label"], int(r["seed"])) in want]
        assert {(r["label"], int(r["seed"])) for r in runs} == want, "the run lacks some of the rows or seeds"
        assert all(r["backend"] == "numba" for r in runs)
        print(f"tolerance 0: {len(runs)} rollouts' metrics read from {args.default_run}", file=sys.stderr)
        out: dict = {}
        for r in runs:
            vals = {f"task {i + 1} {m}": t[m] for i, t in enumerate(r["tasks"]) for m in MEASURES}
            vals["total cost"] = r["total"]["cost"]
            out.setdefault(r["label"], {})[int(r["seed"])] = vals
        return out
    if args.out:
        rd = open_run(Path(args.out) / f"tolerance-{tol:g}", overwrite=False, video=False, resume=True)
        with rd:
            res = run_study("lifelong", fams, seeds, args.workers, progress=False, store=RolloutStore(rd), **kw)
    else:
        res = run_study("lifelong", fams, seeds, args.workers, progress=False, **kw)
    print(f"tolerance {tol:g}: {len(res.records)} rollouts in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return rows_of(res.records)


def _ms(v):
    return f"{statistics.fmean(v):.4g} ± {statistics.stdev(v):.2g}" if len(v) > 1 else f"{v[0]:.4g}"


def table(before: dict, after: dict, tol: float) -> str:
    lines = [f"| row | measure | n | τ = {tol:g} (exact) | default rule | Δ mean / sd | paired Δ (mean ± sd) | max \\|paired Δ\\| / sd |",
             "|---|---|---|---|---|---|---|---|"]
    worst = (0.0, "")
    for label in before:
        seeds = sorted(set(before[label]) & set(after.get(label, {})))
        for key in before[label][seeds[0]]:
            pairs = [(before[label][s][key], after[label][s][key]) for s in seeds]
            pairs = [(b, a) for b, a in pairs if b is not None and a is not None]
            if len(pairs) < 2:
                continue
            b, a = [p[0] for p in pairs], [p[1] for p in pairs]
            sd = 0.5 * (statistics.stdev(b) + statistics.stdev(a))
            d = [y - x for x, y in pairs]
            z = (statistics.fmean(a) - statistics.fmean(b)) / sd if sd > 0 else 0.0
            zmax = max(abs(v) for v in d) / sd if sd > 0 else 0.0
            if abs(z) > abs(worst[0]):
                worst = (z, f"{label} {key}")
            lines.append(f"| {label} | {key} | {len(pairs)} | {_ms(b)} | {_ms(a)} | {z:+.2f} | "
                         f"{statistics.fmean(d):+.2g} ± {statistics.stdev(d):.2g} | {zmax:.2f} |")
    lines.append(f"\nLargest |Δ mean| / sd: {worst[0]:+.2f} ({worst[1]}).")
    return "\n".join(lines)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="", help="a suite of runs/suites.py (default: the paper's schedule)")
    ap.add_argument("--family", default="", help="preset families, comma-separated (default: the study's)")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tolerance", type=float, default=1.0, help="critic.lspe_tolerance of the 'before' variant")
    ap.add_argument("--out", default="", help="keep the rollouts and the table here")
    ap.add_argument("--default-run", default="", help="a reproduce run directory with the default rule's rollouts")
    args = ap.parse_args(argv)
    seeds = seeds_of(args.seeds)
    before = run_variant(args.tolerance, args, seeds)
    after = run_variant(0.0, args, seeds)
    md = table(before, after, args.tolerance)
    print(md)
    if args.out:
        (Path(args.out) / "table.md").write_text(md + "\n")
    return md


if __name__ == "__main__":
    main()
