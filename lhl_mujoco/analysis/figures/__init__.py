"""Figures from rollout records (the paper's Figs 3-9 analogues).

Every ``plot_*`` function takes one Record or a list of them and an output path, writes a
1200 x 700 px PNG and, beside it, the same figure as SVG (for papers), and returns the PNG's
path.  Figures are drawn on ``matplotlib.figure.Figure`` with the Agg canvas directly:
pyplot, the global backend and the global rcParams are left untouched (styling is applied
inside ``matplotlib.rc_context`` only).

Conventions a reader can rely on:

* Records sharing a ``label`` (seeds of one controller) share a colour and one legend entry;
  a legend lists only what is drawn, and sits below the axes, never on the data.
* The time axis always spans the whole task schedule; task switches are grey dashed lines and
  the task names stand above the top panels.
* A diverged run is drawn up to its divergence and ends in an X.  When it stops early
  (before ``ZOOM_FRACTION`` of the schedule), every panel gets a zoom panel of its own on the
  left, covering the first moments, so the run is visible at all.
* The learning controllers set the y-scale.  A context controller (u0, computed torque, LQ)
  that leaves it is clipped at the axis edge, where a triangle and the peak value mark it.
* Long traces are decimated to at most ``MAX_POINTS`` points per line by a min/max envelope,
  so spikes survive decimation.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import matplotlib

from lhl_mujoco.analysis.figures.continual import CAPTIONS, plot_forgetting, plot_workspace_feedforward
from lhl_mujoco.analysis.figures.diagnostics import DIAGNOSTIC_CAPTIONS, plot_greedy_gain
from lhl_mujoco.analysis.figures.seeds import plot_seed_bars
from lhl_mujoco.analysis.figures.style import DPI, FIGSIZE, MAX_POINTS, STYLE, ZOOM_FRACTION, any_trace, as_list, label_counts
from lhl_mujoco.analysis.figures.timeseries import (
    plot_controls,
    plot_cumulative_cost,
    plot_errors,
    plot_feedforward,
    plot_replay_rank,
    plot_states,
    plot_td,
    plot_u_tilde,
    plot_weight_norms,
)
from lhl_mujoco.runs.executor import run_all

__all__ = [
    "plot_states",
    "plot_errors",
    "plot_controls",
    "plot_td",
    "plot_cumulative_cost",
    "plot_u_tilde",
    "plot_weight_norms",
    "plot_replay_rank",
    "plot_feedforward",
    "plot_seed_bars",
    "plot_forgetting",
    "plot_workspace_feedforward",
    "plot_greedy_gain",
    "CAPTIONS",
    "DIAGNOSTIC_CAPTIONS",
    "plan_all",
    "draw",
    "make_all",
    "MAX_POINTS",
    "FIGSIZE",
    "DPI",
    "ZOOM_FRACTION",
]


_FIGURES = (
    ("states", plot_states, (), ()),
    ("errors", plot_errors, (), ()),
    ("controls", plot_controls, (), ()),
    ("td", plot_td, ("td",), ()),
    ("cumulative_cost", plot_cumulative_cost, (), ()),
    ("u_tilde", plot_u_tilde, ("u_tilde",), ("configs",)),
    ("weight_norms", plot_weight_norms, ("critic_norm", "actor_norm"), ()),
    ("replay_rank", plot_replay_rank, ("replay_rank", "replay_sigma_min"), ("configs",)),
    ("feedforward", plot_feedforward, ("feedforward",), ("gravity",)),
)


def plan_all(records, outdir, prefix: str = "", *, configs: Mapping | None = None, gravity=None,
             subtitle: str = "") -> list[tuple]:
    """The figures :func:`make_all` would draw, as ``(function, args, kwargs)`` jobs for :func:`draw`.

    The selection is :func:`make_all`'s.

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    outdir : str or os.PathLike
        The directory the figures will be written to.
    prefix : str
        Prefix of every file name.
    configs : mapping, optional
        ``{label: ControllerConfig or its dict}``, as in :func:`make_all`.
    gravity : None, bool or callable
        The true gravity torque line of the feed-forward figure.
    subtitle : str
        Appended to every figure title.

    Returns
    -------
    list of tuple
        One ``(function, args, kwargs)`` per figure.
    """
    recs = as_list(records)
    outdir = Path(outdir)
    opts = {"configs": configs, "gravity": gravity}
    jobs = []
    for name, fn, needs, kws in _FIGURES:
        if needs and not any(any_trace(recs, n) for n in needs):
            continue
        jobs.append((fn, (recs, outdir / f"{prefix}{name}.png"), {"subtitle": subtitle, **{k: opts[k] for k in kws}}))
    if any(c > 1 for c in label_counts(recs).values()):
        jobs.append((plot_seed_bars, (recs, outdir / f"{prefix}seed_bars.png"), {"subtitle": subtitle}))
    return jobs


def _run_job(job) -> Path:
    fn, args, kwargs = job
    with matplotlib.rc_context(STYLE):
        return fn(*args, **kwargs)


def draw(jobs, workers: int = 1) -> list[Path]:
    """Draw figure jobs (from :func:`plan_all`, or any ``(plot_function, args, kwargs)``).

    Parameters
    ----------
    jobs : list of tuple
        ``(function, args, kwargs)``; each function writes one figure and returns its path.
    workers : int
        Processes to draw in; each figure is independent, so a study's dozens of figures take
        about 1 / workers of the time (matplotlib's layout and text dominate, not I/O).

    Returns
    -------
    list of pathlib.Path
        The paths, in the order of ``jobs``.
    """
    jobs = list(jobs)
    for job in jobs:
        Path(job[1][1]).parent.mkdir(parents=True, exist_ok=True)
    if workers <= 1 or len(jobs) < 2:
        return [_run_job(j) for j in jobs]
    paths, lost = run_all(_run_job, jobs, min(workers, len(jobs)))  # runs/executor.py: one BLAS thread per worker
    for x in lost:  # a drawing worker died (out of memory, a crash): draw its figure here, or fail here with the real error
        paths[x.index] = _run_job(jobs[x.index])
    return paths


def make_all(records, outdir, prefix: str = "", *, configs: Mapping | None = None, gravity=None,
             subtitle: str = "", workers: int = 1) -> list[Path]:
    """Write every figure that has data to ``outdir/{prefix}{name}.png`` (and ``.svg``).

    A diagnostic figure is skipped when its traces are missing or all-NaN in every record.
    ``seed_bars`` is drawn when some label has more than one record (several seeds).

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    outdir : str or os.PathLike
        The directory (created if missing).
    prefix : str
        Prefix of every file name.
    configs : mapping, optional
        ``{label: ControllerConfig or its dict}``: the clip band of u~ and the feature dimension
        of the replay figure.
    gravity : None, bool or callable
        The true gravity torque line of the feed-forward figure (see :func:`plot_feedforward`).
    subtitle : str
        Appended to every figure title (e.g. the family and seed).
    workers : int
        Processes to draw in (see :func:`draw`).

    Returns
    -------
    list of pathlib.Path
        The PNGs written.
    """
    Path(outdir).mkdir(parents=True, exist_ok=True)
    return draw(plan_all(records, outdir, prefix, configs=configs, gravity=gravity, subtitle=subtitle), workers)
