"""Continual-learning figures from the probes (runs/probes.py): forgetting, and the learned feed-forward over the workspace."""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Sequence

import matplotlib
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from lhl_mujoco.analysis.figures.style import (
    STYLE,
    as_list,
    is_context,
    label_colors,
    label_counts,
    legend_columns,
    new_figure,
    save,
    task_labels,
    title_of,
)
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.record import Record

#: One-line captions of the probe figures, by the end of their file stem (report.md prints them).
CAPTIONS = {
    "forgetting": "Forgetting: at regular checkpoints a frozen copy of each controller (no learning, no noise) tracks each "
                  "distinct task for a short window; its RMS error, mean ± sd over seeds. Task 1's error rising in task 2 "
                  "is forgetting.",
    "workspace_feedforward": "The learned feed-forward at zero error and rest between the two operating points at the "
                             "end of each task, against the true gravity torque; mean ± sd over seeds.",
}


_BAND = {"sd": "mean ± 1 sd over seeds", "iqr": "median and inter-quartile range over seeds"}


def _probed(recs: Sequence[Record]) -> list[Record]:
    return [r for r in recs if r.probes is not None and r.probes.steps.size]


def _center_band(v: np.ndarray, band: str):
    """(centre, low, high) over axis 0 of ``v`` (seeds), NaNs ignored; band 'sd' or 'iqr'."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (a diverged seed) stay quiet
        if band == "iqr":
            lo, mid, hi = np.nanpercentile(v, [25, 50, 75], axis=0)
            return mid, lo, hi
        mid = np.nanmean(v, axis=0)
        n = np.sum(np.isfinite(v), axis=0)
        sd = np.where(n > 1, np.nanstd(v, axis=0, ddof=1) if v.shape[0] > 1 else 0.0, 0.0)
        return mid, mid - sd, mid + sd


def _check_band(band: str) -> None:
    if band not in _BAND:
        raise ConfigError(f"band must be one of {sorted(_BAND)}, got {band!r}")


def _on_grid(recs: Sequence[Record], steps_of, values_of):
    """Stack each record's values on the union of their steps (NaN where a record has none)."""
    grid = np.unique(np.concatenate([steps_of(r) for r in recs]))
    out = np.full((len(recs), grid.size) + values_of(recs[0]).shape[1:], np.nan)
    for i, r in enumerate(recs):
        out[i, np.searchsorted(grid, steps_of(r))] = values_of(r)
    return grid, out


