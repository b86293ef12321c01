"""``lhl-mujoco verify DIR``: check a run or sweep directory against its manifest."""
from __future__ import annotations

from lhl_mujoco.runs.rundir import verify


def add_parser(sub) -> None:
    vf = sub.add_parser("verify", help="check a run directory against its manifest.json (exit 0: complete and intact)")
    vf.add_argument("dir", help="the run or sweep directory")
    vf.set_defaults(handler=run)


def run(args) -> int:
    """Print one line per finding; exit 0 when the run is complete and every file matches its
    SHA-256, 1 when not, 2 when the directory is not one lhl-mujoco wrote."""
    ok, notes = verify(args.dir)
    for n in notes:
        print(f"{args.dir}: {n}")
    if ok:
        print(f"{args.dir}: complete; every file listed in manifest.json matches its SHA-256")
        return 0
    return 1
