"""Issue 19, item 4: does `stable` beat u0 on real arms, with the u0 gains the D29 rule proposes?

Each arm is one `lhl-mujoco run` of a scenario (10 seeds, `stable` and u0 alone), into
docs/results/arms/<arm>/; the table (docs/results/arms/README.md) is built from their metrics.json.
A seed counts as a win when `stable` is below u0 in every task on both the task RMS ||e|| and the
noise-free tail (RMS over the last 1000 steps of each task, after the probing noise); the bar is
>= 8/10 seeds.

    python research/arms/competence.py                      # every arm, then the table (hours on a shared machine)
    python research/arms/competence.py jaco paper --workers 2
    python research/arms/competence.py --table              # only the table, from the stored runs

The scenarios: research/arms/jaco.toml is `lhl-mujoco arm jaco --scenario research/arms/jaco.toml`
as written (the conflict suite at the Jaco's operating points, the rule's gains and noise);
jaco_soft.toml is the same with u0's gains x 0.1 (damping c = 0.05 instead of 0.5); the three-link
and heavy-tip arms are the example scenarios (their gains are the rule's at q = 0); paper_rule.toml
is the paper's arm and schedule with the rule's gains (1000, 200; 50, 10) instead of (100, 20), and
paper_100_20.toml the same with the paper's (100, 20), the softer row.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "results" / "arms"
ARMS = {  # key: (scenario, what)
    "jaco": ("research/arms/jaco.toml", "Kinova Jaco (dm_control, 6 hinges, motors added), conflict suite, rule gains"),
    "jaco-soft": ("research/arms/jaco_soft.toml", "the same, u0's gains x 0.1"),
    "three-link": ("examples/scenario_three_link.toml", "models/three_link_arm.xml, the paper's schedule, rule gains"),
    "heavy-tip": ("examples/scenario_heavy_tip.toml", "models/two_link_arm_heavy_tip.xml, the paper's schedule, rule gains"),
    "paper": ("research/arms/paper_rule.toml", "the paper's arm and schedule, rule gains (1000, 200; 50, 10)"),
    "paper-100-20": ("research/arms/paper_100_20.toml", "the same with the paper's u0 (100, 20): the softer row"),
}
BAR = 8  # seeds out of 10


def run(keys, seeds: str, workers: int) -> None:
    info_path = OUT / "runs.json"
    info = json.loads(info_path.read_text()) if info_path.is_file() else {}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    for key in keys:
        scen, _ = ARMS[key]
        cmd = ["lhl-mujoco", "run", scen, "--seeds", seeds, "--workers", str(workers), "--no-video", "--quiet",
               "--out", str((OUT / key).relative_to(ROOT)), "--overwrite"]
        load0, t0 = os.getloadavg(), time.time()
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, cwd=ROOT, check=True)
        info[key] = {"command": " ".join(cmd), "commit": commit, "wall_s": round(time.time() - t0),
                     "load_before": [round(v, 2) for v in load0], "load_after": [round(v, 2) for v in os.getloadavg()]}
        info_path.write_text(json.dumps(info, indent=1) + "\n")


def _values(entry, task, key):
    return np.array([np.nan if v is None else v for v in entry["tasks"][task][key]["values"]], float)


def row(key: str) -> dict | None:
    path = OUT / key / "metrics.json"
    if not path.is_file():
        return None
    m = json.loads(path.read_text())
    fam = next(iter(m["summary"].values()))
    pc = fam["per_controller"]
    st, u0 = pc["stable"], pc["u0"]
    assert st["seeds"] == u0["seeds"]
    n_tasks = len(st["tasks"])
    out = {"key": key, "n": len(st["seeds"]), "kp": m["configs"]["stable"]["kp"], "kd": m["configs"]["stable"]["kd"],
           "noise": m["configs"]["stable"]["noise_std"], "diverged": st["total"]["n_diverged"]}
    wins = np.ones(len(st["seeds"]), bool)
    for k, name in (("rms_error", "rms"), ("final_rms_error", "tail")):
        out[name] = []
        for t in range(n_tasks):
            a, b = _values(st, t, k), _values(u0, t, k)
            better = a < b
            wins &= better
            out[name].append({"stable": (float(np.nanmean(a)), float(np.nanstd(a, ddof=1)) if len(a) > 1 else 0.0),
                              "u0": float(np.nanmean(b)), "improved": int(better.sum())})
    out["wins"] = int(wins.sum())
    out["win_seeds"] = [s for s, w in zip(st["seeds"], wins) if w]
    return out


def _g(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in (v if isinstance(v, (list, tuple)) else [v])) + ")"


def table() -> str:
    info = json.loads((OUT / "runs.json").read_text()) if (OUT / "runs.json").is_file() else {}
    L = ["| arm | u0 gains kp; kd (noise std) | task RMS ‖e‖: stable (u0) | noise-free tail: stable (u0) | seeds improved, RMS / tail per task | "
         "seeds winning every task on both | ≥ 8/10 |", "|---|---|---|---|---|---|---|"]
    for key in ARMS:
        r = row(key)
        if r is None:
            L.append(f"| {key} | not run | | | | | |")
            continue
        rms = " / ".join(f"{t['stable'][0]:.4f} ({t['u0']:.4f})" for t in r["rms"])
        tail = " / ".join(f"{t['stable'][0]:.4f} ({t['u0']:.4f})" for t in r["tail"])
        imp = " / ".join(f"{a['improved']},{b['improved']}" for a, b in zip(r["rms"], r["tail"]))
        div = f" ({r['diverged']} diverged)" if r["diverged"] else ""
        L.append(f"| {key} | {_g(r['kp'])}; {_g(r['kd'])} ({r['noise']:g}) | {rms} | {tail} | {imp} | {r['wins']}/{r['n']}{div} "
                 f"| {'yes' if r['wins'] >= BAR else '**no**'} |")
    L += ["", "Commands (each writes docs/results/arms/ARM/, a complete run directory):", ""]
    for key, (scen, what) in ARMS.items():
        i = info.get(key, {})
        extra = f" (commit {i['commit']}, {i['wall_s']} s, load average before {i['load_before']})" if i else ""
        L.append(f"- **{key}**: {what}: `{i.get('command', f'lhl-mujoco run {scen} --seeds 0-9 --no-video --out docs/results/arms/{key}')}`{extra}")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("arms", nargs="*", help=f"arms to run, of {', '.join(ARMS)} (default: all)")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--table", action="store_true", help="only build the table from the stored runs")
    args = ap.parse_args(argv)
    unknown = [a for a in args.arms if a not in ARMS]
    if unknown:
        ap.error(f"unknown arm {unknown[0]!r}; choose from {', '.join(ARMS)}")
    if not args.table:
        run(args.arms or list(ARMS), args.seeds, args.workers)
    text = table()
    readme = OUT / "README.md"
    head = readme.read_text().split("<!-- table -->")[0] if readme.is_file() else "# Competence on real arms\n\n"
    readme.write_text(head + "<!-- table -->\n" + text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
