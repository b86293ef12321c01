"""``lhl-mujoco run SCENARIO.toml``: a user's own scenario."""
from __future__ import annotations

from pathlib import Path

from lhl_mujoco import __version__
from lhl_mujoco.cli._common import add_run_options, finish
from lhl_mujoco.plants.linear import u0_warning
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.studies import StudyResult, default_workers, run_many


def add_parser(sub) -> None:
    rn = sub.add_parser("run", help="run a TOML scenario")
    rn.add_argument("scenario")
    add_run_options(rn, "")
    rn.set_defaults(handler=run)


def run(args) -> int:
    sc = load_scenario(args.scenario)
    specs, fam = scenario_specs(sc, args.seeds, args.plant, args.backend)
    workers = args.workers or default_workers()
    print(f"lhl-mujoco {__version__}: scenario {sc['name']} ({args.scenario}), {len(specs)} rollouts, workers {workers}, "
          f"backend {specs[0].backend}")
    print(sc["config"].pretty())
    if warning := u0_warning(sc["model"], sc["config"].kp, sc["config"].kd, specs[0].schedule().xd_array(), sc["x0"]):
        print(warning)  # u0's sampled loop at the reference's poses is unstable (plants/linear.py)
    records = run_many(specs, workers, progress=not args.quiet)
    res = StudyResult("scenario", records, specs, fam, {"plant": args.plant or sc["engine"], "scenario": sc["source"], "seeds": sorted({s.seed for s in specs})})
    finish(res, Path(args.out or f"runs/{sc['name']}"), not args.no_video and sc["n"] == 4 and not sc["model"], "lhl-mujoco run " + args.scenario)
    return 0
