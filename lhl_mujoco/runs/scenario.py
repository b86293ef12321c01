"""User scenarios: one TOML file describing plant, controller, tasks, seeds and costs.

See examples/scenario.toml for a commented example.  Every table and key is checked by one
strict schema (pydantic): an unknown key or a bad value is a :class:`ScenarioError` naming it
(``task[2].steps``, ...).
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from lhl_mujoco.backends import BACKENDS, DEFAULT_BACKEND
from lhl_mujoco.core.checks import check_weight
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.core.problem import DT, PAPER_X0
from lhl_mujoco.errors import ConfigError, ScenarioError
from lhl_mujoco.plants.arms import check_x0
from lhl_mujoco.plants.model import check_model, compile_model, is_paper_arm, resolve_model
from lhl_mujoco.runs.rundir import check_name
from lhl_mujoco.runs.schedule import build_schedule
from lhl_mujoco.runs.spec import RunSpec

MAX_SEEDS = 10_000
MAX_RECORD_BYTES = 16 * 2**30  # the records a run keeps in memory (all rollouts, float64)

_FORBID = ConfigDict(extra="forbid", strict=True)
Number = Annotated[float, Field(allow_inf_nan=False)]
Count = Annotated[int, Field(ge=0)]


class _Plant(BaseModel):
    model_config = _FORBID
    model: str = ""
    engine: Literal["mujoco", "analytic"] = "mujoco"
    g_source: Literal["analytic", "mujoco"] = "analytic"


class _Noise(BaseModel):
    model_config = _FORBID
    std: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None
    steps: Count | None = None
    per_task: bool | None = None


class _Compare(BaseModel):
    model_config = _FORBID
    presets: list[str] = []
    context: bool = True


class _Controller(BaseModel):
    model_config = _FORBID
    preset: str = "stable"
    overrides: dict[str, Any] = {}
    critic: dict[str, Any] = {}
    actor: dict[str, Any] = {}
    kp: Number | list[Number] | None = None  # one gain for every joint, or one per joint
    kd: Number | list[Number] | None = None
    policy: str | None = None
    backend: str | None = None


SINUSOID_KEYS = ("frequency", "decay", "amplitude", "phase", "offset")
SETPOINT_KEYS = ("position",)


class _Task(BaseModel):
    model_config = _FORBID
    reference: Literal["sinusoid", "setpoint"] = "sinusoid"
    steps: Annotated[int, Field(gt=0)]
    restart_clock: bool = True
    name: str | None = None
    frequency: Number | None = None
    decay: Number | None = None
    amplitude: list[Number] | None = None
    phase: list[Number] | None = None
    offset: list[Number] | None = None
    position: list[Number] | None = None
    blend: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None  # s: from the previous task's centre (task 1: x0)


class _Scenario(BaseModel):
    model_config = _FORBID
    name: str | None = None
    seeds: Annotated[int, Field(ge=1, le=MAX_SEEDS)] | Annotated[list[Count], Field(min_length=1, max_length=MAX_SEEDS)] = [0]
    x0: list[Number] | None = None
    gamma: Number | None = None
    Q: list[Number] | None = None
    R: list[Number] | None = None
    noise: _Noise = _Noise()
    plant: _Plant = _Plant()
    controller: _Controller = _Controller()
    task: Annotated[list[_Task], Field(min_length=1)]
    compare: _Compare = _Compare()
    dt: Number | None = None
    backend: str | None = None


def _where(loc) -> str:
    """A pydantic location as the scenario's key: ('task', 0, 'steps') -> task[1].steps (tasks count
    from 1, as the file reads; lists from 0)."""
    out = ""
    for i, part in enumerate(loc):
        if isinstance(part, int):
            out += f"[{part + 1}]" if i and loc[i - 1] == "task" else f"[{part}]"
        elif "[" in str(part) or part in ("int", "list[int]", "constrained-int", "list[constrained-int]"):
            continue  # a union member's tag
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _validation_error(exc: ValidationError) -> ScenarioError:
    err = exc.errors()[0]
    key = _where(err["loc"])
    if err["type"] == "extra_forbidden":
        return ScenarioError(f"unknown key {key}")
    if err["type"] == "missing":
        if key == "task":
            return ScenarioError("at least one [[task]] table is required")
        return ScenarioError(f"{key} is required")
    if key == "task" and err["type"] == "too_short":
        return ScenarioError("at least one [[task]] table is required")
    return ScenarioError(f"{key}: {err['msg'][0].lower() + err['msg'][1:]}, got {err.get('input')!r}")


def _vec(v, where, n):
    if v is not None and len(v) != n:
        raise ScenarioError(f"{where} must have {n} entries, got {len(v)}")
    return None if v is None else tuple(float(x) for x in v)


def record_bytes(total_steps: int, n: int, m: int) -> int:
    """Bytes one rollout's record holds (float64): states, references, inputs and the diagnostics."""
    return 8 * (int(total_steps) + 1) * (3 * n + 3 * m + 8)


