"""Sweep results: the units a sweep ran (:mod:`lhl_mujoco.runs.sweep`, the engine) merged into
tables and the heat map.

Outputs: ``results.csv`` (one row per cell, seed, role and task), ``metrics.json`` (per cell:
per-task mean ± sd with n, and the method's paired reductions against the baseline), and
``sweep_heatmap.png`` / ``.svg`` (the last task's RMS reduction over the two plot axes, with
seeds improved / n in each square).

:func:`run_sweep` runs a sweep with these: each unit scored by
:func:`~lhl_mujoco.analysis.metrics.record_metrics`, the units merged by :func:`merge`.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lhl_mujoco import __version__
from lhl_mujoco.analysis.metrics import percent_reduction, record_metrics, summarize
from lhl_mujoco.runs import sweep as _engine
from lhl_mujoco.runs.rundir import atomic_path
from lhl_mujoco.runs.sweep import SweepSpec, load_sweep, sweep_units

__all__ = ["run_sweep", "merge", "plot_sweep_heatmap", "load_sweep", "sweep_units", "SweepSpec"]


def run_sweep(path, out, **kw) -> dict:
    """Run (or resume) a sweep: :func:`lhl_mujoco.runs.sweep.run_sweep` with each unit scored by
    :func:`~lhl_mujoco.analysis.metrics.record_metrics` and the units merged by :func:`merge`.

    Parameters
    ----------
    path, out : str or os.PathLike
        The sweep file and its directory.
    **kw
        ``engine``, ``workers``, ``address``, ``progress``: see :func:`lhl_mujoco.runs.sweep.run_sweep`.

    Returns
    -------
    dict
        ``{"ran", "skipped", "lost", "metrics"}``.
    """
    return _engine.run_sweep(path, out, evaluate=record_metrics, merge=merge, **kw)


def merge(spec: SweepSpec, units: list[dict], out: Path) -> dict:
    """Merge the finished runs into ``results.csv``, the per-cell metrics and the heat map.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    units : list of dict
        :func:`~lhl_mujoco.runs.sweep.sweep_units`.
    out : pathlib.Path
        The sweep directory (its ``units/`` are read; the tables and the figure are written there).

    Returns
    -------
    dict
        The merged metrics.
    """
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
