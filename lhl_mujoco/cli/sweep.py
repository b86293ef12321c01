"""``lhl-mujoco sweep SWEEP.toml``: a grid of seeds x presets x overrides x scenarios, resumable."""
from __future__ import annotations

import sys
from pathlib import Path

from lhl_mujoco.analysis.sweep import run_sweep
from lhl_mujoco.cli._common import workers_arg
from lhl_mujoco.runs.studies import default_workers
from lhl_mujoco.runs.sweep import load_sweep


def add_parser(sub) -> None:
    sw = sub.add_parser("sweep", help="run a grid of seeds x presets x config overrides x scenarios (resumable)")
    sw.add_argument("sweep", help="the sweep file (TOML; see examples/sweep.toml)")
    sw.add_argument("--out", default=None, help="sweep directory (default: runs/sweep-NAME); a rerun skips finished runs")
    sw.add_argument("--engine", choices=("local", "ray"), default="local",
                    help="local process pool (default) or Ray, for a cluster (pip install 'lhl-mujoco[ray]')")
    sw.add_argument("--address", default=None, help="with --engine ray: a running cluster, 'auto' or HOST:PORT (default: start a local Ray)")
    sw.add_argument("--workers", type=workers_arg, default=None, help="worker processes, or CPUs of a local Ray (default: CPU count, at most 8)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(handler=run)


def run(args) -> int:
    spec, _ = load_sweep(args.sweep)
    out = Path(args.out or f"runs/sweep-{spec.name}")
    workers = args.workers or default_workers()
    res = run_sweep(args.sweep, out, engine=args.engine, workers=workers, address=args.address, progress=not args.quiet)
    m = res["metrics"]
    print(f"sweep {spec.name}: {res['ran']} runs now, {res['skipped']} already done, {m['n_done']}/{m['n_runs']} in {out} "
          f"({m['wall_s']:.1f} s, engine {args.engine}, workers {workers})")
    for c in m["cells"].values():
        r = c.get("last_task_rms_reduction")
        ax = ", ".join(f"{k}={v}" for k, v in c["axes"].items())
        meth = c["roles"].get("method") or {}
        if r and r["mean"] is not None:
            line = f"  {ax}: task-{r['task']} RMS reduction {r['mean']:+.1f} ± {r['sd']:.1f} % (n = {r['n']}, {r['n_improved']} improved)"
        elif meth and meth["tasks"][-1]["rms_error"]["mean"] is not None:
            s = meth["tasks"][-1]["rms_error"]
            line = f"  {ax}: last-task RMS {s['mean']:.3f} ± {s['sd']:.3f} (n = {s['n']})"
        else:
            line = f"  {ax}: n/a"
        tail = meth["tasks"][-1]["final_rms_error"] if meth else None
        if tail and tail["mean"] is not None:
            line += f"; tail {tail['mean']:.3f}"
        w = meth.get("feedforward_within_all")
        if w:
            line += f"; feed-forward within 10 % at every point on {w['n_within']}/{w['n']} seeds"
        print(line)
    print(f"wrote {out}/results.csv, metrics.json" + (", sweep_heatmap.png" if m.get("figure") else ""))
    if res["lost"]:
        names = "; ".join(f"{u['role']} seed {u['seed']} ({u['why']})" for u in res["lost"][:4])
        print(f"lhl-mujoco: error: {len(res['lost'])} runs were lost with their worker ({names}); "
              f"every other run is kept: rerun the same command to run only those", file=sys.stderr)
        return 1
    return 0
