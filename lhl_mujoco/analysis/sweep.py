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
    "actor.lr" = [0.01, 0.02, 0.05]
    "critic.inner_iterations" = [0, 3, 10]

    [plot]                          # the heat map's axes (grid keys, "preset" or "scenario")
    x = "actor.lr"
    y = "critic.inner_iterations"

Every run (cell x seed x role) is a :class:`~lhl_mujoco.runs.spec.RunSpec`, keyed by a content
hash of the spec and the package version. Its metrics are written to ``units/<key>.json`` as
soon as it finishes, so a rerun of a killed sweep skips what is done. The engine is a local
process pool, or Ray (``engine="ray"``, ``address="auto"`` or ``"HOST:PORT"``) for a cluster;
neither is a scheduler of this package's own.

Outputs: ``results.csv`` (one row per cell, seed, role and task), ``metrics.json`` (per cell:
per-task mean ± sd with n, and the method's paired reductions against the baseline), and
``sweep_heatmap.png`` / ``.svg`` (the last task's RMS reduction over the two plot axes, with
seeds improved / n in each square).
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import itertools
import json
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, StrictStr, ValidationError, field_validator
from tqdm import tqdm

from lhl_mujoco import __version__
from lhl_mujoco.analysis.metrics import percent_reduction, record_metrics, summarize
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.rundir import atomic_path, check_name
from lhl_mujoco.runs.scenario import load_scenario, read_toml
from lhl_mujoco.runs.spec import BACKENDS, DEFAULT_BACKEND, RunSpec, run_spec

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

__all__ = ["SweepSpec", "load_sweep", "sweep_units", "run_sweep", "merge"]

Scalar = StrictBool | StrictInt | StrictFloat | StrictStr
MAX_UNITS = 100_000


class PlotAxes(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    x: StrictStr
    y: StrictStr


class SweepSpec(BaseModel):
    """A validated sweep file; unknown keys and wrong types are errors naming the key."""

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
            return list(range(v))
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
    if spec.plot is not None:
        for k in (spec.plot.x, spec.plot.y):
            if k not in spec.axes():
                raise ConfigError(f"{path}: plot: {k!r} is not an axis of the sweep (axes: {', '.join(spec.axes()) or 'none'})")
    return spec, path.parent


def _key(obj) -> str:
    blob = json.dumps(obj, sort_keys=True, default=str)
    return hashlib.sha256(f"{__version__}\n{blob}".encode()).hexdigest()[:16]


def sweep_units(spec: SweepSpec, base_dir: Path = Path(".")) -> list[dict]:
    """Every run of the sweep: ``{"key", "cell", "axes", "role", "spec"}``, in a stable order.

    The cell is keyed by its preset, scenario, overrides and baseline; the run by the content of
    its RunSpec (and the package version), so a changed setting is a new run, never a stale hit.
    """
    scenarios = [None] if not spec.scenarios else list(spec.scenarios)
    keys = list(spec.grid)
    combos = list(itertools.product(*(spec.grid[k] for k in keys))) if keys else [()]
    n = len(spec.presets) * len(scenarios) * len(combos) * len(spec.seeds) * (2 if spec.baseline else 1)
    if n > MAX_UNITS:
        raise ConfigError(f"the sweep has {n} runs; more than {MAX_UNITS} is refused (split it)")
    units = []
    for preset, scen, combo in itertools.product(spec.presets, scenarios, combos):
        overrides = tuple(zip(keys, combo))
        common = dict(plant=spec.plant, backend=spec.backend, steps=tuple(spec.steps))
        if scen is not None:
            sc = load_scenario((base_dir / scen) if not Path(scen).is_absolute() else scen)
            common.update(tasks=sc.tasks, steps=tuple(t["steps"] for t in sc.tasks), x0=sc.x0, model_path=sc.model,
                          g_source=sc.g_source)
            if spec.plant == "analytic" and sc.model:
                raise ConfigError(f"scenario {scen}: plant = 'analytic' needs the paper's arm")
        axes = {"preset": preset, "scenario": scen or "paper", **{k: v for k, v in overrides}}
        cell = _key({"preset": preset, "scenario": scen, "overrides": overrides, "baseline": spec.baseline, "common": common})
        roles = [("method", preset)] + ([("baseline", spec.baseline)] if spec.baseline else [])
        for seed in spec.seeds:
            for role, controller in roles:
                rs = RunSpec(label=f"{role}:{controller}", controller=controller, seed=int(seed), overrides=overrides, **common)
                units.append({"key": _key(dataclasses.asdict(rs)), "cell": cell, "axes": axes, "role": role, "spec": rs})
    return units


def _run_unit(rs: RunSpec) -> dict:
    t0 = time.perf_counter()
    rec = run_spec(rs)
    return {"metrics": record_metrics(rec), "backend": rec.meta.get("backend"), "wall_s": time.perf_counter() - t0}


def _local(todo, workers, done):
    if workers <= 1:
        for u in todo:
            done(u, _run_unit(u["spec"]))
        return
    ex = ProcessPoolExecutor(max_workers=workers)
    try:
        pending = {ex.submit(_run_unit, u["spec"]): u for u in todo}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                done(pending.pop(f), f.result())
    except BaseException:
        for p in list(getattr(ex, "_processes", {}).values()):  # stop the workers now, not after their runs
            p.terminate()
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown()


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
    refs = {remote.remote(u["spec"]): u for u in todo}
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


def run_sweep(path, out, *, engine: str = "local", workers: int = 1, address: str | None = None, progress: bool = True) -> dict:
    """Run (or resume) a sweep into ``out`` and merge its results.

    Parameters
    ----------
    path : str or os.PathLike
        The sweep file.
    out : str or os.PathLike
        The sweep directory. A directory holding a sweep with other settings is refused.
    engine : {'local', 'ray'}
        A local process pool, or Ray.
    workers : int
        Processes (local), or CPUs of a Ray instance started here (ignored with ``address``).
    address : str, optional
        A running Ray cluster: ``'auto'`` or ``'HOST:PORT'``.
    progress : bool
        A tqdm bar.

    Returns
    -------
    dict
        ``{"ran": runs executed now, "skipped": runs found done, "metrics": merged metrics}``.
    """
    if engine not in ("local", "ray"):
        raise ConfigError(f"--engine must be 'local' or 'ray', got {engine!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers must be a positive integer, got {workers!r}")
    spec, base = load_sweep(path)
    units = sweep_units(spec, base)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a directory")
    (out / "units").mkdir(parents=True, exist_ok=True)
    ident = {"sweep": spec.model_dump(mode="json"), "version": __version__}
    idfile = out / "sweep.json"
    if idfile.exists():
        if json.loads(idfile.read_text()) != ident:
            raise ConfigError(f"--out {out} holds a sweep with other settings; choose another directory")
    else:
        with atomic_path(idfile) as tmp:
            tmp.write_text(json.dumps(ident, indent=2) + "\n")
    todo = [u for u in units if not (out / "units" / f"{u['key']}.json").is_file()]
    skipped = len(units) - len(todo)
    bar = None
    if progress and todo:
        bar = tqdm(total=len(todo), desc=f"sweep {spec.name}", unit="run", dynamic_ncols=True)

    def done(u, res):
        row = {"key": u["key"], "cell": u["cell"], "axes": u["axes"], "role": u["role"], "controller": u["spec"].controller,
               "seed": u["spec"].seed, **res}
        with atomic_path(out / "units" / f"{u['key']}.json") as tmp:
            tmp.write_text(json.dumps(row, allow_nan=False))
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    try:
        if engine == "ray":
            _ray(todo, workers, done, address)
        else:
            _local(todo, workers, done)
    finally:
        if bar is not None:
            bar.close()
    metrics = merge(spec, units, out)
    metrics["wall_s"] = time.perf_counter() - t0
    metrics["engine"] = {"name": engine, "workers": workers, "address": address, "ran": len(todo), "skipped": skipped}
    with atomic_path(out / "metrics.json") as tmp:
        tmp.write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    return {"ran": len(todo), "skipped": skipped, "metrics": metrics}


def merge(spec: SweepSpec, units: list[dict], out: Path) -> dict:
    """Merge the finished runs into ``results.csv``, the per-cell metrics and the heat map."""
    rows, cells = [], {}
    for u in units:
        f = out / "units" / f"{u['key']}.json"
        if not f.is_file():
            continue
        r = json.loads(f.read_text())
        m = r["metrics"]
        for t in m["tasks"]:
            rows.append({"cell": u["cell"], **{f"axis:{k}": v for k, v in u["axes"].items()}, "role": u["role"],
                         "controller": r["controller"], "seed": r["seed"], "task": t["task"] + 1, "rms_error": t["rms_error"],
                         "final_rms_error": t["final_rms_error"], "cost": t["cost"], "diverged": t["diverged"],
                         "backend": r.get("backend"), "run": u["key"]})
        c = cells.setdefault(u["cell"], {"axes": u["axes"], "runs": {}})
        c["runs"].setdefault(u["role"], {})[r["seed"]] = m
    if rows:
        fields = list(dict.fromkeys(k for row in rows for k in row))
        with atomic_path(out / "results.csv") as tmp, open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=fields)
            w.writeheader()
            w.writerows(rows)
    summary = {}
    for key, c in cells.items():
        entry = {"axes": c["axes"], "roles": {}}
        for role, by_seed in c["runs"].items():
            n_tasks = max(len(m["tasks"]) for m in by_seed.values())
            entry["roles"][role] = {
                "n_seeds": len(by_seed),
                "n_diverged": sum(m["diverged_at"] is not None for m in by_seed.values()),
                "tasks": [{k: summarize(m["tasks"][i][k] if i < len(m["tasks"]) else None for m in by_seed.values())
                           for k in ("rms_error", "final_rms_error", "cost")} for i in range(n_tasks)],
                "total_cost": summarize(m["total"]["cost"] for m in by_seed.values()),
            }
        meth, base = c["runs"].get("method", {}), c["runs"].get("baseline", {})
        paired = sorted(set(meth) & set(base))
        if paired:
            last = min(len(meth[s]["tasks"]) for s in paired) - 1
            red = [percent_reduction(meth[s]["tasks"][last]["rms_error"], base[s]["tasks"][last]["rms_error"]) for s in paired]
            tot = [percent_reduction(meth[s]["total"]["cost"], base[s]["total"]["cost"]) for s in paired]
            entry["last_task_rms_reduction"] = {**summarize(red), "n_improved": int(sum(v is not None and v > 0 for v in red)),
                                                "task": last + 1}
            entry["total_cost_reduction"] = {**summarize(tot), "n_improved": int(sum(v is not None and v > 0 for v in tot))}
        summary[key] = entry
    metrics = {"name": spec.name, "version": __version__, "sweep": spec.model_dump(mode="json"), "n_runs": len(units),
               "n_done": sum(len(r) for c in cells.values() for r in c["runs"].values()), "cells": summary}
    if spec.plot is not None and summary:
        metrics["figure"] = [str(p.name) for p in plot_sweep_heatmap(metrics, spec.plot.x, spec.plot.y, out / "sweep_heatmap.png")]
    return metrics


def plot_sweep_heatmap(metrics: dict, x: str, y: str, path) -> list[Path]:
    """Heat map of the last task's RMS reduction (method vs baseline) over axes ``x`` and ``y``.

    One panel per combination of the other axes (at most 6). Each square shows the mean
    reduction (%) and seeds improved / n; squares without a baseline show the method's RMS.

    Parameters
    ----------
    metrics : dict
        :func:`merge`'s output.
    x, y : str
        Axes of the sweep (grid keys, ``preset`` or ``scenario``).
    path : str or os.PathLike
        The PNG; an SVG is written beside it.

    Returns
    -------
    list of pathlib.Path
        The PNG and SVG paths.
    """
    cells = list(metrics["cells"].values())
    others = sorted({k for c in cells for k in c["axes"]} - {x, y, "preset", "scenario"} | {k for k in ("preset", "scenario") if k not in (x, y) and len({str(c["axes"][k]) for c in cells}) > 1})
    groups: dict = {}
    for c in cells:
        groups.setdefault(tuple((k, str(c["axes"].get(k))) for k in others), []).append(c)
    panels = list(groups.items())[:6]
    fig = Figure(figsize=(4.8 * len(panels), 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(1, len(panels), squeeze=False)[0]
    have_base = any("last_task_rms_reduction" in c for c in cells)
    vals = [c["last_task_rms_reduction"]["mean"] if have_base else c["roles"]["method"]["tasks"][-1]["rms_error"]["mean"] for c in cells
            if (c.get("last_task_rms_reduction") if have_base else c["roles"].get("method"))]
    vals = [v for v in vals if v is not None]
    lim = max([abs(v) for v in vals] + [1.0])
    im = None
    for ax, (gkey, group) in zip(axs, panels):
        xs = sorted({c["axes"][x] for c in group}, key=_sortkey)
        ys = sorted({c["axes"][y] for c in group}, key=_sortkey)
        grid = np.full((len(ys), len(xs)), np.nan)
        for c in group:
            i, j = ys.index(c["axes"][y]), xs.index(c["axes"][x])
            if have_base and "last_task_rms_reduction" in c:
                r = c["last_task_rms_reduction"]
                grid[i, j] = np.nan if r["mean"] is None else r["mean"]
                text = "n/a" if r["mean"] is None else f"{r['mean']:+.1f} %\n{r['n_improved']}/{r['n']}"
            else:
                s = c["roles"]["method"]["tasks"][-1]["rms_error"]
                grid[i, j] = np.nan if s["mean"] is None else s["mean"]
                text = "n/a" if s["mean"] is None else f"{s['mean']:.3f}\nn={s['n']}"
            dark = have_base and np.isfinite(grid[i, j]) and abs(grid[i, j]) > 0.6 * lim
            ax.text(j, i, text, ha="center", va="center", fontsize=9, color="white" if dark else "black")
        if have_base:
            im = ax.imshow(grid, cmap="RdBu", vmin=-lim, vmax=lim, origin="lower", aspect="auto")
        else:
            im = ax.imshow(grid, cmap="viridis", origin="lower", aspect="auto")
        ax.set_xticks(range(len(xs)), [str(v) for v in xs])
        ax.set_yticks(range(len(ys)), [str(v) for v in ys])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        if gkey:
            ax.set_title(", ".join(f"{k} = {v}" for k, v in gkey), fontsize=10)
    task = next((c["last_task_rms_reduction"]["task"] for c in cells if "last_task_rms_reduction" in c), None)
    if have_base:
        fig.colorbar(im, ax=list(axs), label=f"task-{task} RMS reduction (%)", shrink=0.9)
        fig.suptitle(f"sweep {metrics['name']}: {metrics['sweep']['presets'][0] if len(metrics['sweep']['presets']) == 1 else 'method'} "
                     f"vs {metrics['sweep']['baseline']}\nsquares: mean over paired seeds; seeds improved / n", fontsize=11)
    else:
        fig.colorbar(im, ax=list(axs), label="last-task RMS ||e|| (rad)", shrink=0.9)
        fig.suptitle(f"sweep {metrics['name']}: last-task RMS, mean over seeds", fontsize=11)
    path = Path(path)
    outs = []
    for p, fmt in ((path, "png"), (path.with_suffix(".svg"), "svg")):
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=120, format=fmt)
        outs.append(p)
    return outs


def _sortkey(v):
    return (0, float(v), "") if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0.0, str(v))
