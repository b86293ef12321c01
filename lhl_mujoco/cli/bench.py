"""``lhl-mujoco bench``: controller speed, scaling with the arm, and real-time factors."""
from __future__ import annotations

import argparse
import json

from lhl_mujoco.core.presets import PRESETS
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.bench import format_arms, format_bench, format_linalg, format_loop, run_bench, time_arms, time_linalg, time_loop

#: The most timed steps ``--steps`` takes: the loop section holds every block's states in memory.
MAX_STEPS = 10_000_000


def positive_int(text: str) -> int:
    """argparse type: an integer in 1..MAX_STEPS (else a one-line usage error, exit status 2)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    if v > MAX_STEPS:
        raise argparse.ArgumentTypeError(f"--steps {v} is more than the {MAX_STEPS} a benchmark takes")
    return v


def add_parser(sub) -> None:
    be = sub.add_parser("bench", help="controller speed, scaling with the arm, real-time factors")
    be.add_argument("--json", default=None, metavar="PATH", help="also write the result as JSON")
    be.add_argument("--steps", type=positive_int, default=2000,
                    help="timed steps per configuration and per block of the loop sections (default 2000)")
    be.add_argument("--loop", action="store_true",
                    help="only the loop section (paper arm: bare mj_step + PD, rollout u0, stable L=10: ratios and aims; ~10 s)")
    be.add_argument("--arms", action="store_true",
                    help="only the arms section: the paper arm, the three-link arm, a 6-DoF Jaco and a 7-DoF chain, stable at "
                         "L = 0 and 10 against each arm's bare loop, with the growth exponent in p (~2 min)")
    be.add_argument("--linalg", action="store_true", help="only the hand-written linear algebra against numba's numpy")
    be.add_argument("--preset", default="stable", metavar="NAME",
                    help="the learner of the arms section's stable rows (default stable, D33's pinned e-e block since D40), e.g. stable-critic (the e-e block learned)")
    be.set_defaults(handler=run)


def run(args) -> int:
    if args.preset not in PRESETS:
        raise ConfigError(f"--preset {args.preset!r} is not a preset (lhl-mujoco presets lists them)")
    res, lines = {}, []
    if args.loop:
        res["loop"] = time_loop(args.steps)
        lines += format_loop(res["loop"])
    if args.arms:
        res["arms"] = time_arms(args.steps, preset=args.preset)
        lines += format_arms(res["arms"])
    if args.linalg:
        res["linalg"] = time_linalg()
        lines += format_linalg(res["linalg"])
    if not res:
        res = run_bench(steps=args.steps)
        lines = [format_bench(res)]
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0
