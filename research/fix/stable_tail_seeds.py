"""What the paper arm's `stable` seeds whose task-1 noise-free tail misses 0.036 have in common (issue 17,
item 4 of round 14): per seed, from a lifelong study's metrics.json (its diagnostic's task-1 operating
point, the arm at rest), the tail against the feed-forward's miss of the holding torque |u_hat - G|, its
change over the window's last quarter, the clipped share, the critic's greedy gain, the mean u~ and the
critic's value against the true one; each with its correlation with the tail over the seeds.

    python research/fix/stable_tail_seeds.py [METRICS_JSON] [LABEL]

Default docs/results/lifelong/metrics.json and `stable`.
"""
import json
import sys

import numpy as np

path = sys.argv[1] if len(sys.argv) > 1 else "docs/results/lifelong/metrics.json"
label = sys.argv[2] if len(sys.argv) > 2 else "stable"
AIM = 0.036
m = json.load(open(path))
runs = sorted((r for r in m["runs"] if r["label"] == label and r["diverged_at"] is None), key=lambda r: r["seed"])
kp = m["configs"][label]["kp"]
names = ("tail", "|ff - G| (N m)", "|ff - G| / kp", "ff change, last quarter", "clipped", "critic gain j1", "critic gain j2",
         "|mean u~|", "V critic / V true")
rows, seeds = [], []
for r in runs:
    op, d = r["operating_points"][0], r["operating_point_details"][0]
    miss = np.linalg.norm(np.subtract(op["feedforward"], op["holding_torque"]))
    gc = np.diag(np.asarray(op["greedy_gain_critic"], float))
    rows.append([r["tasks"][0]["final_rms_error"], miss, miss / kp, np.linalg.norm(d["feedforward_change_in_quarter"]),
                 op["clipped_fraction"], gc[0], gc[1], np.linalg.norm(d["mean_u_tilde"]), d["value_critic"] / d["value_true"]])
    seeds.append(r["seed"])
R = np.array(rows)
bad = R[:, 0] > AIM
print(f"{path}: {label}, {len(runs)} seeds; tail > {AIM} on seeds {[s for s, b in zip(seeds, bad) if b]}")
print(f"{'measure':26s} | {'seeds over the aim':34s} | {'the others':50s} | corr with the tail")
for i, n in enumerate(names):
    print(f"{n:26s} | {str(np.round(R[bad, i], 3)):34s} | {str(np.round(R[~bad, i], 3)):50s} | {np.corrcoef(R[:, 0], R[:, i])[0, 1]:+.3f}")
D = np.array([np.subtract(r["operating_points"][0]["feedforward"], r["operating_points"][0]["holding_torque"]) for r in runs])
print(f"ff - G over the seeds: mean {np.round(D.mean(0), 2)}, sd {np.round(D.std(0, ddof=1), 2)} N m")
