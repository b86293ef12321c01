"""The shipped presets that the expensive per-preset tests run: a pairwise cover of their options.

A preset is, to the step's code, a set of choices: each option of ``ControllerConfig`` (nested keys
such as ``actor.target``) with its value, where a number counts only by its sign (zero selects a
branch, its size does not) and a tuple by its length and signs.  :func:`pairwise_cover` picks, in
``PRESETS`` order and greedily, presets until every pair of choices that some shipped preset
combines is held by a chosen one.  A test parametrized over it therefore runs every option value and
every two-way combination of them that the project ships, at about half the cost of all presets
(36 of 79 when this was written): the research families differ from their parents mostly in one
option, already combined elsewhere.  A new preset that brings a new choice, or a new pair, joins the
cover by itself.

``LHL_TEST_EVERY_PRESET=1`` runs such tests over every preset instead.
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Mapping

from lhl_mujoco.core.presets import PRESETS


def _flat(d: Mapping, prefix: str = ""):
    for key, value in d.items():
        if isinstance(value, Mapping):
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _choice(value):
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int | float):
        return (value > 0) - (value < 0)
    if isinstance(value, list | tuple):
        return tuple(_choice(v) for v in value)
    return repr(value)


def choices(config) -> frozenset:
    """The (option, choice) pairs of one config, its name left out."""
    d = config.to_dict()
    d.pop("name", None)
    return frozenset((key, _choice(value)) for key, value in _flat(d))


def pairwise_cover(presets: Mapping) -> list[str]:
    """Names of presets (in ``presets``' order of first pick) holding every pair of choices any holds."""
    pairs = {name: frozenset(itertools.combinations(sorted(choices(cfg), key=repr), 2)) for name, cfg in presets.items()}
    order = {name: i for i, name in enumerate(presets)}
    need = set().union(*pairs.values()) if pairs else set()
    chosen = []
    while need:
        best = max(pairs, key=lambda n: (len(pairs[n] & need), -order[n]))
        chosen.append(best)
        need -= pairs[best]
    return chosen


def presets_to_test() -> list[str]:
    """The cover, or every preset with ``LHL_TEST_EVERY_PRESET=1``; in ``PRESETS`` order."""
    names = list(PRESETS) if os.environ.get("LHL_TEST_EVERY_PRESET") == "1" else set(pairwise_cover(PRESETS))
    return [n for n in PRESETS if n in names]
