"""``lhl-mujoco reproduce lifelong|hybrid``: the studies of Section IV-B / IV-A."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from lhl_mujoco import __version__
from lhl_mujoco.analysis.continual import continual_markdown, continual_summary, suite_markdown, suite_summary
from lhl_mujoco.backends import DEFAULT_BACKEND
from lhl_mujoco.cli._common import add_run_options, check_out, command_line, families, finish, format_seeds, open_run, resumed, steps_arg, write_interrupted
from lhl_mujoco.cli.arm import DEFAULT_PRESET, gain_poses, rbf_overrides, settled_gains
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.presets_lifelong import SWITCH_SUFFIXES
from lhl_mujoco.errors import ConfigError, RunIncomplete, RunInterrupted
from lhl_mujoco.plants.arms import PAPER_LAMBDA_MIN, check_x0, holding_torques, noise_scale, propose_gains
from lhl_mujoco.plants.model import check_model, compile_model, resolve_model
from lhl_mujoco.runs.record import jsonable
from lhl_mujoco.runs.spec import fresh_specs
from lhl_mujoco.runs.studies import RolloutStore, build_specs, default_workers, preflight, run_many, run_study
from lhl_mujoco.runs.suites import SUITES, arm_suite

DEFAULT_STEPS = {"lifelong": (3000, 3000, 4000), "hybrid": (3000,)}
DEFAULT_L = (0, 1, 3, 10)


def L_arg(text: str) -> tuple:
    """argparse type of ``--L``: comma-separated integers >= 0, each once."""
    try:
        out = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--L takes comma-separated integers >= 0, got {text!r}") from None
    if not out or min(out) < 0 or max(out) > 1000 or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"--L takes distinct comma-separated integers in 0..1000, got {text!r}")
    return out


def add_parser(sub) -> None:
    rp = sub.add_parser("reproduce", help="run a study of Section IV")
    rp.add_argument("study", choices=("lifelong", "hybrid"), help="lifelong (Section IV-B) or hybrid (Section IV-A)")
    add_run_options(rp, "runs/STUDY")
    rp.add_argument("--preset", default=None,
                    help="preset families, comma-separated: paper (the paper's presets), or any preset name, e.g. stable "
                         "(default stable,paper; lifelong-rbf with --suite); 'lhl-mujoco presets NAME' shows one")
    rp.add_argument("--steps", type=steps_arg, default=None,
                    help="steps per task, comma-separated (default: lifelong 3000,3000,4000; hybrid 3000)")
    rp.add_argument("--global-clock", action="store_true", help="eq (41) on the global clock, as printed (default: restart per task)")
    rp.add_argument("--no-context", action="store_true", help="skip the u0 / computed-torque / LQ context rows (default: run them)")
    rp.add_argument("--L", type=L_arg, default=None, help="inner-iteration counts of the hybrid study (default 0,1,3,10)")
    rp.add_argument("--suite", choices=tuple(SUITES), default=None,
                    help="lifelong: a suite of tasks at operating points (docs/lifelong-suite.md) instead of the paper's "
                         "schedule: conflict and similar (3 tasks; default family lifelong-rbf) or the revisit suites (5-6 "
                         "tasks; default family lifelong-cl, with fresh learners for the forward transfer); writes "
                         "continual.md and continual.json (default: none)")
    rp.add_argument("--probe-every", type=int, default=None, metavar="N",
                    help="lifelong: steps between the continual-learning probes (each task's error of the frozen "
                         "controller, the forgetting, the climb inside each learning window); 0 = none "
                         "(default: 250 with --suite, none on the paper's schedule)")
    rp.add_argument("--model", default=None,
                    help="with --suite conflict, similar or revisit-conflict: another arm (an MJCF path, a name such as jaco, "
                         "or package://PKG/PATH); the suite's operating points, x0, u0's gains and the noise are chosen for it "
                         f"as 'lhl-mujoco arm' does, and the default family is {DEFAULT_PRESET} (default: the paper's arm)")
    rp.set_defaults(handler=run)


def arm_settings(model, suite: str, steps, presets, settle: bool = True):
    """What ``--model`` changes, before anything is computed: the resolved model path, x0 = x_d(0)
    of the suite at the arm's operating points, and the overrides every row shares (Q, R sizes,
    u0's gains by the D29 rule with the sampled-loop check over the whole reference, the probing noise scaled like the
    inertia of ``presets[0]``, and for the first preset whose actor reads RBFs of q_d its lattice and
    gain laid over the points, as ``lhl-mujoco arm`` does); and the lines that say so."""
    preset = presets[0]
    path = resolve_model(model)
    mj, changes = compile_model(path)
    check_model(mj, name=path.name)
    s = arm_suite(suite, path)
    pts = s.points[sorted(set(s.distinct))]
    base = get_preset(preset)
    margin = None
    if settle:  # D41, as `lhl-mujoco arm`: each task long enough that its noise-free tail starts after u0 settles
        gains, margin, steps, xd = settled_gains(mj, s, pts, base, base=steps)
    else:
        xd = s.schedule(steps, q0=s.points[0]).xd_array()
        gains = propose_gains(mj, gain_poses(pts, xd))
    x0 = tuple(float(v) for v in xd[0])
    check_x0(mj, x0)
    noise = float(f"{base.noise_std * noise_scale(mj, pts):.3g}")
    n = 2 * mj.nq
    taus = [holding_torques(mj, p) for p in pts]
    overrides = (("Q", (1.0,) * n), ("R", (base.R[0],) * mj.nu), ("kd", gains.kd), ("kp", gains.kp), ("noise_std", noise),
                 *next((o for o in (rbf_overrides(get_preset(p), pts[:2], taus[:2], model=mj) for p in presets) if o), ()))
    lines = [f"arm {path.name}: {mj.nq} joints" + (f"; {'; '.join(changes)}" if changes else "")]
    for name, p, tau in zip("AB", pts, taus):
        lines.append(f"  point {name} = ({', '.join(f'{v:.3g}' for v in p)}) rad, holding torque ({', '.join(f'{v:.3g}' for v in tau)}) N m")
    lines += [f"  {s.description}", f"  u0: kp = {gains.kp}, kd = {gains.kd} ({gains.how})",
              *([f"  tasks of {', '.join(map(str, steps))} samples: each noise-free tail starts {margin} samples or more after "
                 "the probing noise stops (D41; --steps to choose them)"] if margin is not None else []),
              f"  probing noise std {noise} (the preset's {base.noise_std:g} x lambda_min(M) / {PAPER_LAMBDA_MIN:.3f}, D29)"]
    rbf = {k: v for k, v in overrides if k.startswith("actor.")}
    if rbf:
        lines.append(f"  the actor's RBF lattice {rbf['actor.rbf_grid']}^{mj.nq} over {rbf['actor.rbf_range']} rad, width "
                     f"{rbf['actor.rbf_width']:g}, alpha_u {rbf['actor.alpha_u']:g}, error clip {rbf['actor.error_clip']:g} N m "
                     "(laid over the points, as `lhl-mujoco arm`, D36)")
    return str(path), x0, overrides, lines, tuple(steps)


def run(args) -> int:
    if args.suite and args.study != "lifelong":
        raise ConfigError("--suite is a lifelong schedule: use it with 'reproduce lifelong'")
    if args.L is not None and args.study != "hybrid":
        raise ConfigError("--L is the hybrid study's inner-iteration counts: use it with 'reproduce hybrid'")
    if args.probe_every is not None and (args.study != "lifelong" or args.probe_every < 0):
        raise ConfigError("--probe-every: the steps between the lifelong study's probes, an integer >= 0 (0 = none), "
                          "with 'reproduce lifelong'")
    if args.model and not args.suite:
        raise ConfigError("--model builds a suite for that arm: use it with 'reproduce lifelong --suite conflict'")
    if args.model and args.plant == "analytic":
        raise ConfigError("--plant analytic simulates the paper's arm; --model needs --plant mujoco")
    fams = families(args.preset or ((DEFAULT_PRESET if args.model else SUITES[args.suite].family) if args.suite else None), args.study)
    seeds = args.seeds or [0]
    workers = args.workers or min(default_workers(), max(1, len(seeds) * 4))
    out = Path(args.out or f"runs/{args.study}")
    L_values = args.L or DEFAULT_L
    plant, backend = args.plant or "mujoco", args.backend or DEFAULT_BACKEND
    steps = args.steps or (SUITES[args.suite].steps if args.suite else DEFAULT_STEPS[args.study])
    arm = {}
    if args.model:  # the arm's suite, x0, gains and noise, checked before --out is touched
        model, x0, overrides, arm_lines, steps = arm_settings(args.model, args.suite, steps,
                                                              ["stable" if f == "paper" else f for f in fams], settle=args.steps is None)
        arm = {"model_path": model, "g_source": "mujoco", "x0": x0, "overrides": overrides}
    video = not args.no_video
    # every option that shaped the run, resolved (defaults written out), so the line reruns it as it was
    command = command_line(["reproduce", args.study], [
        ("--preset", ",".join(fams)), ("--seeds", format_seeds(seeds)), ("--plant", plant), ("--backend", backend),
        ("--steps", ",".join(map(str, steps))), ("--global-clock", args.global_clock), ("--no-context", args.no_context),
        ("--L", ",".join(map(str, L_values)) if args.study == "hybrid" else None), ("--suite", args.suite),
        ("--probe-every", args.probe_every), ("--model", args.model), ("--no-video", args.no_video), ("--no-figures", args.no_figures), ("--out", str(out))])
    study_kw = dict(plant=plant, backend=backend, steps=steps, restart_clock=not args.global_clock, context=not args.no_context,
                    **({"suite": args.suite} if args.suite else {}), **arm,
                    **({"probe_every": args.probe_every} if args.probe_every is not None else {}), **({"L_values": L_values} if args.study == "hybrid" else {}))
    check_out(out, args.overwrite, args.resume)  # before any computation, and before --out is touched
    specs, _ = build_specs(args.study, fams, seeds, **study_kw)  # sizes (--steps x seeds: memory) ...
    preflight(specs)  # ... and every plant, schedule and controller builds
    rd = open_run(out, args.overwrite, video, arm.get("model_path"), resume=args.resume)
    with rd:
        print(f"lhl-mujoco {__version__}: reproduce {args.study}, families {fams}, seeds {seeds}, plant {plant}, workers {workers}, "
              f"backend {backend}, out {out}")
        if arm:
            print("\n".join(arm_lines))
        if args.verbose:
            for fam in fams:
                name = {"paper": "paper-lifelong" if args.study == "lifelong" else "paper-hybrid"}.get(fam, fam)
                print(get_preset(name).pretty())
        store = RolloutStore(rd)
        resumed(store, specs)
        try:
            res = run_study(args.study, fams, seeds, workers, progress=not args.quiet, store=store, **study_kw)
        except (RunInterrupted, RunIncomplete) as exc:
            return write_interrupted(exc, exc.result, rd, command, not args.no_figures)
        if args.suite:  # forgetting, backward / forward transfer, ACC; every row against hybrid-only, per seed
            try:
                parts = continual_report(res, args.suite, workers, not args.quiet)
            except RunInterrupted as exc:
                return write_interrupted(exc, exc.result, rd, command, not args.no_figures)
            rd.write_text("continual.md", parts["markdown"])  # before the manifest, which lists them
            rd.write_text("continual.json", parts["json"])
            print(parts["markdown"])
        finish(res, rd, video, command, not args.no_figures, continual=json.loads(parts["json"]) if args.suite else None)
    return 0


def continual_report(res, suite: str, workers: int, progress: bool) -> dict:
    """continual.md and continual.json of a suite study: per family, the 3-task measures
    (continual_summary) and the suite measures (suite_summary: ACC, forgetting, BWT, FWT from fresh
    learners run here, each row paired with the family's hybrid-only row, detected against given switches)."""
    fresh = fresh_specs(res.specs)
    fresh_recs = run_many(fresh, workers, progress) if fresh else []
    md = [f"# Continual-learning measures, suite {suite}\n"]
    out = {"suite": suite, "families": {}}
    labels_all = {r.label for r in res.records}
    for fam, info in res.families.items():
        labels = info["labels"]
        recs = [r for r in res.records if r.label in labels]
        if len(SUITES[suite].tasks) == 3:
            md.append(continual_markdown(continual_summary(recs, info["method"], [b for b in labels if b != info["method"]])))
        base = next((lab for lab in labels if "-hybrid-only" in lab), info["baseline"])
        given_of = {}
        for lab in labels:
            for suf in SWITCH_SUFFIXES.values():
                if suf and lab.endswith(suf) and lab[: -len(suf)] in labels_all:
                    given_of[lab] = lab[: -len(suf)]
        gl = set(given_of.values())
        both = recs + [r for r in res.records if r.label in gl and r.label not in labels]
        summary = suite_summary(both, [f for f in fresh_recs if f.label in set(labels) | gl], base, given_of)
        md.append(f"## Family {fam}\n\n" + suite_markdown(summary))
        out["families"][fam] = summary
    return {"markdown": "\n".join(md), "json": json.dumps(jsonable(out), indent=1, allow_nan=False)}
