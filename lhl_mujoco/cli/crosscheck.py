"""``lhl-mujoco crosscheck``: MuJoCo against the analytic model; exit 1 on a broken tolerance."""
from __future__ import annotations

import json
from pathlib import Path

from lhl_mujoco.runs.crosscheck import crosscheck, format_table


def add_parser(sub) -> None:
    cc = sub.add_parser("crosscheck", help="MuJoCo vs the analytic model (exit 1 on a broken tolerance)")
    cc.add_argument("--json", type=Path, default=None, metavar="PATH", help="also write the result as JSON")
    cc.add_argument("--seed", type=int, default=0, help="seed of the random states (default 0)")
    cc.add_argument("--n-states", type=int, default=1000, help="number of random states (default 1000)")
    cc.set_defaults(handler=run)


def run(args) -> int:
    result = crosscheck(seed=args.seed, n_states=args.n_states)
    print(format_table(result))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0 if result["passed"] else 1
