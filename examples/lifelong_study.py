"""Section IV-B in a few lines: LHL vs no-LHL on the three-task schedule (MuJoCo arm).

    python examples/lifelong_study.py [--short] [--no-figures] [--out runs/example-lifelong]
"""
from _short import parser

from lhl_mujoco.analysis.metrics import CLAIM_NAMES
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.studies import run_study

ap = parser(__doc__)
ap.add_argument("--out", default="runs/example-lifelong", help="run directory (replaced if it exists)")
ap.add_argument("--no-figures", action="store_true", help="the numbers and report.md only, no figures")
args = ap.parse_args()
seeds, steps = ((0, 1), (300, 300, 300)) if args.short else ((0, 1, 2), None)
result = run_study("lifelong", families=("stable",), seeds=seeds, workers=2, plant="mujoco", steps=steps, progress=not args.short)
metrics = write_run(result, args.out, video=False, overwrite=True, draw_figures=not args.no_figures)
claims = metrics["summary"]["stable"]["claims"]["claims"]
for key, c in claims.items():
    measured = "n/a" if c["mean"] is None else f"{c['mean']:+.1f} ± {c['sd']:.1f} % (n = {c['n']})"
    print(f"{CLAIM_NAMES[key]}: measured {measured} (paper {c['paper_percent']:.0f} %), improved on {c['n_improved']}/{c['n']} seeds")