def plot_forgetting(records, path, *, band: str = "sd", subtitle: str = "") -> Path:
    """The forgetting picture: per distinct task, the error of a frozen copy of the controller against
    the training step, the task switches marked, one line and band per controller over its seeds.

    Reads ``Record.probes`` (:mod:`lhl_mujoco.runs.probes`); records without probes are left out.
    A panel's task is shaded where the run trains on it; a context controller (u0, computed torque)
    is a thin dashed line without a band.  Rows whose probes are identical on every seed are drawn
    once and named together ("a = b").

    Parameters
    ----------
    records : Record or list of Record
        The runs (several seeds per label make the band).
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    band : {'sd', 'iqr'}
        Mean ± 1 sd (default) or median and inter-quartile range over seeds.
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    _check_band(band)
    recs = _probed(as_list(records))
    if not recs:
        raise ConfigError("no record has probes (run with RunSpec(probe_every=...))")
    colors, counts = label_colors(recs), label_counts(recs)
    # rows whose probes are identical on every seed (e.g. no-LHL and hybrid-only under D34) are one line, named together
    same: dict[bytes, list[str]] = {}
    for lab in counts:
        mine = sorted((r for r in recs if r.label == lab), key=lambda r: int(r.seed))
        key = b"".join(np.round(np.nan_to_num(r.probes.rms, nan=-1.0), 9).tobytes() + str(int(r.seed)).encode() for r in mine)
        same.setdefault(key, []).append(lab)
    shown = {labs[0]: " = ".join(labs) for labs in same.values()}
    counts = {lab: c for lab, c in counts.items() if lab in shown}
    recs = [r for r in recs if r.label in shown]
    ref = max(recs, key=lambda r: r.n_steps)
    pr = ref.probes
    P = pr.tasks.size
    w0, w1 = (int(v) for v in pr.window)
    names = list(pr.names)
    task_names = task_labels(ref)
    with matplotlib.rc_context(STYLE):
        fig = new_figure()
        axes = fig.subplots(P, 1, sharex=True, squeeze=False)[:, 0]
        handles: dict[str, object] = {}
        for p, ax in enumerate(axes):
            same = [i for i, c in enumerate(pr.same_as) if c == p]
            for i, (s0, s1) in enumerate(ref.task_bounds):
                if i < len(pr.same_as) and pr.same_as[i] == p:
                    ax.axvspan(s0, s1, color="0.5", alpha=0.09, lw=0, zorder=0, gid="trained-on-this-task")
            for k in ref.switch_steps:
                ax.axvline(k, color="0.4", ls="--", lw=1.0, zorder=1)
            for lab in counts:
                group = [r for r in recs if r.label == lab and r.probes.tasks.size == P]
                if not group:
                    continue
                steps, v = _on_grid(group, lambda r: r.probes.steps, lambda r, p=p: r.probes.rms[:, p])
                mid, lo, hi = _center_band(v, band)
                n_nan = int(np.sum(~np.isfinite(v) & (steps[None, :] <= np.array([r.valid_steps for r in group])[:, None])))
                ctx = is_context(group[0])
                top = 0.01 * (len(counts) - list(counts).index(lab))  # the first listed (the method) on top
                ax.plot(steps, mid, color=colors[lab], lw=1.0 if ctx else 1.8, ls="--" if ctx else "-",
                        marker=None if ctx else "o", ms=2.5, zorder=(2 if ctx else 4) + top, gid=f"probe:{lab}")
                if len(group) > 1 and not ctx:
                    ax.fill_between(steps, np.maximum(lo, 0.0), hi, color=colors[lab], alpha=0.13, lw=0, zorder=3,
                                    gid=f"band:{lab}")
                if ctx and np.any(np.isfinite(mid)):  # a flat context line: its value at the right edge
                    last = float(mid[np.flatnonzero(np.isfinite(mid))[-1]])
                    ax.annotate(f"{last:.3g}", xy=(1.0, last), xycoords=("axes fraction", "data"), xytext=(3, 0),
                                textcoords="offset points", ha="left", va="center", fontsize=8, color=colors[lab],
                                annotation_clip=False, gid=f"context-value:{lab}")
                div = f", {n_nan} probes diverged (gap)" if n_nan else ""
                handles.setdefault(lab, Line2D([], [], color=colors[lab], lw=1.0 if ctx else 1.8, ls="--" if ctx else "-",
                                               label=f"{shown[lab]} (n = {len(group)} seed{'s' if len(group) != 1 else ''}){div}"))
            others = [names[p]] + [f"task {i + 1}" for i in same if i != pr.tasks[p]]
            ax.set_title(f"probe on {' = '.join(others)}: frozen controller's RMS $\\|e\\|$ over its task-local steps "
                         f"[{w0}, {w1})", pad=14 if p == 0 and task_names else 6)
            ax.set_ylabel("RMS $\\|e\\|$ (rad and rad/s)")
            lim = ax.get_ylim()
            ax.set_ylim(-0.02 * lim[1], lim[1])  # from zero, with room for a line at zero (computed torque)
            ax.set_xlim(0, ref.n_steps)
        axes[-1].set_xlabel("training step k (the controller frozen as it is before step k; 10 ms per step)")
        tr = blended_transform_factory(axes[0].transData, axes[0].transAxes)
        for (s0, s1), name in zip(ref.task_bounds, task_names):
            axes[0].text(0.5 * (s0 + s1), 1.005, name, transform=tr, ha="center", va="bottom", fontsize=8.5,
                         color="0.3", clip_on=False, gid="task-label")
        hs = list(handles.values())
        if any(len([r for r in recs if r.label == lab]) > 1 for lab in counts):
            hs.append(Patch(fc="0.3", alpha=0.25, label=f"band: {_BAND[band].split(' and ')[-1] if band == 'iqr' else '± 1 sd over seeds'}"))
        hs.append(Patch(fc="0.5", alpha=0.18, label="grey: the run trains on this panel's task"))
        hs.append(Line2D([], [], color="0.4", ls="--", lw=1.0, label="task switch"))
        fig.legend(handles=hs, loc="outside lower center", ncol=legend_columns(hs), frameon=False)
        line = "median" if band == "iqr" else "mean"
        fig.suptitle(title_of(f"Forgetting: each task's error of the frozen controller during training ({line} over seeds)",
                            recs, subtitle), fontsize=12.5)
        return save(fig, path)


def plot_workspace_feedforward(records, path, *, band: str = "sd", subtitle: str = "") -> Path:
    """The learned feed-forward u_hat over the workspace at the end of each task: one row per learning
    controller, one column per joint, along the segment between the operating points (e = 0, q_d' = 0),
    beside the torque that holds the arm at rest there (the true gravity torque, from the plant).

    Reads ``Record.probes`` (:mod:`lhl_mujoco.runs.probes`); context controllers and records without
    probes are left out.  Rows share the y-range of their joint.

    Parameters
    ----------
    records : Record or list of Record
        The runs (several seeds per label make the band).
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    band : {'sd', 'iqr'}
        Mean ± 1 sd (default) or median and inter-quartile range over seeds.
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    _check_band(band)
    recs = [r for r in _probed(as_list(records)) if r.probes.ff_steps.size and not is_context(r)]
    if not recs:
        raise ConfigError("no learning controller's record has feed-forward probes (run with RunSpec(probe_every=...))")
    counts = label_counts(recs)
    labels = list(counts)
    ref = max(recs, key=lambda r: r.n_steps)
    pr = ref.probes
    m = pr.ff.shape[2]
    s = pr.ff_s
    # each snapshot: the task that had just ended there
    ends = [int(ref.task[min(max(int(k) - 1, 0), ref.n_steps - 1)]) for k in pr.ff_steps]
    names = task_labels(ref)
    bound_task = [int(ref.task[b0]) for b0, _ in ref.task_bounds]
    end_name = [names[bound_task.index(t)] if t in bound_task else f"task {t + 1}" for t in ends]
    cmap = matplotlib.colormaps["Dark2"]  # the snapshots, not the controllers (one row each), carry the colours
    snap_color = [cmap(i % 8) for i in range(len(ends))]
    # later snapshots thinner and on top: where two coincide (nothing changed) both stay visible
    snap_lw = [3.0 - 2.0 * i / max(1, len(ends) - 1) for i in range(len(ends))]
    pts = pr.ff_points

    def pose(q):
        return "(" + ", ".join(f"{v:.3g}" for v in q) + ")"

    # which task sits at each end of the segment
    at = {0: [], 1: []}
    for i, c in enumerate(pr.same_as):
        if c < 2:
            at[int(c)].append(f"task {i + 1}")
    with matplotlib.rc_context(STYLE):
        fig = new_figure()
        axes = fig.subplots(len(labels), m, sharex=True, sharey="col", squeeze=False)
        handles: dict[str, object] = {}
        for row, lab in enumerate(labels):
            group = [r for r in recs if r.label == lab and r.probes.ff_s.shape == s.shape]
            for j in range(m):
                ax = axes[row, j]
                for sv in (0.0, 1.0):
                    ax.axvline(sv, color="0.55", ls=":", lw=1.0, zorder=1)
                for i in range(len(ends)):
                    v = np.array([r.probes.ff[i, :, j] if r.probes.ff.shape[0] > i else np.full(s.size, np.nan) for r in group])
                    if not np.any(np.isfinite(v)):
                        continue
                    mid, lo, hi = _center_band(v, band)
                    ax.plot(s, mid, color=snap_color[i], lw=snap_lw[i], zorder=4 + 0.1 * i, gid=f"ff:{lab}:{i}")
                    if len(group) > 1:
                        ax.fill_between(s, lo, hi, color=snap_color[i], alpha=0.1, lw=0, zorder=3)
                    handles.setdefault(f"end{i}", Line2D([], [], color=snap_color[i], lw=snap_lw[i],
                                                         label=f"end of {end_name[i]} (step {int(pr.ff_steps[i])})"))
                if np.any(np.isfinite(pr.gravity[:, j])):
                    ax.plot(s, pr.gravity[:, j], color="k", ls="--", lw=1.4, zorder=5, gid="gravity")
                    handles.setdefault("gravity", Line2D([], [], color="k", ls="--", lw=1.4,
                                                         label="true gravity torque $G(q_d)$ (holds the arm at rest)"))
                ax.axhline(0.0, color="0.3", lw=0.6, zorder=1)
                n = len(group)
                ax.set_title(f"{lab} (n = {n} seed{'s' if n != 1 else ''}): joint {j + 1}", fontsize=10)
                ax.set_ylabel(f"$\\hat u_{{{j + 1}}}$ (N m)")
                if row == len(labels) - 1:
                    ax.set_xlabel("s along $q_d = A + s\\,(B - A)$")
        ticks = np.arange(math.ceil(s[0] / 0.25) * 0.25, s[-1] + 1e-9, 0.25)
        axes[-1, 0].set_xticks(ticks, [("0\nA" if abs(t) < 1e-9 else "1\nB" if abs(t - 1) < 1e-9 else f"{t:g}") for t in ticks])
        hs = [handles[k] for k in sorted(handles, key=lambda k: (k == "gravity", k))]
        if any(c > 1 for c in counts.values()):
            hs.append(Patch(fc="0.3", alpha=0.25, label=f"band: {'inter-quartile range' if band == 'iqr' else '± 1 sd'} over seeds"))
        leg = fig.legend(handles=hs, loc="outside lower center", ncol=legend_columns(hs), frameon=False,
                         title=f"A = {pose(pts[0])} rad ({', '.join(at[0]) or 'one end'}), B = {pose(pts[1])} rad "
                               f"({', '.join(at[1]) or 'other end'}); $\\hat u$ at e = 0, $\\dot q_d$ = 0",
                         title_fontsize=9.5)
        del leg
        line = "median" if band == "iqr" else "mean"
        fig.suptitle(title_of(f"Learned feed-forward over the workspace at the end of each task ({line} over seeds)",
                            recs, subtitle), fontsize=12.5)
        return save(fig, path)
