"""How the paper's laws behave taken literally, one repair at a time (docs/deviations.md D4-D7).

    python examples/paper_laws_as_printed.py [--seeds 5] [--steps 3000] [--plant mujoco] [--short]

For each variant of the paper-hybrid preset (Section IV-A values) it prints, per seed, the step
at which the run diverged, or "bounded" when it ran to the end, and the RMS tracking error over
the steps it ran. Bounded is not tracking: compare the RMS with u0's (PD alone, printed first).
"""
import numpy as np
from _short import parser

from lhl_mujoco.runs.spec import RunSpec, run_spec

VARIANTS = [
    ("as printed (21), (23), (29)", ()),
    ("critic hidden normalised (D4)", (("critic.hidden_law", "normalized"),)),
    ("+ actor hidden '-' normalised (D5)", (("critic.hidden_law", "normalized"), ("actor.hidden_law", "normalized"))),
    ("+ TDE recomputed per iteration (D7)", (("critic.hidden_law", "normalized"), ("actor.hidden_law", "normalized"), ("critic.inner_td", "recompute"))),
    ("frozen TDE, L = 0 (no inner loop)", (("critic.hidden_law", "normalized"), ("actor.hidden_law", "normalized"), ("critic.inner_iterations", 0))),
]


def cell(r) -> str:
    n = r.valid_steps
    rms = float(np.sqrt(np.mean(np.sum(r.e[:n] ** 2, 1)))) if n else float("nan")
    return f"{'bounded' if r.diverged_at is None else 'diverged k=' + str(r.diverged_at)} / {rms:.2f}"


def main():
    ap = parser(__doc__)
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 (default 5)")
    ap.add_argument("--steps", type=int, default=3000, help="steps of eq (41) (default 3000)")
    ap.add_argument("--plant", choices=("mujoco", "analytic"), default="mujoco", help="default mujoco")
    a = ap.parse_args()
    if a.short:
        a.seeds, a.steps = 1, 100
    print(f"paper-hybrid preset, {a.steps} steps of eq (41), plant {a.plant}, seeds 0..{a.seeds - 1}")
    u0 = [run_spec(RunSpec(label="u0", controller="u0", cost_preset="paper-hybrid", seed=s, plant=a.plant, steps=(a.steps,))) for s in range(a.seeds)]
    print(f"  {'u0 (PD alone, for scale)':<40} " + "  ".join(cell(r) for r in u0))
    for name, ov in VARIANTS:
        runs = [run_spec(RunSpec(label=name, controller="paper-hybrid", seed=s, overrides=ov, plant=a.plant, steps=(a.steps,), backend="numpy"))
                for s in range(a.seeds)]
        print(f"  {name:<40} " + "  ".join(cell(r) for r in runs))
    print("  (cell: 'diverged k=N' or 'bounded' (ran to the end) / RMS ||e|| over the steps it ran)")


if __name__ == "__main__":
    main()
