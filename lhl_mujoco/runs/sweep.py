"""Sweeps: a grid of seeds x presets x config overrides x scenarios, resumable, local or on Ray.

A sweep file (TOML) names the grid::

    name = "step-sizes"
    seeds = 5                       # or a list [0, 3, 7]
    presets = ["stable"]            # the method of each cell
    baseline = "stable-no-lhl"      # optional: run with the same overrides, for paired reductions
    scenarios = []                  # optional scenario files; none = the paper's three tasks
    steps = [3000, 3000, 4000]      # the paper schedule's steps (when no scenario)
    plant = "mujoco"
    backend = "numba"

    [grid]                          # dotted config keys and their values
    "actor.alpha_u" = [0.01, 0.02, 0.05]
    "critic.inner_iterations" = [0, 3, 10]

    [plot]                          # the heat map's axes (grid keys, "preset" or "scenario")
    x = "actor.alpha_u"
    y = "critic.inner_iterations"
    value = "rms_reduction"         # or "tail", "feedforward_within"

    [diagnostics]                   # optional: the critic / actor diagnostic of every learning run
    every = 100                     # 0 = off; default: each scenario's own table, else 100

This module is the engine: the validated file (:class:`SweepSpec`), its units, and running them.
Every run (cell x seed x role) is a :class:`~lhl_mujoco.runs.spec.RunSpec`, keyed by
:func:`~lhl_mujoco.runs.keys.spec_key`: the package version, every field of the spec, the bytes
of the model with every file it includes, and the bytes of the scenario files, so an edited
model or scenario is a new run, never a stale hit.  What ``evaluate(record)`` returns for a run
is written to ``units/<key>.json`` as soon as it finishes, so a rerun of a killed sweep skips
what is done.  The engine is :class:`~lhl_mujoco.runs.executor.Executor` (a worker that dies
loses only its unit), or Ray (``engine="ray"``, ``address="auto"`` or ``"HOST:PORT"``) for a
cluster.  The directory is a run directory of kind ``sweep`` (:mod:`lhl_mujoco.runs.rundir`):
locked while a sweep runs, never written into a run's directory, finished by a manifest.

The sizes are counted before anything is built: a grid of more than :data:`MAX_UNITS` runs, or
runs too long for memory, are refused at once.  Merging the units into tables and the heat map
is :mod:`lhl_mujoco.analysis.sweep`'s.
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, StrictStr, ValidationError, field_validator

from lhl_mujoco import __version__
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.diagnostics import DEFAULT_EVERY as DIAGNOSE_EVERY
from lhl_mujoco.runs.executor import Executor
from lhl_mujoco.runs.keys import spec_key
from lhl_mujoco.runs.rundir import RunDirectory, check_name
from lhl_mujoco.runs.scenario import MAX_SEEDS, DiagnosticsTable, check_size, load_scenario, read_toml
from lhl_mujoco.runs.spec import BACKENDS, DEFAULT_BACKEND, RunSpec, run_spec

__all__ = ["SweepSpec", "load_sweep", "count_units", "sweep_units", "run_sweep", "MAX_UNITS"]

Scalar = StrictBool | StrictInt | StrictFloat | StrictStr
MAX_UNITS = 100_000


#: What the heat map shows in each square (``[plot] value``).
PLOT_VALUES = ("rms_reduction", "tail", "feedforward_within")


class PlotAxes(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    x: StrictStr
    y: StrictStr
    value: Literal[PLOT_VALUES] = "rms_reduction"


class SweepSpec(BaseModel):
    """A validated sweep file; unknown keys and wrong types are errors naming the key.

    Parameters
    ----------
    name : str
        The sweep's name (a safe file-name stem; it names the run directory).
    seeds : int or list of int
        A count N (seeds 0..N-1; default 1) or a list of distinct seeds >= 0; at most ``MAX_SEEDS``.
    presets : list of str
        The presets each cell runs (default ``["stable"]``).
    baseline : str, optional
        A preset run with the same overrides and seeds in every cell, for paired reductions.
    scenarios : list of str
        Scenario files (relative to the sweep file); none (default) = the paper's three tasks.
    steps : list of int
        Samples per task of the paper's schedule (default [3000, 3000, 4000]; a scenario gives its own).
    plant : {'mujoco', 'analytic'}
        The engine (default 'mujoco').
    backend : {'numba', 'numpy'}
        Who runs the controller's step (default 'numba').
    grid : dict of str to list
        Configuration keys (``"actor.alpha_u"``) and the values to sweep; every combination is a cell.
        Each key and value is checked against the configuration.
    plot : PlotAxes, optional
        ``{x = KEY, y = KEY, value = V}``: the two axes of the heat map and what its squares show:
        ``'rms_reduction'`` (default: the last task's paired RMS reduction against the baseline, or the
        method's RMS without one), ``'tail'`` (the method's noise-free tail RMS on the last task) or
        ``'feedforward_within'`` (the method's seeds whose learned feed-forward is within 10 % of the
        holding torque at every task's operating point; needs the diagnostic).
    diagnostics : DiagnosticsTable, optional
        ``{every, mc_states, fixed_point_steps}`` of the critic / actor diagnostic
        (:mod:`lhl_mujoco.runs.diagnostics`) for every learning run; absent = each scenario's own
        ``[diagnostics]`` table, and ``every = 100`` for the paper's schedule. On the paper arm it
        adds about half a compiled run's time; ``every = 0`` turns it off.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: StrictStr
    seeds: StrictInt | list[StrictInt] = 1
    presets: list[StrictStr] = Field(default_factory=lambda: ["stable"], min_length=1)
    baseline: StrictStr | None = None
    scenarios: list[StrictStr] = Field(default_factory=list)
    steps: list[StrictInt] = Field(default_factory=lambda: [3000, 3000, 4000], min_length=1)
    plant: Literal["mujoco", "analytic"] = "mujoco"
    backend: StrictStr = DEFAULT_BACKEND
    grid: dict[str, list[Scalar]] = Field(default_factory=dict)
    plot: PlotAxes | None = None
    diagnostics: DiagnosticsTable | None = None

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        return check_name(v, "name")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v):
        if isinstance(v, int):
            if v < 1:
                raise ValueError("a seed count must be >= 1")
            if v > MAX_SEEDS:
                raise ValueError(f"{v} seeds is more than the {MAX_SEEDS} a sweep takes")
            return list(range(v))
        if len(v) > MAX_SEEDS:
            raise ValueError(f"{len(v)} seeds is more than the {MAX_SEEDS} a sweep takes")
        if not v or len(set(v)) != len(v) or min(v) < 0:
            raise ValueError("seeds must be a non-empty list of unique non-negative integers")
        return v

    @field_validator("presets")
    @classmethod
    def _presets(cls, v):
        for p in v:
            if p not in PRESETS:
                raise ValueError(f"unknown preset {p!r}")
        if len(set(v)) != len(v):
            raise ValueError("presets repeat")
        return v

    @field_validator("baseline")
    @classmethod
    def _baseline(cls, v):
        if v is not None and v not in PRESETS:
            raise ValueError(f"unknown preset {v!r}")
        return v

    @field_validator("steps")
    @classmethod
    def _steps(cls, v):
        if min(v) <= 0:
            raise ValueError("steps must be positive")
        return v

    @field_validator("backend")
    @classmethod
    def _backend(cls, v):
        if v not in BACKENDS:
            raise ValueError(f"unknown backend {v!r}; expected one of {', '.join(BACKENDS)}")
        return v

    @field_validator("grid")
    @classmethod
    def _grid(cls, v):
        base = get_preset("stable")
        for key, values in v.items():
            if not values:
                raise ValueError(f"{key}: needs at least one value")
            if len({json.dumps(x) for x in values}) != len(values):
                raise ValueError(f"{key}: values repeat")
            for x in values:
                try:
                    base.replace(**{key: x})
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"{key} = {x!r}: {exc}") from None
        return v

    def axes(self) -> list[str]:
        """The sweep's axes: preset, scenario (when several) and the grid keys."""
        return (["preset"] if len(self.presets) > 1 else []) + (["scenario"] if len(self.scenarios) > 1 else []) + list(self.grid)


