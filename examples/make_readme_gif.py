"""The README's task-switch GIF: seed 0 of the lifelong study, the learner (``stable``) beside the PD u0 it adds to.

    python examples/make_readme_gif.py --out docs/media/task_switch.gif

It reads seed 0's records from ``--run`` (a lifelong run directory with records/, default
docs/results/lifelong) when they are there; a clone has none (records are not tracked), so it then
runs the two rollouts itself (``stable`` and ``u0 [stable]``, seed 0: the same specs as the
study's, so the same trajectories; about a minute).  Since D40 ``stable`` and ``stable-no-lhl`` are the
same trajectory through task 2 (only the actor's consolidation differs, from task 3 on), so the clip
shows what the learner adds to u0: the feed-forward that removes u0's steady sag under gravity. Without ``--out`` the GIF goes to
runs/task_switch.gif, so the tracked one is replaced only when asked. ``--short`` runs a tiny
study of its own first.
"""
import sys
import tempfile
from pathlib import Path

from _short import parser

from lhl_mujoco.analysis.rendering import render_switch_clip
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.rundir import safe_stem
from lhl_mujoco.runs.studies import build_specs, run_many, run_study

ap = parser(__doc__)
ap.add_argument("--run", default="docs/results/lifelong", help="a lifelong run directory with records/ (default docs/results/lifelong)")
ap.add_argument("--out", default="runs/task_switch.gif", help="the GIF to write (default runs/task_switch.gif)")
args = ap.parse_args()
run = Path(args.run)
switch = 3000
if args.short:
    run = Path(tempfile.mkdtemp()) / "lifelong"
    res = run_study("lifelong", ("stable",), (0,), 1, progress=False, steps=(200, 200, 200), context=True)
    write_run(res, run, video=False, draw_figures=False)  # a stand-in for a lifelong run directory: its records only
    switch = 200
LABELS = {"stable": "LHL (stable)", "u0 [stable]": "u0 alone (PD)"}
paths = {name: run / "records" / f"stable_{safe_stem(name)}_seed0.npz" for name in LABELS}
if all(p.is_file() for p in paths.values()):
    recs = {name: Record.load_npz(p) for name, p in paths.items()}
else:
    print(f"make_readme_gif: no records in {run}; running seed 0 of stable and u0 (about a minute)", file=sys.stderr)
    specs = [s for s in build_specs("lifelong", ("stable",), (0,))[0] if s.label in paths]
    recs = {r.label: r for r in run_many(specs, workers=len(specs), progress=False)}
panels = [(LABELS[n], recs[n].x, recs[n].xd) for n in LABELS]
out = Path(args.out)
out.parent.mkdir(parents=True, exist_ok=True)
render_switch_clip(out, panels, [switch], before_s=1, after_s=3 if not args.short else 1, stride=5, width=320, height=240, fps=20,
                   fast=True)
print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
