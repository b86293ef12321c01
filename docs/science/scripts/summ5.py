"""Round 5 tables from r5_out/*.json:  python summ5.py LABEL [LABEL ...]

One markdown row per (label, preset): n, diverged, per-task RMS, task-1 noise-free tail, feed-forward
at rest vs gravity (mean ± sd over seeds, sd with ddof 1), and, where LABEL__stable-no-lhl /
LABEL__stable-hybrid-only exist, the paired task-3 RMS reduction of stable (mean ± sd, seeds improved)."""
import glob, json, sys
import numpy as np


def ms(a, f=".3f"):
    a = np.asarray(a, float)
    return f"{a.mean():{f}}±{a.std(ddof=1):{f}}" if len(a) > 1 else f"{a.mean():{f}}"


def load(label, preset):
    try:
        return json.load(open(f"r5_out/{label}__{preset}.json"))
    except FileNotFoundError:
        return None


print("| variant | preset | n | div | RMS t1 | RMS t2 | RMS t3 | tail t1 | ff j1 (N m) | ff j2 (N m) | |ff-g|/g max |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
red = []
for label in sys.argv[1:]:
    for f in sorted(glob.glob(f"r5_out/{label}__*.json")):
        d = json.load(open(f))
        rows = [r for r in d["rows"] if not r["diverged"]]
        g = np.array(d["gravity"])
        R = np.array([r["rms"] for r in rows]); T = np.array([r["tail"][0] for r in rows]); F = np.array([r["ff"] for r in rows])
        err = np.max(np.abs(F - g) / g, axis=1)
        print(f"| {label} | {d['preset']} | {len(d['rows'])} | {len(d['rows']) - len(rows)} | {ms(R[:, 0])} | {ms(R[:, 1])} | {ms(R[:, 2])} | "
              f"{ms(T)} | {ms(F[:, 0], '.1f')} | {ms(F[:, 1], '.1f')} | {ms(err, '.2f')} (≤0.10: {int(np.sum(err <= 0.10))}/{len(rows)}) |")
    s = load(label, "stable")
    for base in ("stable-no-lhl", "stable-hybrid-only"):
        b = load(label, base)
        if s and b:
            bs = {r["seed"]: r for r in b["rows"]}
            pr = [(r, bs[r["seed"]]) for r in s["rows"] if r["seed"] in bs and not r["diverged"] and not bs[r["seed"]]["diverged"]]
            p = np.array([100 * (1 - a["rms"][2] / c["rms"][2]) for a, c in pr])
            red.append(f"| {label} | stable vs {base} | {len(p)} | {ms(p, '.1f')} % | {int(np.sum(p > 0))}/{len(p)} | "
                       + ", ".join(f"{v:+.1f}" for v in p) + " |")
if red:
    print("\n| variant | comparison | n | task-3 RMS reduction | seeds improved | per seed (%) |\n|---|---|---|---|---|---|")
    print("\n".join(red))
