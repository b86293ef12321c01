"""How the paper's laws behave taken literally, one repair at a time (docs/deviations.md D4-D7).

    python examples/paper_laws_as_printed.py [--seeds 5] [--steps 3000] [--plant mujoco]

For each variant of the paper-hybrid preset (Section IV-A values) it prints, per seed, the step
at which the run diverged (or 'ok'), the task RMS tracking error, and the critic's mean
|dJ/dX_a| over the last 500 steps (a flat critic gives u_hat ~ 0)."""
import argparse

import numpy as np

from lhl_mujoco.runs.spec import RunSpec, run_spec

VARIANTS = [
    ("as printed (21), (23), (29)", ()),
    ("critic hidden normalised (D4)", (("critic.hidden_law", "normalized"),)),
    ("+ actor hidden '-' normalised (D5)", (("critic.hidden_law", "normalized"), ("actor.hidden_law", "normalized"))),
    ("+ TDE recomputed per iteration (D7)", (("critic.hidden_law", "normalized"), ("actor.hidden_law", "normalized"), ("critic.inner_td", "recompute"))),
    ("frozen TDE, L = 0 (no inner loop)", (("critic.hidden_law", "normalized"), ("actor.hidden_law", "normalized"), ("critic.inner_iterations", 0))),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--plant", default="mujoco")
    a = ap.parse_args()
    print(f"paper-hybrid preset, {a.steps} steps of eq (41), plant {a.plant}, seeds 0..{a.seeds - 1}")
    for name, ov in VARIANTS:
        cells = []
        for s in range(a.seeds):
            r = run_spec(RunSpec(label=name, controller="paper-hybrid", seed=s, overrides=ov, plant=a.plant, steps=(a.steps,)))
            n = r.valid_steps
            e = r.e[:n]
            rms = float(np.sqrt(np.mean(np.sum(e**2, 1)))) if n else float("nan")
            cells.append(f"{'ok' if r.diverged_at is None else 'k=' + str(r.diverged_at)}/{rms:.2f}")
        print(f"  {name:<40} " + "  ".join(cells))
    print("  (cell: divergence step or ok / RMS ||e|| over the steps before divergence)")


if __name__ == "__main__":
    main()