def _error(exc: ValidationError, source: str) -> ConfigError:
    e = exc.errors()[0]
    where = ".".join(str(p) for p in e["loc"]) or "(top level)"
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        msg = "unknown key"
    return ConfigError(f"{source}: {where}: {msg}")


def load_sweep(path) -> tuple[SweepSpec, Path]:
    """Parse and validate a sweep file.

    Parameters
    ----------
    path : str or os.PathLike
        The TOML file.

    Returns
    -------
    (SweepSpec, pathlib.Path)
        The sweep, and the file's directory (scenario paths are relative to it).

    Raises
    ------
    ConfigError
        One line naming the key.
    """
    path = Path(path)
    raw = read_toml(path, "sweep", ConfigError)
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as exc:
        raise _error(exc, str(path)) from None
    dg = spec.diagnostics
    if dg is not None:
        for key in ("mc_states", "fixed_point_steps"):
            if getattr(dg, key) and not dg.every:
                raise ConfigError(f"{path}: diagnostics.{key} = {getattr(dg, key)} needs the diagnostic on (diagnostics.every > 0, got 0)")
    if spec.plot is not None:
        if spec.plot.value == "feedforward_within" and dg is not None and not dg.every:
            raise ConfigError(f"{path}: plot.value = 'feedforward_within' needs the diagnostic on (diagnostics.every > 0, got 0)")
        for k in (spec.plot.x, spec.plot.y):
            if k not in spec.axes():
                raise ConfigError(f"{path}: plot: {k!r} is not an axis of the sweep (axes: {', '.join(spec.axes()) or 'none'})")
    return spec, path.parent


