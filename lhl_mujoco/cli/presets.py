"""``lhl-mujoco presets [NAME] [--json]``: list the presets, or print one (or a family, e.g.
``paper``: every preset it stands for) in full; ``--json`` prints them (all, or NAME) as JSON
through ``ControllerConfig.to_dict`` for other tools."""
from __future__ import annotations

import json

from lhl_mujoco.cli._common import FAMILIES
from lhl_mujoco.core.presets import PRESETS, get_preset


def add_parser(sub) -> None:
    pr = sub.add_parser("presets", help="list presets or print one")
    pr.add_argument("name", nargs="?",
                    help=f"a preset, or a family ({', '.join(FAMILIES)}: the names --preset accepts), to print in full "
                         "(default: list them all)")
    pr.add_argument("--json", action="store_true",
                    help="print JSON: {name: config} for all presets (or a family's), or NAME's config (ControllerConfig.to_dict) "
                         "(default: text)")
    pr.set_defaults(handler=run)


def run(args) -> int:
    family = FAMILIES.get(args.name) if args.name else None
    if args.json:
        if family:
            out = {name: get_preset(name).to_dict() for name in family}
        else:
            out = get_preset(args.name).to_dict() if args.name else {name: c.to_dict() for name, c in PRESETS.items()}
        print(json.dumps(out, indent=2, allow_nan=False))
    elif family:
        print(f"family {args.name}: {', '.join(family)}")
        for name in family:
            print(get_preset(name).pretty())
    elif args.name:
        print(get_preset(args.name).pretty())
    else:
        for name, c in PRESETS.items():
            print(f"{name:<34} gamma={c.gamma:g} R={c.R[0]:g} critic={c.critic.kind}/{c.critic.law} L={c.critic.inner_iterations} "
                  f"critic-ewc={c.critic.ewc} actor-consolidation={c.actor.consolidation} policy={c.policy}")
        print("families (also accepted by --preset): " + ", ".join(f"{k} = {', '.join(v)}" for k, v in FAMILIES.items()))
    return 0
