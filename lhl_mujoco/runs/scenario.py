"""User scenarios: one TOML file describing plant, controller, tasks, seeds and costs.

See examples/scenario.toml for a commented example.  Every table and key is checked by one
strict schema (pydantic; the controller's tables by the configuration's own field types, see
:mod:`lhl_mujoco.core.config`): an unknown key or a bad value is a :class:`ScenarioError` naming
it (``task[2].steps``, ``controller.critic.inner_iterations``), with the closest valid key
suggested.  :func:`load_scenario` returns a typed, frozen :class:`Scenario`.
"""
from __future__ import annotations

import dataclasses
import sys
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, field_validator

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from lhl_mujoco.backends import BACKENDS, DEFAULT_BACKEND
from lhl_mujoco.core.checks import check_weight
from lhl_mujoco.core.config import ActorConfig, ControllerConfig, CriticConfig, config_keys, did_you_mean
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.core.problem import DT, PAPER_X0
from lhl_mujoco.errors import ConfigError, ScenarioError
from lhl_mujoco.plants.arms import check_x0
from lhl_mujoco.plants.model import check_model, compile_model, is_paper_arm, resolve_model
from lhl_mujoco.runs.diagnostics import DEFAULT_EVERY as DIAGNOSE_EVERY
from lhl_mujoco.runs.rundir import MAX_NAME, check_name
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


class DiagnosticsTable(BaseModel):
    """A ``[diagnostics]`` table (a scenario's or a sweep's): the critic / actor diagnostic of
    :mod:`lhl_mujoco.runs.diagnostics`.

    Parameters
    ----------
    every : int
        Steps between its samples; 0 = off (default ``diagnostics.DEFAULT_EVERY``).
    mc_states : int
        Visited states per task checked by Monte-Carlo returns (default 0 = off).
    fixed_point_steps : int
        Steps of the frozen-critic actor extension at each window's end (default 0 = off).
    """

    model_config = _FORBID
    every: Count = DIAGNOSE_EVERY
    mc_states: Count = 0
    fixed_point_steps: Count = 0


class _Compare(BaseModel):
    model_config = _FORBID
    presets: list[str] = []
    context: bool = True


def _as_tuples(v):
    return tuple(_as_tuples(x) for x in v) if isinstance(v, list) else v


def _section_keys(cls):
    """A schema of ``cls``'s fields, every one optional (the keys a scenario may override), typed
    and bounded as in the configuration."""
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {f.name: (hints[f.name] | None, None) for f in dataclasses.fields(cls)}
    lists = field_validator("*", mode="before")(lambda v: _as_tuples(v))
    return create_model(f"{cls.__name__}Keys", __config__=_FORBID, __validators__={"lists": lists}, **fields)


_CriticKeys = _section_keys(CriticConfig)
_ActorKeys = _section_keys(ActorConfig)
_TOP_KEYS = {f.name for f in dataclasses.fields(ControllerConfig)} - {"critic", "actor"}


class _Controller(BaseModel):
    model_config = _FORBID
    preset: str = "stable"
    overrides: dict[str, Any] = {}  # dotted keys ('critic.inner_iterations'), checked against the configuration
    critic: _CriticKeys = _CriticKeys()
    actor: _ActorKeys = _ActorKeys()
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
    diagnostics: DiagnosticsTable = DiagnosticsTable()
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


def _table_keys(loc) -> list[str]:
    """The valid keys of the table that holds ``loc`` (for a "did you mean")."""
    model = _Scenario
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        ann = model.model_fields.get(str(part))
        if ann is None:
            return []
        t = ann.annotation
        args = [a for a in typing.get_args(t) if isinstance(a, type) and issubclass(a, BaseModel)] or [t]
        t = args[0]
        if typing.get_origin(t) in (list, typing.Union):
            t = next((a for a in typing.get_args(t) if isinstance(a, type) and issubclass(a, BaseModel)), None)
        if not (isinstance(t, type) and issubclass(t, BaseModel)):
            return []
        model = t
    return list(model.model_fields)