def count_units(spec: SweepSpec) -> int:
    """The number of runs of a sweep, counted without building any (presets x scenarios x grid x seeds x roles).

    Parameters
    ----------
    spec : SweepSpec

    Returns
    -------
    int
    """
    grid = math.prod(len(v) for v in spec.grid.values())
    return len(spec.presets) * max(1, len(spec.scenarios)) * grid * len(_seeds(spec)) * (2 if spec.baseline else 1)


def _seeds(spec: SweepSpec) -> list:
    """The sweep's seeds (an unset ``seeds`` keeps its default count, 1, unvalidated)."""
    return spec.seeds if isinstance(spec.seeds, list) else list(range(spec.seeds))


def sweep_units(spec: SweepSpec, base_dir: Path = Path(".")) -> list[dict]:
    """Every run of the sweep: ``{"key", "cell", "axes", "role", "spec"}``, in a stable order.

    The cell is keyed by its preset, scenario, overrides and baseline; the run by
    :func:`~lhl_mujoco.runs.keys.spec_key` of its RunSpec and its scenario file, so a changed
    setting, model or scenario is a new run, never a stale hit.

    Parameters
    ----------
    spec : SweepSpec
    base_dir : path-like
        The folder the scenario paths are relative to (the sweep file's; default the cwd).

    Returns
    -------
    list of dict

    Raises
    ------
    ConfigError
        More than :data:`MAX_UNITS` runs, or runs too long for memory (counted first).
    """
    n = count_units(spec)
    if n > MAX_UNITS:
        raise ConfigError(f"the sweep has {n} runs; more than {MAX_UNITS} is refused (split it)")
    if not spec.scenarios:
        check_size(sum(spec.steps), 4, 2, 1, "steps")
    scenarios = [None] if not spec.scenarios else list(spec.scenarios)
    keys = list(spec.grid)
    units = []
    for preset in spec.presets:
        for scen in scenarios:
            common = dict(plant=spec.plant, backend=spec.backend, steps=tuple(spec.steps))
            inputs = ()
            diag = (DIAGNOSE_EVERY, 0, 0)
            if scen is not None:
                sp = (base_dir / scen) if not Path(scen).is_absolute() else Path(scen)
                sc = load_scenario(sp)  # checks its sizes too
                inputs = (sp,)
                common.update(tasks=sc.tasks, steps=tuple(t["steps"] for t in sc.tasks), x0=sc.x0, model_path=sc.model,
                              g_source=sc.g_source)
                diag = sc.diagnose
                if spec.plant == "analytic" and sc.model:
                    raise ConfigError(f"scenario {scen}: plant = 'analytic' needs the paper's arm")
            if spec.diagnostics is not None:
                diag = (spec.diagnostics.every, spec.diagnostics.mc_states, spec.diagnostics.fixed_point_steps)
            common.update(diagnose_every=diag[0], diagnose_mc=diag[1], diagnose_fixed_point=diag[2])
            for combo in _product([spec.grid[k] for k in keys]):
                overrides = tuple(zip(keys, combo))
                axes = {"preset": preset, "scenario": scen or "paper", **{k: v for k, v in overrides}}
                cell = _key({"preset": preset, "scenario": scen, "overrides": overrides, "baseline": spec.baseline, "common": common})
                roles = [("method", preset)] + ([("baseline", spec.baseline)] if spec.baseline else [])
                for seed in _seeds(spec):
                    for role, controller in roles:
                        rs = RunSpec(label=f"{role}:{controller}", controller=controller, seed=int(seed), overrides=overrides, **common)
                        units.append({"key": spec_key(rs, inputs), "cell": cell, "axes": axes, "role": role, "spec": rs})
    return units


def _product(lists):
    """itertools.product, lazily (the count was checked before)."""
    if not lists:
        yield ()
        return
    for head in lists[0]:
        for rest in _product(lists[1:]):
            yield (head, *rest)


def _key(obj) -> str:
    blob = json.dumps(obj, sort_keys=True, default=str)
    return hashlib.sha256(f"{__version__}\n{blob}".encode()).hexdigest()[:16]


def _run_unit(rs: RunSpec, evaluate) -> dict:
    t0 = time.perf_counter()
    rec = run_spec(rs)
    return {"metrics": evaluate(rec), "backend": rec.meta.get("backend"), "wall_s": time.perf_counter() - t0}


def _local(todo, workers, done, progress, lost):
    fn = todo[0][1] if todo else None
    with Executor(min(workers, max(1, len(todo)))) as ex:
        lost += ex.run(fn, [u["spec"] for u, _ in todo], on_result=lambda i, res: done(todo[i][0], res), progress=progress)


