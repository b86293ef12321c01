"""``lhl-mujoco bench``: controller speed and real-time factors."""
from __future__ import annotations

import argparse
import json

from lhl_mujoco.runs.bench import format_bench, format_loop, run_bench, time_loop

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
    be = sub.add_parser("bench", help="controller speed and real-time factors")
    be.add_argument("--json", default=None, metavar="PATH", help="also write the result as JSON")
    be.add_argument("--steps", type=positive_int, default=2000,
                    help="timed steps per configuration and per block of the loop section (default 2000)")
    be.add_argument("--loop", action="store_true",
                    help="only the loop section (bare mj_step + PD, rollout u0, stable L=10: ratios and aims; ~10 s)")
    be.set_defaults(handler=run)


def run(args) -> int:
    if args.loop:
        res = {"loop": time_loop(args.steps)}
        print("\n".join(format_loop(res["loop"])))
    else:
        res = run_bench(steps=args.steps)
        print(format_bench(res))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0
