"""The README's `stable` table from a lifelong run directory (docs/science-notes.md round 16, D40).

    python research/fix/stable_table.py RUN_DIR [FAMILY]

Per row of FAMILY (default stable): task RMS per task, the task-1 noise-free tail (mean ± sd; seeds <= 0.036),
the total cost, the divergences, the feed-forward at rest after task 1 (mean, seeds within 10 % of gravity on
both joints); then the paired claims of the method against the baseline and each ablation against the baseline
(metrics.json's ``claims`` / ``ablation_claims``: reduction mean ± sd, seeds improved).
"""
import json
import sys
from pathlib import Path

import numpy as np


def main():
    run = Path(sys.argv[1])
    fam = sys.argv[2] if len(sys.argv) > 2 else "stable"
    m = json.loads((run / "metrics.json").read_text())
    s = m["summary"][fam]
    ops = {}
    for r in m["runs"]:
        if r.get("operating_points"):
            ops.setdefault(r["label"], []).append(r["operating_points"][0])
    print(f"family {fam}: method {s['method']}, baseline {s['baseline']}")
    print("| row | RMS task 1 / 2 / 3 | task-1 tail (seeds <= 0.036) | total cost | diverged | ff after task 1 (seeds within 10 %) |")
    print("|---|---|---|---|---|---|")
    for lab, pc in s["per_controller"].items():
        t = pc["tasks"]
        rms = " / ".join(f"{x['rms_error']['mean']:.3f}" for x in t)
        tail = t[0]["final_rms_error"]
        vals = np.array(tail["values"], float)
        tot = pc["total"]["cost"]
        ndiv = pc["total"].get("n_diverged", 0)
        ff = ""
        if lab in ops:
            f = np.array([o["feedforward"] for o in ops[lab]], float)
            g = np.array(ops[lab][0]["holding_torque"], float)
            w = int(np.all(np.abs(f - g) <= 0.1 * np.abs(g), axis=1).sum())
            ff = f"({f[:, 0].mean():.2f}, {f[:, 1].mean():.2f}) ± ({f[:, 0].std(ddof=1):.2f}, {f[:, 1].std(ddof=1):.2f}) vs ({g[0]:.2f}, {g[1]:.2f}); {w}/{len(f)}"
        print(f"| {lab} | {rms} | {tail['mean']:.4f} ± {tail['sd']:.4f} ({int((vals <= 0.036).sum())}/{len(vals)}) | "
              f"{tot['mean']:.0f} ± {tot['sd']:.0f} | {ndiv}/{pc['n_records']} | {ff} |")
    rows = {s["method"]: s.get("claims")} | (s.get("ablation_claims") or {})
    print(f"\n| against {s['baseline']} | task-3 RMS | task-3 cost | total cost |")
    print("|---|---|---|---|")
    for lab, c in rows.items():
        if not c:
            continue
        c = c["claims"]
        print(f"| {lab} | " + " | ".join(f"{c[k]['mean']:.1f} ± {c[k]['sd']:.1f} % ({c[k]['n_improved']}/{c[k]['n']})"
                                        for k in ("task3_rms_reduction", "task3_cost_reduction", "total_cost_reduction")) + " |")


if __name__ == "__main__":
    main()
