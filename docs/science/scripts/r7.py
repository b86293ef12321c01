"""Round 7 (issue 13, the feed-forward aim): variants of `stable` on the MuJoCo arm, the paper's
3-task schedule, 10 seeds; besides r5.py's numbers, how many seeds are within 10 % of gravity on
both joints, and each joint's mean relative error.

    python r7.py LABEL SEEDS [key=value ...]        (run from docs/science/scripts)

Writes r7_out/LABEL.json; prints one line.
"""
import json
import os
import sys

import numpy as np
from r5 import GRAV, one, parse, seeds_of


def main():
    label, seeds = sys.argv[1], seeds_of(sys.argv[2])
    ov = [parse(kv) for kv in sys.argv[3:]]
    rows = [one("stable", s, ov) for s in seeds]
    os.makedirs("r7_out", exist_ok=True)
    with open(f"r7_out/{label}.json", "w") as fh:
        json.dump({"label": label, "overrides": ov, "seeds": seeds, "gravity": GRAV.tolist(), "rows": rows}, fh, indent=1)
    ok = [r for r in rows if not r["diverged"]]
    t1 = np.array([r["tail"][0] for r in ok])
    ff = np.array([r["ff"] for r in ok])
    rms = np.array([r["rms"] for r in ok])
    rel = (ff - GRAV) / GRAV
    within = int((np.abs(rel) <= 0.10).all(axis=1).sum())
    print(f"{label:34s} n={len(rows)} div={len(rows) - len(ok)} tail1={t1.mean():.3f}±{t1.std(ddof=1):.3f} "
          f"(<=0.036: {int((t1 <= 0.036).sum())}) ff=({ff[:, 0].mean():.1f}±{ff[:, 0].std(ddof=1):.1f}, "
          f"{ff[:, 1].mean():.1f}±{ff[:, 1].std(ddof=1):.1f}) mean rel ({100 * rel[:, 0].mean():+.1f}%, "
          f"{100 * rel[:, 1].mean():+.1f}%) seeds within 10% {within}/{len(ok)} "
          f"rms=({', '.join(f'{v:.3f}' for v in rms.mean(0))})", flush=True)


if __name__ == "__main__":
    main()
