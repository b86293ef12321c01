"""The README's task-switch GIF, from the records of `lhl-mujoco reproduce lifelong ... --out docs/results/lifelong`.

    python examples/make_readme_gif.py [RUN_DIR]
"""
import sys
from pathlib import Path

from lhl_mujoco.runs.record import Record
from lhl_mujoco.analysis.rendering import render_switch_clip

run = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/results/lifelong")
recs = {name: Record.load_npz(run / "records" / f"stable_{name}_seed0.npz") for name in ("stable", "stable-no-lhl")}
panels = [(f"{'LHL' if n == 'stable' else 'no LHL'}", r.x, r.xd) for n, r in recs.items()]
out = Path("docs/media/task_switch.gif")
out.parent.mkdir(parents=True, exist_ok=True)
render_switch_clip(out, panels, [3000], before_s=1, after_s=3, stride=5, width=320, height=240, fps=20, fast=True)
print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