def _ray(todo, workers, done, address):
    try:
        import ray
    except ImportError:
        raise ConfigError("--engine ray needs Ray: pip install 'lhl-mujoco[ray]'") from None
    started = not ray.is_initialized()
    if started:
        kw = {"address": address} if address else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, ignore_reinit_error=True, **kw)
    remote = ray.remote(num_cpus=1)(_run_unit)
    refs = {remote.remote(u["spec"], fn.keywords["evaluate"]): u for u, fn in todo}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for r in ready:
                done(refs.pop(r), ray.get(r))
    except BaseException:
        for r in refs:
            ray.cancel(r, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def run_sweep(path, out, *, evaluate, merge, engine: str = "local", workers: int = 1, address: str | None = None,
              progress: bool = True) -> dict:
    """Run (or resume) a sweep into ``out`` and merge its results.

    Parameters
    ----------
    path : str or os.PathLike
        The sweep file.
    out : str or os.PathLike
        The sweep directory. A directory holding a sweep with other settings, a run, or
        anything lhl-mujoco did not write is refused before anything runs.
    evaluate : callable
        ``evaluate(record) -> dict``, run in the worker on each finished rollout (its result is
        the unit's ``metrics``); a top-level function (it is pickled).
    merge : callable
        ``merge(spec, units, out) -> dict``: the merged metrics (it may write tables and figures
        into ``out``); called after the units ran.
    engine : {'local', 'ray'}
        The executor's worker processes, or Ray.
    workers : int
        Processes (local), or CPUs of a Ray instance started here (ignored with ``address``).
    address : str, optional
        A running Ray cluster: ``'auto'`` or ``'HOST:PORT'``.
    progress : bool
        A tqdm bar.

    Returns
    -------
    dict
        ``{"ran": runs executed now, "skipped": runs found done, "lost": runs whose worker died,
        "metrics": merged metrics}``.
    """
    if engine not in ("local", "ray"):
        raise ConfigError(f"--engine must be 'local' or 'ray', got {engine!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers must be a positive integer, got {workers!r}")
    spec, base = load_sweep(path)
    units = sweep_units(spec, base)  # counted, then built: all before --out is touched
    out = Path(out)
    ident = {"sweep": spec.model_dump(mode="json"), "version": __version__}
    idfile = out / "sweep.json"
    RunDirectory(out, kind="sweep", resume=True).check()
    if idfile.is_file() and _read_json(idfile) != ident:
        raise ConfigError(f"--out {out} holds a sweep with other settings; choose another directory")
    rd = RunDirectory.open(out, kind="sweep", resume=True)
    lost: list = []
    with rd:
        if idfile.is_file() and _read_json(idfile) != ident:  # again, under the lock
            raise ConfigError(f"--out {out} holds a sweep with other settings; choose another directory")
        if not idfile.is_file():
            rd.write_text("sweep.json", json.dumps(ident, indent=2) + "\n")
        todo = [u for u in units if not (out / "units" / f"{u['key']}.json").is_file()]
        skipped = len(units) - len(todo)

        def done(u, res):
            row = {"key": u["key"], "cell": u["cell"], "axes": u["axes"], "role": u["role"], "controller": u["spec"].controller,
                   "seed": u["spec"].seed, **res}
            rd.write_text(f"units/{u['key']}.json", json.dumps(row, allow_nan=False))

        fn = functools.partial(_run_unit, evaluate=evaluate)
        t0 = time.perf_counter()
        if engine == "ray":
            _ray([(u, fn) for u in todo], workers, done, address)
        else:
            _local([(u, fn) for u in todo], workers, done, f"sweep {spec.name}" if progress and todo else None, lost)
        metrics = merge(spec, units, out)
        metrics["wall_s"] = time.perf_counter() - t0
        lost_units = [{"key": todo[x.index]["key"], "axes": todo[x.index]["axes"], "role": todo[x.index]["role"],
                       "seed": todo[x.index]["spec"].seed, "why": x.why} for x in lost]
        metrics["engine"] = {"name": engine, "workers": workers, "address": address, "ran": len(todo) - len(lost), "skipped": skipped,
                             "lost": lost_units}
        rd.write_json("metrics.json", metrics)
        n_done = sum((out / "units" / f"{u['key']}.json").is_file() for u in units)
        complete = n_done == len(units)
        rd.finish(command=f"lhl-mujoco sweep {path} --out {out}", versions={"lhl_mujoco": __version__}, complete=complete,
                  reason="" if complete else f"{len(units) - n_done} of {len(units)} runs are missing "
                                             f"({len(lost)} lost with their worker); rerun the sweep to run them")
    return {"ran": len(todo) - len(lost), "skipped": skipped, "lost": lost_units, "metrics": metrics}


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None
