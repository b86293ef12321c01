"""Which learner should `lhl-mujoco arm` write?  `stable` against `lifelong-rbf` (D34) on each arm's conflict suite.

For each arm, `lhl-mujoco arm ARM --preset P` writes the scenario (the arm's two operating points,
u0's gains by the D29 rule, the probing noise scaled like the inertia; for `lifelong-rbf` the actor's
RBF lattice laid over the points, cli/arm.rbf_lattice), and `lhl-mujoco run` runs it with its no-LHL
row and u0, without figures or video, into OUT/ARM-P/.  The table compares each learner with u0 on the
same seeds: per task the mean task RMS ||e|| and noise-free tail (RMS over the last 1000 steps, after
the probing noise), the seeds below u0 on each, and the seeds below u0 in every task on both ("wins").

    python research/arms/learner.py --seeds 0-9 --out /tmp/arms-learner          # every arm, both learners
    python research/arms/learner.py heavy-tip jaco --preset lifelong-rbf --seeds 0-2
    python research/arms/learner.py --table --out /tmp/arms-learner              # the table from the stored runs
    python research/arms/learner.py paper --preset lifelong-rbf --velocity --seeds 0-9   # with D39's block forced on
    python research/arms/learner.py paper --preset lifelong-rbf --velocity --actor average_last=0.6 --suffix=-period
    python research/arms/learner.py paper --preset lifelong-rbf --settle 0 --suffix=-settle0   # the task layout before D41
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from lhl_mujoco.analysis.diagnostics import feedforward_within

ROOT = Path(__file__).resolve().parents[2]
ARMS = {  # key: model as `lhl-mujoco arm` takes it
    "paper": "paper",
    "heavy-tip": "two_link_arm_heavy_tip",
    "yaw-pitch": str(ROOT / "tests" / "data" / "yaw_pitch_arm.xml"),
    "three-link": "three_link_arm",
    "jaco": "jaco",
}
PRESETS = ("stable", "lifelong-rbf")


def force_velocity(scen: Path) -> None:
    """Give the scenario's RBF actor the velocity block of D39 (cli/arm.velocity_block at its points and
    lattice) where `lhl-mujoco arm` did not (an arm without friction loss), to check what it costs there."""
    from lhl_mujoco.cli.arm import velocity_block
    from lhl_mujoco.runs.scenario import load_scenario

    text = scen.read_text()
    if "velocity_features = " in text:
        return
    sc = load_scenario(scen)
    a = sc.config.actor
    pts = np.array([sc.tasks[0]["offset"], sc.tasks[1]["offset"]], float)
    v0, scale = velocity_block(pts, (a.rbf_grid, a.rbf_range, a.rbf_width))
    line = f"velocity_features = [{v0!r}, {scale!r}]   # D39's block, forced on (research/arms/learner.py --velocity)"
    scen.write_text(re.sub(r"^(\[controller\.actor\].*)$", lambda m: m.group(1) + "\n" + line, text, count=1, flags=re.M))


def set_actor(scen: Path, keys) -> None:
    """Write ``KEY=VALUE`` pairs (TOML values) under the scenario's [controller.actor]."""
    lines = "".join(f"\n{k.strip()} = {v.strip()}   # research/arms/learner.py --actor" for k, v in (kv.split("=", 1) for kv in keys))
    text = scen.read_text()
    scen.write_text(re.sub(r"^(\[controller\.actor\].*)$", lambda m: m.group(1) + lines, text, count=1, flags=re.M))


