"""Issue 17 item 2's aims, per row of a suite study, from its run directory (and its rollouts for the climb).

    python research/diagnostic/aims.py RUN_DIR [ROLLOUTS_DIR] [--points N]

RUN_DIR/metrics.json gives, per run: the noise-free tails (each task's last 1000 steps), the diagnostic's
operating points (the learned feed-forward at the task's end against the holding torque, the critic's and the
true greedy gain du*/de_q over the last quarter of the actor's window, the clipped fraction there).
The climb is the error at the window's end minus the lowest error at the probe checkpoints inside the window
(>= 0; 0 = no climb back): metrics.json's ``operating_points[i]["climb"]`` where the run has it (runs made since
round 12), else from ROLLOUTS_DIR (the study's rollouts/*.npz: the run directory drops that folder once the run
completes, so pass a copy taken while it ran).  ``--points N``: only the first N tasks count for the feed-forward aim (default: every task).

Per row: n; tail per task (mean ± sd) and the seeds whose tail is below u0's; the seeds whose feed-forward is
within 10 % of the holding torque on every joint (per task, and at every task together); the seeds whose critic
gain diagonal has the true gain's sign on every joint (per task); the clipped fraction (mean, max over seeds) and the
net (one-sided) clipped fraction beside it (runs/diagnostics.py, ``clipped_net``); the
climb per task (mean ± sd, and the seeds whose climb exceeds 10 % of the window's lowest error).
"""
import argparse
import collections
import glob
import json
import os

import numpy as np

from lhl_mujoco.runs.record import Record


def pm(v, f=".3f"):
    v = np.asarray(v, float)
    return f"{v.mean():{f}} ± {v.std(ddof=1):{f}}" if len(v) > 1 else f"{v.mean():{f}}"


def climbs(rollouts, window=(1000, 2000)):
    """{(label, seed): [(climb, lowest) per task]} from the frozen probes of each task inside its own window."""
    out = {}
    for p in sorted(glob.glob(os.path.join(rollouts, "*.npz"))):
        r = Record.load_npz(p)
        pr = r.probes
        if pr is None or r.diverged_at is not None:
            continue
        rows = []
        for i, (a, _b) in enumerate(r.task_bounds):
            col = int(pr.same_as[i])
            sel = (pr.steps >= a + window[0]) & (pr.steps <= a + window[1])
            e = pr.rms[sel, col]
            rows.append((float(e[-1] - e.min()), float(e.min())) if e.size else (np.nan, np.nan))
        out[(r.label, int(r.seed))] = rows
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir")
    ap.add_argument("rollouts", nargs="?", default="")
    ap.add_argument("--points", type=int, default=0)
    a = ap.parse_args()
    m = json.load(open(os.path.join(a.run_dir, "metrics.json")))
    runs = collections.defaultdict(list)
    for r in m["runs"]:
        runs[r["label"]].append(r)
    u0 = next(k for k in runs if k.startswith("u0"))
    U = np.array([t["final_rms_error"] for t in runs[u0][0]["tasks"]])
    cl = climbs(a.rollouts) if a.rollouts else {}
    print(f"{u0}: tail {' / '.join(f'{v:.3f}' for v in U)}")
    print("| row | n | tail per task | seeds tail < u0's | ff within 10 % (per task; every task) | gain sign right | "
          "clipped, mean (max) | net clipped, mean (max) | climb per task | seeds climbing > 10 % |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for lab, rs in runs.items():
        if lab.startswith(("u0", "computed-torque", "lq")):
            continue
        rs = [r for r in rs if r.get("diverged_at") is None]
        T = np.array([[t["final_rms_error"] for t in r["tasks"]] for r in rs])
        ops = [r.get("operating_points") or [] for r in rs]
        if not ops or not all(ops):  # every run diverged, or a run without the diagnostic
            continue
        nt = len(ops[0])
        within, sign, clip, cmax, net = [], [], [], [], []
        every = np.ones(len(rs), bool)
        for i in range(nt):
            ff = np.array([o[i]["feedforward"] for o in ops], float)
            g = np.array(ops[0][i]["holding_torque"], float)
            w = np.all(np.abs(ff - g) <= 0.1 * np.abs(g), axis=1)
            within.append(int(w.sum()))
            if not a.points or i < a.points:
                every &= w
            kc = np.array([np.diag(np.asarray(o[i]["greedy_gain_critic"], float)) for o in ops])
            kt = np.array([np.diag(np.asarray(o[i]["greedy_gain_true"], float)) for o in ops])
            sign.append(int(np.sum(np.all(np.sign(kc) == np.sign(kt), axis=1))))
            c = [o[i]["clipped_fraction"] for o in ops]
            clip.append(np.mean(c))
            cmax.append(np.max(c))
            cn = [o[i].get("clipped_net_fraction") for o in ops]  # None: a run from before the measure
            net.append(f"{np.mean(cn):.2f} ({np.max(cn):.2f})" if all(v is not None for v in cn) else "n/a")
        better = "/".join(str(int(v)) for v in (T < U).sum(0))
        tails = " / ".join(pm(T[:, i]) for i in range(T.shape[1]))
        cw = [cl.get((lab, int(r["seed"]))) for r in rs]
        if not all(cw) and all(all(op.get("climb") for op in o) for o in ops):  # metrics.json's own climb (D34 on)
            cw = [[(op["climb"]["climb"], op["climb"]["lowest"]) for op in o] for o in ops]
        if all(cw):
            C = np.array([[c[0] for c in x] for x in cw])
            low = np.array([[c[1] for c in x] for x in cw])
            climb = " / ".join(pm(C[:, i]) for i in range(C.shape[1]))
            many = "/".join(str(int(v)) for v in (C > 0.1 * low).sum(0))
        else:
            climb, many = "", ""
        print(f"| {lab} | {len(rs)} | {tails} | {better} | {'/'.join(map(str, within))}; {int(every.sum())} | "
              f"{'/'.join(map(str, sign))} | {' / '.join(f'{c:.2f} ({x:.2f})' for c, x in zip(clip, cmax))} | {' / '.join(net)} | "
              f"{climb} | {many} |")


if __name__ == "__main__":
    main()
