"""``lhl-mujoco run SCENARIO.toml``: a user's own scenario."""
from __future__ import annotations

from pathlib import Path

from lhl_mujoco import __version__
from lhl_mujoco.cli._common import add_run_options, check_out, command_line, finish, format_seeds, open_run, resumed, write_interrupted
from lhl_mujoco.errors import RunIncomplete, RunInterrupted
from lhl_mujoco.plants.linear import u0_warning
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.studies import RolloutStore, StudyResult, default_workers, partial_result, preflight, run_many


def add_parser(sub) -> None:
    rn = sub.add_parser("run", help="run a TOML scenario")
    rn.add_argument("scenario", help="the scenario file (TOML; see examples/scenario.toml)")
    add_run_options(rn, "runs/NAME, NAME the scenario's name")
    rn.set_defaults(handler=run)


def run(args) -> int:
    sc = load_scenario(args.scenario)
    specs, fam = scenario_specs(sc, args.seeds, args.plant, args.backend)  # refuses --plant analytic on another arm
    workers = args.workers or default_workers()
    seeds = sorted({s.seed for s in specs})
    plant, backend = specs[0].plant, specs[0].backend
    out = Path(args.out or f"runs/{sc.name}")
    video = not args.no_video
    command = command_line(["run", args.scenario], [
        ("--seeds", format_seeds(seeds)), ("--plant", plant), ("--backend", backend),
        ("--no-video", args.no_video), ("--no-figures", args.no_figures), ("--out", str(out))])
    check_out(out, args.overwrite, args.resume)  # before any computation, and before --out is touched
    preflight(specs)  # the plants, schedules and controllers build (model timestep, actuators, ...)
    rd = open_run(out, args.overwrite, video, sc.model or None, resume=args.resume)
    with rd:
        print(f"lhl-mujoco {__version__}: scenario {sc.name} ({args.scenario}), {len(specs)} rollouts, workers {workers}, "
              f"backend {backend}, out {out}")
        if sc.model_changes:
            print(f"model {Path(sc.model).name}, changed in memory (the file is not): {'; '.join(sc.model_changes)}")
        if args.verbose:
            print(sc.config.pretty())
        if warning := u0_warning(sc.model, sc.config.kp, sc.config.kd, specs[0].schedule().xd_array(), sc.x0):
            print(warning)  # u0's sampled loop at the reference's poses is unstable (plants/linear.py)
        options = {"plant": plant, "scenario": sc.source, "seeds": seeds, "backend": backend}
        store = RolloutStore(rd)
        resumed(store, specs)
        try:
            records = run_many(specs, workers, progress=not args.quiet, store=store)
        except (RunInterrupted, RunIncomplete) as exc:
            return write_interrupted(exc, partial_result(StudyResult("scenario", exc.records, specs, fam, options)), rd, command,
                                     not args.no_figures)
        finish(StudyResult("scenario", records, specs, fam, options), rd, video, command, not args.no_figures)
    return 0
