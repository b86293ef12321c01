"""D38's learner table: `stable` on a large arm with today's LSPE law against a cheaper one, 10 seeds each.

    python research/perf/d38_table.py run ARM LAW [--seeds 0-9] [--workers 2] [--out DIR]
    python research/perf/d38_table.py table [--out DIR]

ARM is ``jaco`` (research/arms/jaco.toml, the scenario ``lhl-mujoco arm jaco --preset stable`` wrote:
dm_control's Kinova Jaco, conflict suite A-B-A, 10 000 samples) or ``seven`` (research/perf/seven_link.toml,
``lhl-mujoco arm models/seven_link_arm.xml --preset stable``: the bench's 7-DoF chain, the same suite).  LAW
is ``today`` (the preset as it is) or comma-separated critic keys, e.g. ``lspe_tolerance=16`` or
``inner_iterations=3,lspe_tolerance=16``: written into the scenario's ``[controller.critic]`` and nothing
else (same seeds, plant, noise, gains, schedule).  The ``[compare]`` rows (u0, the no-LHL row) are dropped:
the table compares the learner with itself.  Each run is ``lhl-mujoco run SCENARIO --seeds S --workers W
--no-video --no-figures --quiet --out DIR/ARM-LAW``.

``table`` prints, per arm and law, the task RMS ||e|| and the noise-free tail (RMS over the last 1000
samples of each task) as mean +- sd over the seeds, the paired shift against ``today`` (mean over the seeds
valid in both) in units of today's seed sd, and the seeds on which the law is lower.  A task in which a
run diverged is left out of that run's numbers (as the run's report leaves it out); n per task counts
the seeds left.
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

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = {"jaco": ROOT / "research" / "arms" / "jaco.toml", "seven": ROOT / "research" / "perf" / "seven_link.toml"}
DEFAULT_OUT = Path("/tmp/lhl-d38")


def scenario_text(arm: str, law: str) -> str:
    text = SCENARIOS[arm].read_text()
    # drop the [compare] table (its lines up to the next table header)
    out, skip = [], False
    for line in text.splitlines():
        if line.startswith("["):
            skip = line.startswith("[compare]")
        if not skip:
            out.append(line)
    text = "\n".join(out) + "\n"
    # the model path relative to the scenario's own folder: make it absolute (the copy lives elsewhere)
    text = re.sub(r'model = "([^"]+\.xml)"', lambda m: f'model = "{(SCENARIOS[arm].parent / m.group(1)).resolve()}"', text)
    if law != "today":
        lines = ["", "[controller.critic]"]
        for part in law.split(","):
            k, v = part.split("=")
            lines.append(f"{k.strip()} = {float(v) if '.' in v or 'e' in v or k.strip() == 'lspe_tolerance' else int(v)}")
        # [controller.critic] must follow [controller]: insert it before the first [[task]]
        i = text.index("[[task]]")
        text = text[:i] + "\n".join(lines) + "\n\n" + text[i:]
    return text


def run(arm: str, law: str, seeds: str, workers: int, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    tag = f"{arm}-{law.replace('=', '').replace(',', '-')}"
    scen = out / f"{tag}.toml"
    scen.write_text(scenario_text(arm, law))
    cmd = ["lhl-mujoco", "run", str(scen), "--seeds", seeds, "--workers", str(workers), "--no-video", "--no-figures", "--quiet",
           "--out", str(out / tag), "--overwrite"]
    load = os.getloadavg()
    t0 = time.time()
    rc = subprocess.call(cmd)
    info = {"command": " ".join(cmd), "wall_s": round(time.time() - t0), "load_before": [round(v, 2) for v in load],
            "load_after": [round(v, 2) for v in os.getloadavg()], "rc": rc}
    (out / f"{tag}.json").write_text(json.dumps(info))
    print(json.dumps(info))


def _per_seed(path: Path, label: str):
    m = json.loads((path / "metrics.json").read_text())
    runs = sorted((r for r in m["runs"] if r["label"] == label), key=lambda r: r["seed"])
    seeds = [r["seed"] for r in runs]
    # a task the run diverged in (or never reached) is left out, as the report leaves it out
    def ok(r, t):
        return r["diverged_at"] is None or r["diverged_at"] >= t["stop"]

    rms = np.array([[t["rms_error"] if ok(r, t) else np.nan for t in r["tasks"]] for r in runs], float)
    tail = np.array([[t["final_rms_error"] if ok(r, t) else np.nan for t in r["tasks"]] for r in runs], float)
    div = sum(r["diverged_at"] is not None for r in runs)
    return seeds, rms, tail, div


def table(out: Path) -> str:
    lines = []
    for arm in SCENARIOS:
        base = out / f"{arm}-today"
        if not (base / "metrics.json").is_file():
            continue
        s0, r0, t0, d0 = _per_seed(base, "stable")
        lines += [f"{arm}: `stable`, n = {len(s0)} seeds ({s0[0]}-{s0[-1]}), per task: mean +- sd; paired shift against today / today's sd; "
                  "seeds lower than today", "",
                  "| law | n per task | task RMS ||e|| | noise-free tail | RMS shift / sd | tail shift / sd | seeds lower, RMS / tail | diverged |",
                  "|---|---|---|---|---|---|---|---|"]
        for d in sorted(out.glob(f"{arm}-*/metrics.json"), key=lambda p: (p.parent.name != f"{arm}-today", p.parent.name)):
            law = d.parent.name[len(arm) + 1:]
            s, r, t, dv = _per_seed(d.parent, "stable")
            assert s == s0, (s, s0)
            f = lambda a: " / ".join(f"{np.nanmean(a[:, j]):.4f} ± {np.nanstd(a[:, j], ddof=1):.4f}" for j in range(a.shape[1]))  # noqa: E731
            sh = lambda a, b: " / ".join(f"{(np.nanmean(a[:, j] - b[:, j])) / np.nanstd(b[:, j], ddof=1):+.2f}" for j in range(a.shape[1]))  # noqa: E731
            low = " / ".join(f"{int((r[:, j] < r0[:, j]).sum())},{int((t[:, j] < t0[:, j]).sum())}" for j in range(r.shape[1]))
            nv = " / ".join(str(int(np.isfinite(r[:, j]).sum())) for j in range(r.shape[1]))
            lines.append(f"| {law} | {nv} | {f(r)} | {f(t)} | {sh(r, r0)} | {sh(t, t0)} | {low} | {dv} |")
            info = d.parent.parent / f"{d.parent.name}.json"
            if info.is_file():
                i = json.loads(info.read_text())
                lines[-1] += f" <!-- {i['wall_s']} s, load {i['load_before']} -> {i['load_after']} -->"
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("run", "table"))
    ap.add_argument("arm", nargs="?", choices=tuple(SCENARIOS))
    ap.add_argument("law", nargs="?", default="today")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = ap.parse_args(argv)
    if a.what == "run":
        if a.arm is None:
            ap.error("run needs ARM")
        run(a.arm, a.law, a.seeds, a.workers, a.out)
    else:
        print(table(a.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