def run(arms, presets, seeds: str, workers: int, out: Path, velocity: bool = False, actor=(), suffix: str = "",
        settle: int | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    log = out / "runs.json"
    info = json.loads(log.read_text()) if log.is_file() else {}
    for arm in arms:
        for preset in presets:
            key = f"{arm}-{preset}" + ("-velocity" if velocity else "") + suffix
            scen = out / f"{key}.toml"
            subprocess.run(["lhl-mujoco", "arm", ARMS[arm], "--preset", preset, "--scenario", str(scen), "--force"]
                           + ([] if settle is None else ["--settle", str(settle)]), check=True, stdout=subprocess.DEVNULL)
            if velocity:
                force_velocity(scen)
            if actor:
                set_actor(scen, actor)
            cmd = ["lhl-mujoco", "run", str(scen), "--seeds", seeds, "--workers", str(workers), "--no-video", "--no-figures",
                   "--quiet", "--out", str(out / key), "--overwrite"]
            load0, t0 = os.getloadavg(), time.time()
            print(" ".join(cmd), flush=True)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            info[key] = {"command": " ".join(cmd), "wall_s": round(time.time() - t0), "load_before": [round(v, 2) for v in load0]}
            log.write_text(json.dumps(info, indent=1) + "\n")


def _values(entry, task, key):
    return np.array([np.nan if v is None else v for v in entry["tasks"][task][key]["values"]], float)


def rows(out: Path, key: str) -> list[dict]:
    """One row per learning controller of run ``key``: its means, and its seeds below u0."""
    path = out / key / "metrics.json"
    if not path.is_file():
        return []
    m = json.loads(path.read_text())
    pc = next(iter(m["summary"].values()))["per_controller"]
    u0 = pc["u0"]
    res = []
    for label, st in pc.items():
        if label == "u0":
            continue
        assert st["seeds"] == u0["seeds"]
        n_tasks = len(st["tasks"])
        wins = np.ones(len(st["seeds"]), bool)
        r = {"label": label, "n": len(st["seeds"]), "diverged": st["total"]["n_diverged"]}
        for k, name in (("rms_error", "rms"), ("final_rms_error", "tail")):
            r[name] = []
            for t in range(n_tasks):
                a, b = _values(st, t, k), _values(u0, t, k)
                wins &= a < b
                r[name].append((float(np.nanmean(a)), float(np.nanmean(b)), int((a < b).sum())))
        r["wins"] = int(wins.sum())
        runs = [run for run in m["runs"] if run["label"] == label and run.get("diverged_at") is None]
        ops = [run.get("operating_points") or [] for run in runs]
        if ops and all(ops):  # analysis.diagnostics.feedforward_within over the seeds, per task
            r["ff_within"] = []
            for t in range(min(len(o) for o in ops)):
                within, judged = feedforward_within([o[t]["feedforward"] for o in ops], ops[0][t]["holding_torque"])
                r["ff_within"].append(f"{int(within.sum())}/{len(ops)}" if judged.any() else "n/a")
                if not judged.all() and judged.any():
                    r["ff_within"][-1] += "*"
        res.append(r)
    return res


def table(out: Path, arms, presets) -> str:
    L = ["| arm | row | n | task RMS ‖e‖ per task (u0) | noise-free tail per task (u0) | seeds below u0, RMS / tail per task | "
         "wins (every task, both) | feed-forward within 10 %, per task (* a joint with no gravity not judged) |", "|---|---|---|---|---|---|---|---|"]
    for arm in arms:
        for preset in presets:
            for r in rows(out, f"{arm}-{preset}"):
                rms = " / ".join(f"{a:.4f} ({b:.4f})" for a, b, _ in r["rms"])
                tail = " / ".join(f"{a:.4f} ({b:.4f})" for a, b, _ in r["tail"])
                imp = " / ".join(f"{x[2]},{y[2]}" for x, y in zip(r["rms"], r["tail"]))
                div = f" ({r['diverged']} diverged)" if r["diverged"] else ""
                ff = " / ".join(r.get("ff_within", [])) or "—"
                L.append(f"| {arm} | {r['label']} | {r['n']} | {rms} | {tail} | {imp} | {r['wins']}/{r['n']}{div} | {ff} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("arms", nargs="*", help=f"arms, of {', '.join(ARMS)} (default: all)")
    ap.add_argument("--preset", action="append", choices=PRESETS, help="learners (default: both)")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("runs/arms-learner"))
    ap.add_argument("--table", action="store_true", help="only the table, from the runs in --out")
    ap.add_argument("--velocity", action="store_true",
                    help="lifelong-rbf with D39's velocity block on every arm, also where the arm has no friction loss (key ARM-P-velocity)")
    ap.add_argument("--actor", action="append", default=[], metavar="KEY=VALUE",
                    help="lifelong-rbf: set [controller.actor] KEY to VALUE (TOML) in every scenario; needs --suffix")
    ap.add_argument("--suffix", default="", help="appended to each run's key (ARM-P[-velocity]SUFFIX)")
    ap.add_argument("--settle", type=int, default=None, help="`lhl-mujoco arm --settle STEPS` (D41; default the tool's); needs --suffix")
    args = ap.parse_args(argv)
    if (args.actor or args.settle is not None) and not args.suffix:
        ap.error("--actor and --settle need --suffix (the runs would overwrite the plain ones)")
    bad = [a for a in args.arms if a not in ARMS]
    if bad:
        ap.error(f"unknown arm {bad[0]!r}; choose from {', '.join(ARMS)}")
    arms, presets = args.arms or list(ARMS), tuple(args.preset or PRESETS)
    if args.velocity and presets != ("lifelong-rbf",):
        ap.error("--velocity needs --preset lifelong-rbf")
    if not args.table:
        run(arms, presets, args.seeds, args.workers, args.out, velocity=args.velocity, actor=args.actor, suffix=args.suffix,
            settle=args.settle)
    print(table(args.out, arms, tuple(p + ("-velocity" if args.velocity else "") + args.suffix for p in presets)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
