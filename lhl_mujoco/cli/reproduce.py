"""``lhl-mujoco reproduce lifelong|hybrid``: the studies of Section IV-B / IV-A."""
from __future__ import annotations

import shlex
import sys
from pathlib import Path

from lhl_mujoco import __version__
from lhl_mujoco.analysis.continual import continual_markdown, continual_summary
from lhl_mujoco.backends import DEFAULT_BACKEND
from lhl_mujoco.cli._common import add_run_options, families, finish, steps_arg
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.studies import default_workers, run_study
from lhl_mujoco.runs.suites import SUITES


def add_parser(sub) -> None:
    rp = sub.add_parser("reproduce", help="run a study of Section IV")
    rp.add_argument("study", choices=("lifelong", "hybrid"))
    add_run_options(rp, "")
    rp.add_argument("--preset", default=None, help="preset family: stable, paper, or a preset name; comma-separated (default stable,paper)")
    rp.add_argument("--steps", type=steps_arg, default=None, help="steps per task (lifelong default 3000,3000,4000; hybrid 3000)")
    rp.add_argument("--global-clock", action="store_true", help="eq (41) on the global clock, as printed (default: restart per task)")
    rp.add_argument("--no-context", action="store_true", help="skip the u0 / computed-torque / LQ context rows")
    rp.add_argument("--L", default="0,1,3,10", help="inner-iteration counts of the hybrid study")
    rp.add_argument("--suite", choices=tuple(SUITES), default=None,
                    help="lifelong: a suite whose tasks conflict (operating points, docs/lifelong-suite.md) instead of the "
                         "paper's schedule; default preset family lifelong-conflict; writes continual.md")
    rp.set_defaults(handler=run)


def run(args) -> int:
    if args.suite and args.study != "lifelong":
        raise ValueError("--suite is a lifelong schedule: use it with 'reproduce lifelong'")
    fams = families(args.preset or ("lifelong-conflict" if args.suite else None), args.study)
    seeds = args.seeds or [0]
    workers = args.workers or min(default_workers(), max(1, len(seeds) * 4))
    out = Path(args.out or f"runs/{args.study}")
    L_values = tuple(int(v) for v in args.L.split(","))
    print(f"lhl-mujoco {__version__}: reproduce {args.study}, families {fams}, seeds {seeds}, plant {args.plant or 'mujoco'}, workers {workers}, "
          f"backend {args.backend or DEFAULT_BACKEND}")
    for fam in fams:
        name = {"paper": "paper-lifelong" if args.study == "lifelong" else "paper-hybrid"}.get(fam, fam)
        print(get_preset(name).pretty())
    res = run_study(args.study, fams, seeds, workers, progress=not args.quiet, plant=args.plant or "mujoco",
                    backend=args.backend or DEFAULT_BACKEND,
                    steps=args.steps, restart_clock=not args.global_clock, context=not args.no_context,
                    **({"suite": args.suite} if args.suite else {}),
                    **({"L_values": L_values} if args.study == "hybrid" else {}))
    finish(res, out, not args.no_video, "lhl-mujoco " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    if args.suite:  # forgetting, backward transfer, return error; the method against every other row, per seed
        parts = [f"# Continual-learning measures, suite {args.suite}\n"]
        for info in res.families.values():
            labels = info["labels"]
            parts.append(continual_markdown(continual_summary(res.records, info["method"], [b for b in labels if b != info["method"]])))
        (out / "continual.md").write_text("\n".join(parts))
        print("\n".join(parts))
    return 0
