"""Tables of research/fix/screen.py results: per variant, over the seeds it has.

    python research/fix/summarize.py [--suite conflict] LABEL [LABEL ...]
Columns: n; noise-free tail per task (last 1000 steps, mean ± sd) and the seeds better than u0's tail;
the learned feed-forward at each task's end against the holding torque (mean of (ff - g) / g per joint: + = beyond g,
seeds within 10 % on every joint); the seeds whose critic gain diagonal has the true sign; the clipped
fraction in the window's last quarter; the climb of the error inside the window (RMS of [1750, 2000)
minus the lowest 250-step block of [1000, 2000)).
"""
import argparse
import glob
import json
import os

import numpy as np

OUT = os.path.join(os.path.dirname(__file__), "out")


def load(suite, label, seeds=None):
    rs = [json.load(open(p)) for p in sorted(glob.glob(os.path.join(OUT, f"{suite}__{label}__*.json")))]
    return [r for r in rs if seeds is None or r["seed"] in seeds]


def pm(v, f=".3f"):
    v = np.asarray(v, float)
    return f"{v.mean():{f}} ± {v.std(ddof=1):{f}}" if len(v) > 1 else f"{v.mean():{f}}"


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="conflict")
    ap.add_argument("--seeds", default="", help="e.g. 10-19 (default: every seed found)")
    ap.add_argument("labels", nargs="+")
    a = ap.parse_args()
    seeds = None
    if a.seeds:
        lo, hi = (int(v) for v in a.seeds.split("-")) if "-" in a.seeds else (int(a.seeds), int(a.seeds))
        seeds = set(range(lo, hi + 1))
    u0 = load(a.suite, "u0")[0]["tails"]
    print(f"u0 tails: {np.round(u0, 3).tolist()}")
    hdr = "| variant | n | tail t1 | tail t2 | tail t3 | seeds < u0 (t1/t2/t3) | ff rel. err. per task (j1, j2) | seeds within 10 % | critic gain sign right | clipped | climb (t1, t2) |"
    print(hdr)
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for lab in a.labels:
        rs = [r for r in load(a.suite, lab, seeds) if r["diverged_at"] is None]
        if not rs:
            continue
        T = np.array([r["tails"] for r in rs])
        better = "/".join(str(int(np.sum(T[:, i] < u0[i]))) for i in range(T.shape[1]))
        ops = [r["diagnostics"]["operating_points"] for r in rs]
        rel, within, sign, clip = [], [], [], []
        for i in range(len(ops[0])):
            ff = np.array([o[i]["feedforward"] for o in ops])
            g = np.array(ops[0][i]["holding_torque"])
            rel.append(((ff - g) / g).mean(0))  # + = over-compensates (beyond the holding torque, either sign)
            within.append(int(np.sum(np.all(np.abs(ff - g) <= 0.1 * np.abs(g), axis=1))))
            kc = np.array([np.diag(o[i]["greedy_gain_critic"]) for o in ops])
            kt = np.array([np.diag(o[i]["greedy_gain_true"]) for o in ops])
            sign.append(int(np.sum(np.all(np.sign(kc) == np.sign(kt), axis=1))))
            clip.append(np.mean([o[i]["clipped_fraction"] for o in ops]))
        climb = [np.mean([b[i][3] - min(b[i][:4]) for b in (r["frozen_blocks"] for r in rs)]) for i in range(2)]
        relt = "; ".join(f"{100 * x[0]:+.0f}, {100 * x[1]:+.0f} %" for x in rel)
        print(f"| {lab} | {len(rs)} | {pm(T[:, 0])} | {pm(T[:, 1])} | {pm(T[:, 2])} | {better} | {relt} | "
              f"{'/'.join(map(str, within))} | {'/'.join(map(str, sign))} | {'/'.join(f'{c:.2f}' for c in clip)} | "
              f"{climb[0]:+.3f}, {climb[1]:+.3f} |")
