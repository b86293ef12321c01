"""Round 14: the `lifelong-cl` family on `revisit` with D16's clip (3 N m) against without it, from the JSONs of
research/fix/screen.py (one change per row, the same seeds): per row, the seeds within 10 % of the holding torque at
each visit, the feed-forward at B′ (task 2) and the noise-free tails (last 1000 steps), mean over seeds, and the
tails paired seed by seed (percent lower without the clip, seeds better).

    for r in hyb:lifelong-cl-hybrid-only cl:lifelong-cl jl:lifelong-cl-just-left reh:lifelong-cl-rehearsal; do
      python research/fix/screen.py --suite revisit --steps 2400,2400,2400,2400,2400 ${r%%:*} 0-9 ${r#*:}
      python research/fix/screen.py --suite revisit --steps 2400,2400,2400,2400,2400 ${r%%:*}-noclip 0-9 ${r#*:} actor.error_clip=1e9
    done
    python research/fix/screen_revisit_clip.py [SEEDS]          # default 0-9
"""
import json
import os
import sys

import numpy as np

OUT = os.path.join(os.path.dirname(__file__), "out")
a, b = (sys.argv[1] if len(sys.argv) > 1 else "0-9").split("-")
seeds = range(int(a), int(b) + 1)
H = (np.array([9.584, 0.693]), np.array([28.525, 9.8]))  # A′, B′ (mujoco holding torques, docs/results/suite_revisit)


def load(label):
    W, T, F = [], [], []
    for s in seeds:
        d = json.load(open(os.path.join(OUT, f"revisit__{label}__{s}.json")))
        ff = np.array([o["feedforward"] for o in d["diagnostics"]["operating_points"]])
        W.append([bool(np.all(np.abs(ff[i] - H[i % 2]) <= 0.1 * np.abs(H[i % 2]))) for i in range(len(ff))])
        T.append(d["tails"])
        F.append(ff[1])
    return np.array(W), np.array(T), np.array(F)


print(f"seeds {seeds.start}-{seeds.stop - 1}")
print("| row | within 10 % (A′ B′ A′ B′ A′), clip → off | B′ at task 2, clip → off | tails t1 … t5, clip → off | tails lower without the clip (seeds) |")
print("|---|---|---|---|---|")
for lab, name in (("cl", "lifelong-cl"), ("jl", "-just-left"), ("hyb", "-hybrid-only"), ("reh", "-rehearsal")):
    W0, T0, F0 = load(lab)
    W1, T1, F1 = load(f"{lab}-noclip")
    red = 100 * (T0 - T1) / T0
    fmt = lambda T: " / ".join(f"{v:.3f}" for v in T.mean(0))  # noqa: E731
    print(f"| `{name}` | {'/'.join(map(str, W0.sum(0)))} → {'/'.join(map(str, W1.sum(0)))} | "
          f"({F0[:, 0].mean():.2f}, {F0[:, 1].mean():.2f}) → ({F1[:, 0].mean():.2f}, {F1[:, 1].mean():.2f}) | {fmt(T0)} → {fmt(T1)} | "
          + " / ".join(f"{m:+.0f} % ({int((r > 0).sum())})" for m, r in zip(red.mean(0), red.T)) + " |")