def check_size(total_steps: int, n: int, m: int, rollouts: int, where: str = "task steps") -> None:
    """Refuse a run whose records would not fit in memory, with the estimate."""
    need = record_bytes(total_steps, n, m) * max(1, rollouts)
    if need > MAX_RECORD_BYTES:
        raise ScenarioError(f"{where}: {total_steps} steps x {rollouts} rollouts would need ~{need / 2**30:.3g} GiB of records "
                            f"(limit {MAX_RECORD_BYTES / 2**30:.0f} GiB); use fewer steps or seeds")


def read_toml(path, what: str, error=ScenarioError) -> dict:
    """Parse a TOML file (a scenario or a sweep), or raise ``error`` in one line naming the file.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    what : str
        What the file is, for the message (``"scenario"``, ``"sweep"``).
    error : type
        The exception class to raise (a :class:`ConfigError`).

    Returns
    -------
    dict
        The parsed document.
    """
    if not path.is_file():
        raise error(f"{what} file not found: {path}")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def load_scenario(path) -> dict:
    """Parse and validate a scenario; returns a dict ready for :func:`scenario_specs`.

    One schema (pydantic, strict, ``extra="forbid"``) checks every table and key: an unknown key,
    a value of the wrong type (``"false"`` is not a boolean), a non-finite number, or a run too
    large for memory is a :class:`ScenarioError` naming the key; the controller keys then go through
    the config's own validator (:func:`lhl_mujoco.core.config.check_types`)."""
    path = Path(path)
    raw = read_toml(path, "scenario", ScenarioError)
    try:
        doc = _Scenario.model_validate(raw)
    except ValidationError as exc:
        raise _validation_error(exc) from None
    try:
        name = check_name(doc.name if doc.name is not None else path.stem, "name")
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    if doc.dt is not None and doc.dt != DT:
        raise ScenarioError(f"dt: the sample time is fixed at {DT} s (the paper's; the plants and the schedule use it), got {doc.dt!r}")
    sc = {"name": name, "source": str(path)}
    # plant
    engine, g_source, model = doc.plant.engine, doc.plant.g_source, doc.plant.model
    mj = None
    if model:  # a name ("jaco"), package://PKG/PATH, or a path relative to the scenario file
        try:
            model = str(resolve_model(model, base=path.parent))
        except FileNotFoundError as exc:
            raise ScenarioError(f"plant.model: {exc}") from None
    n, m = 4, 2
    if model:
        try:
            mj, changes = compile_model(model)  # an arm with no actuators gets a motor per joint (in memory)
            check_model(mj, name=Path(model).name)
        except (ValueError, FileNotFoundError) as exc:  # MuJoCo's parse errors span lines: keep them all, on one
            raise ScenarioError(f"plant.model: {' '.join(str(exc).split())}") from None
        n, m = 2 * mj.nq, mj.nu
        if not is_paper_arm(model):
            if engine == "analytic":
                raise ScenarioError("plant.engine = 'analytic' needs the paper's arm; use 'mujoco' for another model")
            if g_source == "analytic":
                g_source = "mujoco"  # the analytic g(x) is the paper arm's; take g from MuJoCo's mass matrix
    sc.update(engine=engine, g_source=g_source, model=model, n=n, m=m, model_changes=changes if mj is not None else ())
    # controller
    ctrl = doc.controller
    preset = ctrl.preset
    if preset not in PRESETS:
        raise ScenarioError(f"controller.preset: unknown preset {preset!r}; available: {', '.join(PRESETS)}")
    overrides = {}
    for section in ("critic", "actor"):
        for k, v in getattr(ctrl, section).items():
            overrides[f"{section}.{k}"] = v
    for k, v in ctrl.overrides.items():
        overrides[k] = v
    for k in ("kp", "kd"):
        v = getattr(ctrl, k)
        if v is not None:
            overrides[k] = _vec(v, f"controller.{k}", n // 2) if isinstance(v, list) else v
    if ctrl.policy is not None:
        overrides["policy"] = ctrl.policy
    if doc.gamma is not None:
        overrides["gamma"] = doc.gamma
    if doc.Q is not None:
        overrides["Q"] = _vec(doc.Q, "Q", n)
    if doc.R is not None:
        overrides["R"] = _vec(doc.R, "R", m)
    for key, field_ in (("std", "noise_std"), ("steps", "noise_steps"), ("per_task", "noise_per_task")):
        if getattr(doc.noise, key) is not None:
            overrides[field_] = getattr(doc.noise, key)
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
        check_weight(cfg.Q, n, "Q", definite=False)
        check_weight(cfg.R, m, "R", definite=True)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"controller: {exc}") from None
    sc.update(preset=preset, overrides=tuple(sorted(overrides.items())), config=cfg)
    # the backend (a run option, lhl_mujoco.backends): top level or [controller]; --backend overrides it
    if doc.backend is not None and ctrl.backend is not None:
        raise ScenarioError("backend is given twice (top level and [controller]); keep one")
    where, backend = ("backend", doc.backend) if doc.backend is not None else ("controller.backend", ctrl.backend or DEFAULT_BACKEND)
    if backend not in BACKENDS:
        raise ScenarioError(f"{where} must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    sc["backend"] = backend
    # seeds and x0
    seeds = list(range(doc.seeds)) if isinstance(doc.seeds, int) else list(doc.seeds)
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise ScenarioError(f"seeds: seed {dup[0]} is listed more than once; each seed runs once")
    sc["seeds"] = seeds
    sc["x0"] = _vec(doc.x0, "x0", n) if doc.x0 is not None else (PAPER_X0 if n == 4 else (0.0,) * n)
    if mj is not None:
        try:
            check_x0(mj, sc["x0"], "x0" if doc.x0 is not None else "x0 (left out)")  # inside every joint's range
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
    # tasks
    parsed = []
    nj = n // 2
    for i, t in enumerate(doc.task):
        where = f"task[{i + 1}]"
        wrong = [k for k in (SETPOINT_KEYS if t.reference == "sinusoid" else SINUSOID_KEYS) if getattr(t, k) is not None]
        if wrong:
            raise ScenarioError(f"unknown key {where}.{wrong[0]} for reference {t.reference!r}")
        tname = t.name if t.name is not None else f"task {i + 1}"
        if any(ord(ch) < 32 or ord(ch) == 127 for ch in tname):
            raise ScenarioError(f"{where}.name contains a control character: {tname!r}")
        d = {"reference": t.reference, "steps": t.steps, "restart_clock": t.restart_clock, "name": tname}
        if t.reference == "sinusoid":
            for k in ("frequency", "decay"):
                if getattr(t, k) is not None:
                    d[k] = getattr(t, k)
            d["amplitude"] = _vec(t.amplitude, f"{where}.amplitude", nj) or (1.0,) * nj
            d["phase"] = _vec(t.phase, f"{where}.phase", nj) or tuple(np.pi / 2 * (j % 2) for j in range(nj))
            d["offset"] = _vec(t.offset, f"{where}.offset", nj) or (0.0,) * nj
        else:
            d["position"] = _vec(t.position if t.position is not None else [0.0] * nj, f"{where}.position", nj)
        if t.blend is not None:  # the reference starts at the previous task's centre (task 1: x0's pose)
            d.update(blend=t.blend, start=tuple(parsed[-1].get("offset", parsed[-1].get("position"))) if parsed else sc["x0"][:nj])
        parsed.append(d)
    sc["tasks"] = tuple(parsed)
    comp = doc.compare
    for i, p in enumerate(comp.presets):
        try:
            check_name(p, f"compare.presets[{i}]")
        except ConfigError as exc:
            raise ScenarioError(str(exc)) from None
        if p not in PRESETS:
            raise ScenarioError(f"compare.presets[{i}]: unknown preset {p!r}")
        if p == preset or comp.presets.index(p) != i:
            raise ScenarioError(f"compare.presets[{i}]: {p!r} is already a row of the scenario; each label once")
    sc["compare"] = list(comp.presets)
    sc["context"] = comp.context
    rollouts = len(seeds) * (1 + len(sc["compare"]) + int(sc["context"]))
    check_size(sum(t["steps"] for t in parsed), n, m, rollouts, "task[].steps")
    build_schedule(sc["tasks"])  # validates
    return sc


def scenario_specs(sc: dict, seeds=None, plant: str | None = None, backend: str | None = None):
    """RunSpecs of a scenario: its controller, the compared presets (with the same overrides) and u0.
    ``backend`` (e.g. from --backend) replaces the scenario's own."""
    seeds = sc["seeds"] if seeds is None else list(seeds)
    engine = plant or sc["engine"]
    if engine not in ("mujoco", "analytic"):
        raise ScenarioError(f"plant must be 'mujoco' or 'analytic', got {engine!r}")
    if engine == "analytic" and sc["model"] and not is_paper_arm(sc["model"]):
        raise ScenarioError(f"--plant analytic simulates the paper's arm, but plant.model is {sc['model']}; "
                            "use --plant mujoco for another model")
    if len(set(seeds)) != len(seeds):
        raise ScenarioError(f"seeds must be unique, got {list(seeds)}")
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
