"""Section IV-B in a few lines: LHL vs no-LHL on the three-task schedule (MuJoCo arm)."""
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.studies import run_study

result = run_study("lifelong", families=("stable",), seeds=(0, 1, 2), workers=2, plant="mujoco")
metrics = write_run(result, "runs/example-lifelong", video=False, overwrite=True)
claims = metrics["summary"]["stable"]["claims"]["claims"]
for key, c in claims.items():
    print(f"{key}: measured {c['mean']:+.1f} % ± {c['sd']:.1f} (paper {c['paper_percent']} %), improved on {c['n_improved']}/{c['n']} seeds")