def _validation_error(exc: ValidationError) -> ScenarioError:
    err = exc.errors()[0]
    key = _where(err["loc"])
    if err["type"] == "extra_forbidden":
        keys = _table_keys(err["loc"])
        hint = did_you_mean(err["loc"][-1], keys) or (f"; valid keys here: {', '.join(keys)}" if keys else "")
        return ScenarioError(f"unknown key {key}{hint}")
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


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario, as :func:`load_scenario` returns it (frozen; :meth:`replace` for a variant).

    Parameters
    ----------
    name : str
        The run's name (the run directory defaults to ``runs/<name>``).
    source : str
        The TOML file it was read from.
    engine : {'mujoco', 'analytic'}
        The plant.
    g_source : {'analytic', 'mujoco'}
        Where the known input matrix g(x) comes from.
    model : str
        The MJCF file (absolute), or ``""`` for the packaged paper arm.
    model_changes : tuple of str
        What compiling changed in memory (motors added to an arm that has none, the step); empty when nothing.
    n, m : int
        State and input sizes, from the model.
    preset : str
        The controller's preset.
    overrides : tuple of (str, object)
        The configuration keys the scenario sets (dotted for the sections), sorted.
    config : ControllerConfig
        The preset with the overrides applied.
    backend : str
        The backend that runs the learning controllers.
    seeds : tuple of int
        The seeds, each once.
    x0 : tuple of float
        The initial state.
    tasks : tuple of dict
        One reference description per task (what :func:`lhl_mujoco.runs.schedule.build_schedule` reads).
    compare : tuple of str
        Presets run beside it with the same overrides.
    context : bool
        Whether u0 runs beside it.
    diagnose : tuple of int
        The learning rows' critic / actor diagnostic (:mod:`lhl_mujoco.runs.diagnostics`), from the
        ``[diagnostics]`` table: (``every``: steps between samples, 0 = off, default
        ``diagnostics.DEFAULT_EVERY``; ``mc_states``: visited states per task checked by Monte Carlo;
        ``fixed_point_steps``: the frozen-critic actor extension), as ``RunSpec.diagnose_every``,
        ``diagnose_mc`` and ``diagnose_fixed_point``.
    """

    name: str
    source: str
    engine: str
    g_source: str
    model: str
    n: int
    m: int
    preset: str
    overrides: tuple
    config: ControllerConfig
    backend: str
    seeds: tuple
    x0: tuple
    tasks: tuple
    compare: tuple
    context: bool
    model_changes: tuple = ()
    diagnose: tuple = (DIAGNOSE_EVERY, 0, 0)

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (e.g. shorter ``tasks`` for a smoke run)."""
        return dataclasses.replace(self, **changes)


