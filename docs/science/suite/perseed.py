"""Per-seed task RMS (t1 t2 t3), return RMS and ff drift of some rows: python docs/science/suite/perseed.py OUTDIR ROW[,ROW...]"""
import sys
from pathlib import Path

from lhl_mujoco.analysis.continual import continual_metrics
from lhl_mujoco.runs.record import Record

out = Path(sys.argv[1])
for row in sys.argv[2].split(","):
    cells = []
    for p in sorted(out.glob(f"{row}_s*.npz"), key=lambda p: int(p.stem.rsplit("_s", 1)[1])):
        m = continual_metrics(Record.load_npz(p))
        f = lambda v: "div" if v is None else f"{v:.3f}"  # noqa: E731
        cells.append(f"s{m['seed']}: {f(m['rms_t1'])}/{f(m['rms_t2'])}/{f(m['rms_t3'])}" + (f" div@{m['diverged_at']}" if m["diverged_at"] is not None else ""))
    print(f"{row}: " + "; ".join(cells))
