"""Section IV-A in a few lines: L = 0, 1, 3, 10 critic iterations within each sample, on `stable-critic`
(the learner whose actor follows the critic; in `stable` the actor learns from the observed drift, D40).

    python examples/hybrid_study.py [--short] [--no-figures] [--out runs/example-hybrid]
"""
from _short import parser

from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.studies import run_study

ap = parser(__doc__)
ap.add_argument("--out", default="runs/example-hybrid", help="run directory (replaced if it exists)")
ap.add_argument("--no-figures", action="store_true", help="the numbers and report.md only, no figures")
args = ap.parse_args()
seeds, steps = ((0, 1), (300,)) if args.short else ((0, 1, 2), None)
result = run_study("hybrid", families=("stable-critic",), seeds=seeds, workers=2, plant="mujoco", context=False, steps=steps,
                   progress=not args.short)
metrics = write_run(result, args.out, video=False, overwrite=True, draw_figures=not args.no_figures)
for label, c in metrics["summary"]["stable-critic"]["convergence"].items():
    s = c["steps_to_baseline_level"]
    faster = c.get("faster_than_baseline")
    level = "not reached" if s["mean"] is None else f"{s['mean']:.0f} ± {s['sd']:.0f} (n = {s['n']})"
    print(f"{label:<14} steps to the L=0 TDE level: {level}" + (f"  (faster on {faster['n_faster']}/{faster['n']} seeds)" if faster else ""))
