"""Section IV-A in a few lines: L = 0, 1, 3, 10 critic iterations within each sample."""
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.studies import run_study

result = run_study("hybrid", families=("stable",), seeds=(0, 1, 2), workers=2, plant="mujoco", context=False)
metrics = write_run(result, "runs/example-hybrid", video=False, overwrite=True)
for label, c in metrics["summary"]["stable"]["convergence"].items():
    s = c["steps_to_baseline_level"]
    faster = c.get("faster_than_baseline")
    print(f"{label:<14} steps to the L=0 TDE level: {s['mean']:.0f} ± {s['sd']:.0f}"
          + (f"  (faster on {faster['n_faster']}/{faster['n']} seeds)" if faster else ""))
