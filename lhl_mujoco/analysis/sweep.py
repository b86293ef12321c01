"""Sweep results: the units a sweep ran (:mod:`lhl_mujoco.runs.sweep`, the engine) merged into
tables and the heat map.

Outputs: ``results.csv`` (one row per cell, seed, role and task, with the diagnostic's verdicts at
the task's operating point: feed-forward within 10 %, critic gain of the true sign, clipped share),
``metrics.json`` (per cell: per-task mean ± sd with n, the diagnostic's per-task summary, and the
method's paired reductions against the baseline), and ``sweep_heatmap.png`` / ``.svg`` (the
``[plot] value`` over the two plot axes: the last task's RMS reduction with seeds improved / n, the
noise-free tail, or the seeds whose feed-forward is right at every point).

:func:`run_sweep` runs a sweep with these: each unit scored by :func:`evaluate` (the
:func:`~lhl_mujoco.analysis.metrics.record_metrics` and the diagnostic's operating points), the
units merged by :func:`merge`.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lhl_mujoco import __version__
from lhl_mujoco.analysis.diagnostics import FF_TOLERANCE, summarize_operating_points
from lhl_mujoco.analysis.metrics import percent_reduction, record_metrics, summarize
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs import sweep as _engine
from lhl_mujoco.runs.record import jsonable
from lhl_mujoco.runs.rundir import atomic_path
from lhl_mujoco.runs.sweep import SweepSpec, load_sweep, sweep_units

__all__ = ["run_sweep", "evaluate", "merge", "plot_sweep_heatmap", "load_sweep", "sweep_units", "SweepSpec"]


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
    return _engine.run_sweep(path, out, evaluate=evaluate, merge=merge, **kw)


def evaluate(record) -> dict:
    """A sweep unit's scores: :func:`~lhl_mujoco.analysis.metrics.record_metrics` and, for a run
    with the diagnostic, its ``operating_points`` (one entry per task, as in a run's metrics.json).

    Parameters
    ----------
    record : Record
        A finished rollout.

    Returns
    -------
    dict
        JSON-able.
    """
    m = record_metrics(record)
    d = record.meta.get("diagnostics") if isinstance(record.meta, dict) else None
    if d and d.get("operating_points"):
        m["operating_points"] = jsonable(d["operating_points"])
    return m


def _verdicts(op: dict | None) -> dict:
    """One run's diagnostic at one task's point, as results.csv's scalar columns (the verdicts of
    :func:`~lhl_mujoco.analysis.diagnostics.summarize_operating_points` for that one run)."""
    if not op:
        return {"feedforward_within": None, "feedforward_error": None, "gain_sign_right": None, "clipped_fraction": None}
    row = summarize_operating_points([[op]])[0]
    within = err = None
    if row["n_feedforward_within"] is not None and row["feedforward"] is not None:
        within = bool(row["n_feedforward_within"])
        judged = np.asarray(row["feedforward_judged"], bool)
        g = np.asarray(row["holding_torque"], float)[judged]
        err = float(np.max(np.abs(np.asarray(row["feedforward"], float)[judged] - g) / np.abs(g)))
    sign = bool(row["n_gain_sign_right"]) if row["gain_critic"] is not None and row["gain_true"] is not None else None
    return {"feedforward_within": within, "feedforward_error": err, "gain_sign_right": sign,
            "clipped_fraction": row["clipped_fraction"]}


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
        ops = {int(o["task"]): o for o in m.get("operating_points") or []}
        for t in m["tasks"]:
            rows.append({"cell": u["cell"], **{f"axis:{k}": v for k, v in u["axes"].items()}, "role": u["role"],
                         "controller": r["controller"], "seed": r["seed"], "task": t["task"] + 1, "rms_error": t["rms_error"],
                         "final_rms_error": t["final_rms_error"], "cost": t["cost"], "diverged": t["diverged"],
                         **_verdicts(ops.get(int(t["task"]))), "backend": r.get("backend"), "run": u["key"]})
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
            good = [m for m in by_seed.values() if m["diverged_at"] is None]
            ops = summarize_operating_points([m.get("operating_points") for m in good])
            if ops:
                entry["roles"][role]["operating_points"] = ops
                entry["roles"][role]["feedforward_within_all"] = _within_all([m.get("operating_points") for m in good])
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
        metrics["figure"] = [str(p.name) for p in plot_sweep_heatmap(metrics, spec.plot.x, spec.plot.y, out / "sweep_heatmap.png",
                                                                     spec.plot.value)]
    return metrics


def _within_all(per: list) -> dict | None:
    """Seeds whose feed-forward is within FF_TOLERANCE at every task's point that carries gravity:
    ``{"n_within", "n"}``; None when no run has the diagnostic or no point is judged."""
    per = [p for p in per if p]
    if not per:
        return None
    n_within, judged_any = 0, False
    for ops in per:
        verdicts = [_verdicts(o)["feedforward_within"] for o in ops]
        judged = [v for v in verdicts if v is not None]
        judged_any |= bool(judged)
        n_within += bool(judged) and all(judged)
    return {"n_within": int(n_within), "n": len(per)} if judged_any else None


def _square(c: dict, value: str, have_base: bool):
    """A heat-map square: (number or nan, text)."""
    if value == "rms_reduction" and have_base:
        r = c.get("last_task_rms_reduction")
        if not r or r["mean"] is None:
            return np.nan, "n/a"
        return r["mean"], f"{r['mean']:+.1f} %\n{r['n_improved']}/{r['n']}"
    meth = c["roles"].get("method")
    if not meth:
        return np.nan, "n/a"
    if value == "feedforward_within":
        w = meth.get("feedforward_within_all")
        if not w:
            return np.nan, "n/a"
        return w["n_within"] / w["n"], f"{w['n_within']}/{w['n']}"
    s = meth["tasks"][-1]["final_rms_error" if value == "tail" else "rms_error"]
    if s["mean"] is None:
        return np.nan, "n/a"
    return s["mean"], f"{s['mean']:.3f}\nn={s['n']}"


def plot_sweep_heatmap(metrics: dict, x: str, y: str, path, value: str = "rms_reduction") -> list[Path]:
    """Heat map over axes ``x`` and ``y`` of the last task's RMS reduction (method vs baseline), the
    method's noise-free tail, or its seeds with the feed-forward right at every operating point.

    One panel per combination of the other axes (at most 6). With ``value='rms_reduction'`` each
    square shows the mean reduction (%) and seeds improved / n (without a baseline: the method's
    RMS); ``'tail'``: the last task's mean tail RMS over the last 1000 steps; ``'feedforward_within'``:
    seeds within 10 % of the holding torque at every task's point / n.

    Parameters
    ----------
    metrics : dict
        :func:`merge`'s output.
    x, y : str
        Axes of the sweep (grid keys, ``preset`` or ``scenario``).
    path : str or os.PathLike
        The PNG; an SVG is written beside it.
    value : {'rms_reduction', 'tail', 'feedforward_within'}
        What the squares show (:data:`lhl_mujoco.runs.sweep.PLOT_VALUES`).

    Returns
    -------
    list of pathlib.Path
        The PNG and SVG paths.
    """
    if value not in _engine.PLOT_VALUES:
        raise ConfigError(f"value must be one of {', '.join(_engine.PLOT_VALUES)}, got {value!r}")
    cells = list(metrics["cells"].values())
    others = sorted({k for c in cells for k in c["axes"]} - {x, y, "preset", "scenario"} | {k for k in ("preset", "scenario") if k not in (x, y) and len({str(c["axes"][k]) for c in cells}) > 1})
    groups: dict = {}
    for c in cells:
        groups.setdefault(tuple((k, str(c["axes"].get(k))) for k in others), []).append(c)
    panels = list(groups.items())[:6]
    fig = Figure(figsize=(max(5.6, 4.8 * len(panels)), 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(1, len(panels), squeeze=False)[0]
    have_base = any("last_task_rms_reduction" in c for c in cells)
    diverging = value == "rms_reduction" and have_base
    vals = [v for v in (_square(c, value, have_base)[0] for c in cells) if np.isfinite(v)]
    lim = max([abs(v) for v in vals] + [1.0])
    im = None
    for ax, (gkey, group) in zip(axs, panels):
        xs = sorted({c["axes"][x] for c in group}, key=_sortkey)
        ys = sorted({c["axes"][y] for c in group}, key=_sortkey)
        grid = np.full((len(ys), len(xs)), np.nan)
        for c in group:
            i, j = ys.index(c["axes"][y]), xs.index(c["axes"][x])
            grid[i, j], text = _square(c, value, have_base)
            dark = diverging and np.isfinite(grid[i, j]) and abs(grid[i, j]) > 0.6 * lim
            ax.text(j, i, text, ha="center", va="center", fontsize=9, color="white" if dark else "black")
        if diverging:
            im = ax.imshow(grid, cmap="RdBu", vmin=-lim, vmax=lim, origin="lower", aspect="auto")
        elif value == "feedforward_within":
            im = ax.imshow(grid, cmap="Greens", vmin=0.0, vmax=1.0, origin="lower", aspect="auto")
        else:
            im = ax.imshow(grid, cmap="viridis_r", origin="lower", aspect="auto")
        ax.set_xticks(range(len(xs)), [str(v) for v in xs])
        ax.set_yticks(range(len(ys)), [str(v) for v in ys])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        if gkey:
            ax.set_title(", ".join(f"{k} = {v}" for k, v in gkey), fontsize=10)
    task = next((c["last_task_rms_reduction"]["task"] for c in cells if "last_task_rms_reduction" in c), None)
    presets = metrics["sweep"]["presets"]
    method = presets[0] if len(presets) == 1 else "method"
    if diverging:
        fig.colorbar(im, ax=list(axs), label=f"task-{task} RMS reduction (%)", shrink=0.9)
        fig.suptitle(f"sweep {metrics['name']}: {method} vs {metrics['sweep']['baseline']}\n"
                     "squares: mean over paired seeds; seeds improved / n", fontsize=11)
    elif value == "feedforward_within":
        fig.colorbar(im, ax=list(axs), label=f"share of seeds within {FF_TOLERANCE:.0%}", shrink=0.9)
        fig.suptitle(f"sweep {metrics['name']}: {method}'s feed-forward\nvs the holding torque: seeds within "
                     f"{FF_TOLERANCE:.0%} at every point / n", fontsize=11)
    elif value == "tail":
        fig.colorbar(im, ax=list(axs), label="tail RMS ||e|| (rad), last 1000 steps", shrink=0.9)
        fig.suptitle(f"sweep {metrics['name']}: {method}'s noise-free tail\non the last task, mean over seeds", fontsize=11)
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
