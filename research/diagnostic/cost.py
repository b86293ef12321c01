"""The diagnostic's cost, measured in one process: the time spent in Diagnoser.observe against the run's wall time.

    python research/diagnostic/cost.py PRESET SUITE SEED [EVERY]
"""
import sys
import time
import warnings

from lhl_mujoco.runs.spec import RunSpec, run_spec

warnings.simplefilter("ignore")
preset, suite, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
every = int(sys.argv[4]) if len(sys.argv) > 4 else 100
kw = {"suite": suite} if suite != "paper" else {}
t = time.perf_counter()
rec = run_spec(RunSpec("x", preset, seed=seed, diagnose_every=every, **kw))
wall = time.perf_counter() - t
d = rec.meta["diagnostics"]
print(f"{preset} {suite} seed {seed}: {len(d['samples']['k'])} samples, diagnostic {d['seconds']:.2f} s of {wall:.1f} s "
      f"({100 * d['seconds'] / wall:.1f} %), backend {rec.meta['backend']}")
