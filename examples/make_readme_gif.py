"""The README's task-switch GIF, from the records of a lifelong run.

    lhl-mujoco reproduce lifelong --seeds 10 --out docs/results/lifelong
    python examples/make_readme_gif.py --run docs/results/lifelong --out docs/media/task_switch.gif

Without ``--out`` the GIF goes to runs/task_switch.gif, so the tracked one is replaced only when
asked. ``--short`` runs a tiny study of its own first.
"""
import sys
import tempfile
from pathlib import Path

from _short import parser

from lhl_mujoco.analysis.rendering import render_switch_clip
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.studies import run_study

ap = parser(__doc__)
ap.add_argument("--run", default="docs/results/lifelong", help="a lifelong run directory with records/ (default docs/results/lifelong)")
ap.add_argument("--out", default="runs/task_switch.gif", help="the GIF to write (default runs/task_switch.gif)")
args = ap.parse_args()
run = Path(args.run)
switch = 3000
if args.short:
    run = Path(tempfile.mkdtemp()) / "lifelong"
    write_run(run_study("lifelong", ("stable",), (0,), 1, progress=False, steps=(200, 200, 200), context=False), run, video=False)
    switch = 200
paths = {name: run / "records" / f"stable_{name}_seed0.npz" for name in ("stable", "stable-no-lhl")}
missing = [str(p) for p in paths.values() if not p.is_file()]
if missing:
    sys.exit(f"make_readme_gif: no records in {run} ({missing[0]} is missing); run "
             f"`lhl-mujoco reproduce lifelong --seeds 10 --out {run}` first")
recs = {name: Record.load_npz(p) for name, p in paths.items()}
panels = [("LHL" if n == "stable" else "no-LHL", r.x, r.xd) for n, r in recs.items()]
out = Path(args.out)
out.parent.mkdir(parents=True, exist_ok=True)
render_switch_clip(out, panels, [switch], before_s=1, after_s=3 if not args.short else 1, stride=5, width=320, height=240, fps=20,
                   fast=True)
print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
