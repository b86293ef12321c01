"""The command line shared by research/fix's trace scripts: ``SEED [PRESET] [KEY=VALUE ...]``."""
from __future__ import annotations

import json


def seed_preset_overrides(argv: list[str], default: str = "lifelong-rbf") -> tuple[int, str, tuple]:
    """Seed, preset and config overrides (values parsed as JSON where they are JSON) from ``argv``."""
    seed, args = int(argv[0]), list(argv[1:])
    preset = args.pop(0) if args and "=" not in args[0] else default
    overrides = []
    for arg in args:
        key, value = arg.split("=", 1)
        try:
            overrides.append((key, json.loads(value)))
        except json.JSONDecodeError:
            overrides.append((key, value))
    return seed, preset, tuple(overrides)