def load_scenario(path) -> Scenario:
    """Parse and validate a scenario; returns a :class:`Scenario` ready for :func:`scenario_specs`.

    One schema (pydantic, strict, ``extra="forbid"``) checks every table and key: an unknown key
    (with the closest valid one), a value of the wrong type (``"false"`` is not a boolean), a
    non-finite number, or a run too large for memory is a :class:`ScenarioError` naming the key;
    the controller's tables are typed by the configuration's fields, and the assembled
    configuration then passes its own validator (:class:`lhl_mujoco.core.config.ControllerConfig`).
    ``plant.model`` is a model name (``"jaco"``), ``package://PKG/PATH``, or a path relative to the TOML
    file; an arm with no actuators gets a torque motor per joint in memory (:func:`compile_model`).
    An x0 outside a joint's range is refused, naming the joint."""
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
    # plant
    engine, g_source, model = doc.plant.engine, doc.plant.g_source, doc.plant.model
    mj, changes = None, ()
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
    # controller
    ctrl = doc.controller
    preset = ctrl.preset
    if preset not in PRESETS:
        raise ScenarioError(f"controller.preset: unknown preset {preset!r}" + (did_you_mean(preset, PRESETS) or
                                                                                "; `lhl-mujoco presets` lists them"))
    overrides = {}
    for section in ("critic", "actor"):
        for k, v in getattr(ctrl, section).model_dump(exclude_unset=True).items():
            overrides[f"{section}.{k}"] = v
    keys = config_keys()
    for k, v in ctrl.overrides.items():
        if k not in keys or k in ("name",):
            raise ScenarioError(f"unknown key controller.overrides.{k}" + (did_you_mean(k, keys) or "; it takes configuration keys "
                                                                            "such as 'critic.inner_iterations'"))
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
    # the backend (a run option, lhl_mujoco.backends): top level or [controller]; --backend overrides it
    if doc.backend is not None and ctrl.backend is not None:
        raise ScenarioError("backend is given twice (top level and [controller]); keep one")
    where, backend = ("backend", doc.backend) if doc.backend is not None else ("controller.backend", ctrl.backend or DEFAULT_BACKEND)
    if backend not in BACKENDS:
        raise ScenarioError(f"{where} must be one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    # seeds and x0
    seeds = list(range(doc.seeds)) if isinstance(doc.seeds, int) else list(doc.seeds)
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise ScenarioError(f"seeds: seed {dup[0]} is listed more than once; each seed runs once")
    x0 = _vec(doc.x0, "x0", n) if doc.x0 is not None else (PAPER_X0 if n == 4 else (0.0,) * n)
    if mj is not None:
        try:
            check_x0(mj, x0, "x0" if doc.x0 is not None else "x0 (left out)")  # inside every joint's range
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
        if len(tname) > MAX_NAME:
            raise ScenarioError(f"{where}.name is {len(tname)} characters long; at most {MAX_NAME} (figures and videos print it)")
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
            d.update(blend=t.blend, start=tuple(parsed[-1].get("offset", parsed[-1].get("position"))) if parsed else x0[:nj])
        parsed.append(d)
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
    dg = doc.diagnostics
    for key in ("mc_states", "fixed_point_steps"):
        if getattr(dg, key) and not dg.every:
            raise ScenarioError(f"diagnostics.{key} = {getattr(dg, key)} needs the diagnostic on (diagnostics.every > 0, got 0)")
    rollouts = len(seeds) * (1 + len(comp.presets) + int(comp.context))
    check_size(sum(t["steps"] for t in parsed), n, m, rollouts, "task[].steps")
    build_schedule(tuple(parsed))  # validates
    return Scenario(name=name, source=str(path), engine=engine, g_source=g_source, model=model, n=n, m=m, preset=preset,
                    overrides=tuple(sorted(overrides.items())), config=cfg, backend=backend, seeds=tuple(seeds), x0=x0,
                    tasks=tuple(parsed), compare=tuple(comp.presets), context=comp.context, model_changes=changes,
                    diagnose=(dg.every, dg.mc_states, dg.fixed_point_steps))


def scenario_specs(sc: Scenario, seeds=None, plant: str | None = None, backend: str | None = None):
    """RunSpecs of a scenario: its controller, the compared presets (with the same overrides) and u0.

    Parameters
    ----------
    sc : Scenario
        From :func:`load_scenario`.
    seeds : sequence of int, optional
        Instead of the scenario's.
    plant : {'mujoco', 'analytic'}, optional
        Instead of the scenario's engine (``--plant``).
    backend : str, optional
        Instead of the scenario's backend (``--backend``).

    Returns
    -------
    specs : list of RunSpec
        Every row x seed.
    family : dict
        The study family: ``{name: {method, baseline, labels, cost_preset, overrides}}``.
    """
    seeds = list(sc.seeds) if seeds is None else list(seeds)
    engine = plant or sc.engine
    if engine not in ("mujoco", "analytic"):
        raise ScenarioError(f"plant must be 'mujoco' or 'analytic', got {engine!r}")
    if engine == "analytic" and sc.model and not is_paper_arm(sc.model):
        raise ScenarioError(f"--plant analytic simulates the paper's arm, but plant.model is {sc.model}; "
                            "use --plant mujoco for another model")
    if len(set(seeds)) != len(seeds):
        raise ScenarioError(f"seeds must be unique, got {list(seeds)}")
    common = dict(plant=engine, model_path=sc.model, g_source=sc.g_source, tasks=sc.tasks, x0=sc.x0,
                  steps=tuple(t["steps"] for t in sc.tasks), backend=backend or sc.backend)
    rows = [(sc.preset, sc.preset)] + [(p, p) for p in sc.compare]
    labels = [r[0] for r in rows]
    every, mc, fixed = sc.diagnose
    diag = dict(diagnose_every=every, diagnose_mc=mc, diagnose_fixed_point=fixed)
    specs = []
    for label, preset in rows:
        for s in seeds:
            specs.append(RunSpec(label=label, controller=preset, seed=int(s), overrides=sc.overrides, cost_preset=sc.preset,
                                 **common, **diag))
    if sc.context:
        labels.append("u0")
        for s in seeds:
            specs.append(RunSpec(label="u0", controller="u0", seed=int(s), cost_preset=sc.preset, overrides=sc.overrides, **common))
    fam = {sc.name: {"method": labels[0], "baseline": labels[1] if len(rows) > 1 else labels[0], "labels": labels,
                     "cost_preset": sc.preset, "overrides": sc.overrides}}
    return specs, fam
