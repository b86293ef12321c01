"""User scenarios: one TOML file describing plant, controller, tasks, seeds and costs.

See examples/scenario.toml for a commented example.  Every table and key is checked: an
unknown key or a bad value is a :class:`ScenarioError` naming it (``task[2].steps``, ...).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from lhl_mujoco.backends import BACKENDS, DEFAULT_BACKEND
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.errors import ScenarioError
from lhl_mujoco.plants.model import check_model, is_paper_arm, load_model
from lhl_mujoco.runs.schedule import build_schedule
from lhl_mujoco.runs.spec import RunSpec

TOP_KEYS = {"name", "seeds", "x0", "gamma", "Q", "R", "noise", "plant", "controller", "task", "compare", "dt", "backend"}
PLANT_KEYS = {"model", "engine", "g_source"}
CONTROLLER_KEYS = {"preset", "overrides", "critic", "actor", "kp", "kd", "policy", "backend"}
NOISE_KEYS = {"std", "steps", "per_task"}
COMPARE_KEYS = {"presets", "context"}
TASK_COMMON = {"reference", "steps", "restart_clock", "name"}
TASK_KINDS = {
    "sinusoid": {"frequency", "decay", "amplitude", "phase", "offset"},
    "setpoint": {"position"},
}


def _check_keys(table: dict, allowed: set, where: str):
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(f"unknown key {where + '.' if where else ''}{unknown[0]} (allowed: {', '.join(sorted(allowed))})")


def _num(v, where, positive=False, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise ScenarioError(f"{where} must be a finite number, got {v!r}")
    if integer and int(v) != v:
        raise ScenarioError(f"{where} must be an integer, got {v!r}")
    if positive and v <= 0:
        raise ScenarioError(f"{where} must be positive, got {v!r}")
    return int(v) if integer else float(v)


def _vec(v, where, n=None):
    if not isinstance(v, list):
        raise ScenarioError(f"{where} must be a list of numbers, got {v!r}")
    out = tuple(_num(x, f"{where}[{i}]") for i, x in enumerate(v))
    if n is not None and len(out) != n:
        raise ScenarioError(f"{where} must have {n} entries, got {len(out)}")
    return out


def load_scenario(path) -> dict:
    """Parse and validate a scenario; returns a dict ready for :func:`scenario_specs`."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    _check_keys(raw, TOP_KEYS, "")
    sc = {"name": str(raw.get("name", path.stem)), "source": str(path)}
    # plant
    plant = raw.get("plant", {})
    _check_keys(plant, PLANT_KEYS, "plant")
    engine = plant.get("engine", "mujoco")
    if engine not in ("mujoco", "analytic"):
        raise ScenarioError(f"plant.engine must be 'mujoco' or 'analytic', got {engine!r}")
    g_source = plant.get("g_source", "analytic")
    if g_source not in ("analytic", "mujoco"):
        raise ScenarioError(f"plant.g_source must be 'analytic' or 'mujoco', got {g_source!r}")
    model = plant.get("model", "")
    if model:
        mp = Path(model)
        if not mp.is_absolute():
            mp = (path.parent / mp).resolve()
        if not mp.is_file():
            raise ScenarioError(f"plant.model: file not found: {mp}")
        model = str(mp)
    n, m = 4, 2
    if model:
        try:
            mj = load_model(model)
            check_model(mj)
        except (ValueError, FileNotFoundError) as exc:
            raise ScenarioError(f"plant.model: {exc}") from None
        n, m = 2 * mj.nq, mj.nu
        if not is_paper_arm(model):
            if engine == "analytic":
                raise ScenarioError("plant.engine = 'analytic' needs the paper's arm; use 'mujoco' for another model")
            if g_source == "analytic":
                g_source = "mujoco"  # the analytic g(x) is the paper arm's; take g from MuJoCo's mass matrix
    sc.update(engine=engine, g_source=g_source, model=model, n=n, m=m)
    # controller
    ctrl = raw.get("controller", {})
    _check_keys(ctrl, CONTROLLER_KEYS, "controller")
    preset = ctrl.get("preset", "stable")
    if preset not in PRESETS:
        raise ScenarioError(f"controller.preset: unknown preset {preset!r}; available: {', '.join(PRESETS)}")
    overrides = {}
    for section in ("critic", "actor"):
        for k, v in ctrl.get(section, {}).items():
            overrides[f"{section}.{k}"] = v
    for k, v in ctrl.get("overrides", {}).items():
        overrides[k] = v
    for k in ("kp", "kd", "policy"):
        if k in ctrl:
            overrides[k] = ctrl[k]
    if "gamma" in raw:
        overrides["gamma"] = _num(raw["gamma"], "gamma", positive=True)
    if "Q" in raw:
        overrides["Q"] = _vec(raw["Q"], "Q", n)
    if "R" in raw:
        overrides["R"] = _vec(raw["R"], "R", m)
    noise = raw.get("noise", {})
    _check_keys(noise, NOISE_KEYS, "noise")
    if "std" in noise:
        overrides["noise_std"] = _num(noise["std"], "noise.std")
    if "steps" in noise:
        overrides["noise_steps"] = _num(noise["steps"], "noise.steps", integer=True)
    if "per_task" in noise:
        overrides["noise_per_task"] = bool(noise["per_task"])
    base = get_preset(preset)
    if n != 4 and "Q" not in overrides:
        overrides["Q"] = (1.0,) * n
    if m != 2 and "R" not in overrides:
        overrides["R"] = (base.R[0],) * m
    for k, v in overrides.items():
        if isinstance(v, list):
            overrides[k] = tuple(v)
    try:
        cfg = base.replace(**overrides)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"controller: {exc}") from None
    sc.update(preset=preset, overrides=tuple(sorted(overrides.items())), config=cfg)
    # the backend (a run option, lhl_mujoco.backends): top level or [controller]; --backend overrides it
    if "backend" in raw and "backend" in ctrl:
        raise ScenarioError("backend is given twice (top level and [controller]); keep one")
    where, backend = ("backend", raw["backend"]) if "backend" in raw else ("controller.backend", ctrl.get("backend", DEFAULT_BACKEND))
    if backend not in BACKENDS:
        raise ScenarioError(f"{where} must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    sc["backend"] = backend
    # seeds and x0
    seeds = raw.get("seeds", [0])
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = list(range(seeds))
    if not isinstance(seeds, list) or not seeds:
        raise ScenarioError(f"seeds must be a count or a non-empty list of integers, got {seeds!r}")
    sc["seeds"] = [_num(s, f"seeds[{i}]", integer=True) for i, s in enumerate(seeds)]
    sc["x0"] = _vec(raw["x0"], "x0", n) if "x0" in raw else (PAPER_X0 if n == 4 else (0.0,) * n)
    # tasks
    tasks = raw.get("task")
    if not isinstance(tasks, list) or not tasks:
        raise ScenarioError("at least one [[task]] table is required")
    parsed = []
    for i, t in enumerate(tasks):
        where = f"task[{i + 1}]"
        if not isinstance(t, dict):
            raise ScenarioError(f"{where} must be a table")
        kind = t.get("reference", "sinusoid")
        if kind not in TASK_KINDS:
            raise ScenarioError(f"{where}.reference must be one of {sorted(TASK_KINDS)}, got {kind!r}")
        _check_keys(t, TASK_COMMON | TASK_KINDS[kind], where)
        if "steps" not in t:
            raise ScenarioError(f"{where}.steps is required")
        d = {"reference": kind, "steps": _num(t["steps"], f"{where}.steps", positive=True, integer=True),
             "restart_clock": bool(t.get("restart_clock", True)), "name": str(t.get("name", f"task {i + 1}"))}
        nj = n // 2
        if kind == "sinusoid":
            for k in ("frequency", "decay"):
                if k in t:
                    d[k] = _num(t[k], f"{where}.{k}")
            d["amplitude"] = _vec(t["amplitude"], f"{where}.amplitude", nj) if "amplitude" in t else (1.0,) * nj
            d["phase"] = _vec(t["phase"], f"{where}.phase", nj) if "phase" in t else tuple(np.pi / 2 * (j % 2) for j in range(nj))
            d["offset"] = _vec(t["offset"], f"{where}.offset", nj) if "offset" in t else (0.0,) * nj
        else:
            d["position"] = _vec(t.get("position", [0.0] * nj), f"{where}.position", nj)
        parsed.append(d)
    sc["tasks"] = tuple(parsed)
    build_schedule(sc["tasks"])  # validates
    comp = raw.get("compare", {})
    _check_keys(comp, COMPARE_KEYS, "compare")
    others = comp.get("presets", [])
    for i, p in enumerate(others):
        if p not in PRESETS:
            raise ScenarioError(f"compare.presets[{i}]: unknown preset {p!r}")
    sc["compare"] = list(others)
    sc["context"] = bool(comp.get("context", True))
    return sc


def scenario_specs(sc: dict, seeds=None, plant: str | None = None, backend: str | None = None):
    """RunSpecs of a scenario: its controller, the compared presets (with the same overrides) and u0.
    ``backend`` (e.g. from --backend) replaces the scenario's own."""
    seeds = sc["seeds"] if seeds is None else list(seeds)
    engine = plant or sc["engine"]
    common = dict(plant=engine, model_path=sc["model"], g_source=sc["g_source"], tasks=sc["tasks"], x0=sc["x0"],
                  steps=tuple(t["steps"] for t in sc["tasks"]), backend=backend or sc.get("backend", DEFAULT_BACKEND))
    rows = [(sc["preset"], sc["preset"])] + [(p, p) for p in sc["compare"]]
    labels = [r[0] for r in rows]
    specs = []
    for label, preset in rows:
        for s in seeds:
            specs.append(RunSpec(label=label, controller=preset, seed=int(s), overrides=sc["overrides"], cost_preset=sc["preset"], **common))
    if sc["context"]:
        labels.append("u0")
        for s in seeds:
            specs.append(RunSpec(label="u0", controller="u0", seed=int(s), cost_preset=sc["preset"], overrides=sc["overrides"], **common))
    fam = {sc["name"]: {"method": labels[0], "baseline": labels[1] if len(rows) > 1 else labels[0], "labels": labels,
                        "cost_preset": sc["preset"], "overrides": sc["overrides"]}}
    return specs, fam
