"""Figures from rollout records (the paper's Figs 3-9 analogues).

Every ``plot_*`` function takes one Record or a list of them and an output path, writes a
1200 x 700 px PNG and returns the path.  Figures are drawn on ``matplotlib.figure.Figure``
with the Agg canvas directly: pyplot, the global backend and the global rcParams are left
untouched (styling is applied inside ``matplotlib.rc_context`` only).

Records sharing a ``label`` (seeds of one controller) share a colour and one legend entry.
Task switches are grey dashed vertical lines; a diverged run gets a dotted line in its
colour at its divergence time.  Long traces are decimated to at most ``MAX_POINTS`` points
per line by a min/max envelope, so spikes survive decimation.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Iterable, Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import blended_transform_factory

from lhl_mujoco.analysis.metrics import moving_rms, seed_summary
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.rundir import atomic_path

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
    "make_all",
    "MAX_POINTS",
    "FIGSIZE",
    "DPI",
]

FIGSIZE = (12.0, 7.0)
DPI = 100  # -> 1200 x 700 px
MAX_POINTS = 4000

_STYLE = {
    "font.size": 11,
    "axes.titlesize": 12,
    "axes.labelsize": 11,
    "legend.fontsize": 10,
    "xtick.labelsize": 10,
    "ytick.labelsize": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
}


# ---------------------------------------------------------------------------- helpers
def _as_list(records) -> list[Record]:
    if isinstance(records, Record):
        return [records]
    recs = list(records)
    if not recs:
        raise ValueError("no records to plot")
    return recs


def _colors(recs: Sequence[Record]) -> dict[str, tuple]:
    cmap = matplotlib.colormaps["tab10"]
    labels = list(dict.fromkeys(r.label for r in recs))
    return {lab: cmap(i % 10) for i, lab in enumerate(labels)}


def _counts(recs: Sequence[Record]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in recs:
        out[r.label] = out.get(r.label, 0) + 1
    return out


def _legend_label(label: str, count: int) -> str:
    return label if count == 1 else f"{label} ({count} seeds)"


def _decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """Min/max envelope decimation of one line (t, y) to about ``max_points`` points."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = y.shape[0]
    if n <= max_points:
        return t, y
    b = int(math.ceil(n / (max_points / 2)))
    nb = n // b
    yb = y[: nb * b].reshape(nb, b)
    nan = np.isnan(yb)
    imin = np.argmin(np.where(nan, np.inf, yb), axis=1)
    imax = np.argmax(np.where(nan, -np.inf, yb), axis=1)
    idx = np.sort(np.stack([imin, imax], axis=1), axis=1) + (np.arange(nb) * b)[:, None]
    idx = np.concatenate([idx.ravel(), np.arange(nb * b, n)])
    return t[idx], y[idx]


def _new_figure(nrows: int, ncols: int, sharex: bool = True):
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


def _save(fig: Figure, path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    return path


def _mark_tasks(axes: Iterable, recs: Sequence[Record], colors: dict, label_tasks: bool = True):
    """Dashed lines at task switches (union over records), task names on the top axes,
    dotted lines at divergence."""
    axes = list(axes)
    ref = recs[0]
    switches = sorted({k * float(r.dt) for r in recs for k in r.switch_steps})
    for ax in axes:
        for ts in switches:
            ax.axvline(ts, color="0.35", ls="--", lw=1.0, zorder=1)
        for r in recs:
            if r.diverged_at is not None:
                ax.axvline(r.diverged_at * float(r.dt), color=colors[r.label], ls=":", lw=1.5, zorder=1)
    if label_tasks and len(ref.task_bounds) > 1:
        names = ref.meta.get("task_names") if isinstance(ref.meta, dict) else None
        top = [ax for ax in axes if ax.get_subplotspec() is None or ax.get_subplotspec().is_first_row()]
        for ax in top:
            tr = blended_transform_factory(ax.transData, ax.transAxes)
            for i, (s, e) in enumerate(ref.task_bounds):
                tid = int(ref.task[s])
                name = names[tid] if isinstance(names, (list, tuple)) and tid < len(names) else f"task {tid + 1}"
                ax.text(0.5 * (s + e) * float(ref.dt), 1.01, name, transform=tr, ha="center", va="bottom", fontsize=9, color="0.3")


def _legend(fig_or_ax, recs, colors, extra: Sequence[Line2D] = (), loc="upper right"):
    counts = _counts(recs)
    handles = [Line2D([], [], color=colors[lab], lw=2, label=_legend_label(lab, c)) for lab, c in counts.items()]
    handles = list(extra) + handles
    if any(r.diverged_at is not None for r in recs):
        handles.append(Line2D([], [], color="0.2", ls=":", lw=1.5, label="divergence (run stopped)"))
    fig_or_ax.legend(handles=handles, loc=loc, framealpha=0.85)


def _line_kw(recs: Sequence[Record], label: str) -> dict:
    many = _counts(recs)[label] > 1
    return {"lw": 0.9 if many else 1.3, "alpha": 0.65 if many else 0.95}


def _time_panels(
    recs: Sequence[Record],
    path,
    panels: Sequence[tuple[str, str, Callable[[Record], np.ndarray | None]]],
    title: str,
    logy: Sequence[bool] | bool = False,
    ncols: int = 1,
    samples: str = "steps",
    extra_legend: Sequence[Line2D] = (),
    extra_draw: Callable | None = None,
) -> Path:
    """Generic figure: one panel per (title, ylabel, getter(record) -> (N,) array or None)."""
    colors = _colors(recs)
    nrows = int(math.ceil(len(panels) / ncols))
    logs = [logy] * len(panels) if isinstance(logy, bool) else list(logy)
    with matplotlib.rc_context(_STYLE):
        fig, axes = _new_figure(nrows, ncols)
        flat = axes.ravel()
        for i, (ptitle, ylabel, getter) in enumerate(panels):
            ax = flat[i]
            for r in recs:
                y = getter(r)
                if y is None:
                    continue
                y = np.asarray(y, dtype=float)
                t = np.arange(y.shape[0]) * float(r.dt)
                if logs[i]:
                    y = np.where(y > 0, y, np.nan)
                td, yd = _decimate(t, y)
                ax.plot(td, yd, color=colors[r.label], **_line_kw(recs, r.label))
            if extra_draw is not None:
                extra_draw(ax, i)
            if logs[i]:
                ax.set_yscale("log")
            ax.set_title(ptitle, pad=14 if (i < ncols and len(recs[0].task_bounds) > 1) else 6)
            ax.set_ylabel(ylabel)
        for ax in flat[len(panels) :]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("time t = k dt (s)")
        _mark_tasks(flat[: len(panels)], recs, colors)
        _legend(flat[0], recs, colors, extra_legend)
        fig.suptitle(title, fontsize=13)
        fig.tight_layout()
        return _save(fig, path)


def _col(name: str, j: int | None = None):
    def get(r: Record):
        a = getattr(r, name)
        if a is None:
            return None
        return a if j is None else a[:, j]

    return get


def _any(recs: Sequence[Record], name: str) -> bool:
    return any(r.has_trace(name) for r in recs)


def _state_names(n: int) -> list[tuple[str, str]]:
    nq = n // 2
    out = [(f"joint {i + 1} angle q{i + 1}", "rad") for i in range(nq)]
    out += [(f"joint {i + 1} velocity dq{i + 1}/dt", "rad/s") for i in range(n - nq)]
    return out


# ---------------------------------------------------------------------------- time-series figures
def plot_states(records, path) -> Path:
    """States x(k) (solid, one colour per controller) against references x_d(k) (black
    dashed), one panel per state component: angles on top, velocities below (Fig 6)."""
    recs = _as_list(records)
    n = recs[0].n_state
    names = _state_names(n)
    refs: list[Record] = []  # records whose reference differs from those already drawn
    for r in recs:
        if not any(q.xd.shape == r.xd.shape and np.allclose(q.xd, r.xd, equal_nan=True) for q in refs):
            refs.append(r)

    def draw_ref(ax, j):
        for i, q in enumerate(refs):
            td, yd = _decimate(q.time, q.xd[:, j])
            ax.plot(td, yd, color="k", ls="--", lw=1.1, alpha=0.8 if i == 0 else 0.5, zorder=3)

    panels = [(f"{nm}", unit, (lambda r, j=j: r.x[:, j])) for j, (nm, unit) in enumerate(names)]
    ref_handle = Line2D([], [], color="k", ls="--", lw=1.1, label="reference x_d")
    return _time_panels(
        recs, path, panels, "States and references", ncols=max(1, n // 2) if n % 2 == 0 else 1,
        extra_legend=[ref_handle], extra_draw=draw_ref,
    )


def plot_errors(records, path) -> Path:
    """Tracking error norms ||e(k)|| (all states) and ||e_q(k)|| (joint angles), log y (Figs 4/7)."""
    recs = _as_list(records)
    nq = recs[0].n_state // 2
    panels = [
        ("tracking error norm ||x - x_d|| (all states)", "||e|| (rad, rad/s)", lambda r: np.linalg.norm(r.e, axis=1)),
        ("joint-angle error norm ||q - q_d||", "||e_q|| (rad)", lambda r: np.linalg.norm(r.e[:, :nq], axis=1)),
    ]
    return _time_panels(recs, path, panels, "Tracking error", logy=True)


def plot_controls(records, path) -> Path:
    """Applied control inputs u_i(k), one panel per input (Figs 3/8)."""
    recs = _as_list(records)
    panels = [(f"control input u{j + 1}", f"u{j + 1} (N m)", _col("u", j)) for j in range(recs[0].n_input)]
    return _time_panels(recs, path, panels, "Control inputs")


def plot_td(records, path, window: int = 50) -> Path:
    """Moving RMS of the TD error (eq 14) over ``window`` steps, log y (Fig 5a)."""
    recs = _as_list(records)
    dt = float(recs[0].dt)
    panels = [
        (f"|TD error| moving RMS (window {window} steps = {window * dt:g} s)", "RMS |TD error|",
         lambda r: None if r.td is None else moving_rms(r.td, window)),
    ]
    return _time_panels(recs, path, panels, "Temporal-difference error", logy=True)


def plot_cumulative_cost(records, path, window: int = 50) -> Path:
    """Cumulative cost sum_{j<=k} L(j) (linear) and the per-step utility L(k) moving mean,
    log y (Figs 5b/9).  A diverged run's curves stop at divergence."""
    recs = _as_list(records)

    def cum(r: Record):
        c = np.cumsum(r.cost)
        c[r.valid_steps :] = np.nan
        return c

    def per_step(r: Record):
        c = np.array(r.cost, dtype=float)
        c[r.valid_steps :] = np.nan
        return moving_rms(np.sqrt(np.abs(c)), window) ** 2  # moving mean of c >= 0

    panels = [
        ("cumulative cost  sum_j L(j)", "cumulative cost", cum),
        (f"utility L(k) = e'Qe + u'Ru, moving mean over {window} steps", "L(k)", per_step),
    ]
    return _time_panels(recs, path, panels, "Cost", logy=[False, True])


def plot_u_tilde(records, path) -> Path:
    """Control-input error u_tilde (eq 25), one panel per input (Fig 5c,d)."""
    recs = _as_list(records)
    m = recs[0].n_input
    panels = [(f"control-input error u~{j + 1}", f"u~{j + 1} (N m)", _col("u_tilde", j)) for j in range(m)]
    return _time_panels(recs, path, panels, "Control-input error (eq 25)")


def plot_weight_norms(records, path) -> Path:
    """Critic and actor weight norms over time (Fig 9); a panel per norm that was recorded."""
    recs = _as_list(records)
    panels = []
    if _any(recs, "critic_norm"):
        panels.append(("critic weight norm ||W_c||", "||W_c||", _col("critic_norm")))
    if _any(recs, "actor_norm"):
        panels.append(("actor weight norm ||W_a||", "||W_a||", _col("actor_norm")))
    if not panels:
        panels.append(("critic weight norm ||W_c|| (not recorded)", "||W_c||", _col("critic_norm")))
    return _time_panels(recs, path, panels, "Weight norms")


def plot_replay_rank(records, path) -> Path:
    """Rank and smallest singular value of the replay (experience) stack, and the critic
    iterations per step when recorded."""
    recs = _as_list(records)
    panels = [
        ("rank of the replay stack", "rank", _col("replay_rank")),
        ("smallest singular value of the replay stack", "sigma_min", _col("replay_sigma_min")),
    ]
    logs = [False, True]
    if _any(recs, "inner_iterations"):
        panels.append(("critic iterations per step", "iterations", _col("inner_iterations")))
        logs.append(False)
    return _time_panels(recs, path, panels, "Replay stack", logy=logs)


def plot_feedforward(records, path) -> Path:
    """Learned feed-forward part of the control, one panel per input."""
    recs = _as_list(records)
    panels = [(f"feed-forward part of u{j + 1}", f"u_ff{j + 1} (N m)", _col("feedforward", j)) for j in range(recs[0].n_input)]
    return _time_panels(recs, path, panels, "Learned feed-forward control")


# ---------------------------------------------------------------------------- seed bars
def plot_seed_bars(summary, path) -> Path:
    """Per-task RMS tracking error and cost, mean ± sd across seeds, per controller.

    ``summary``: the result of ``metrics.seed_summary`` ({controller: {tasks, total, ...}}),
    or records ({controller: [Record]} or a list) from which it is computed.  Diverged
    seeds are left out of the bars; their count is written above the bar."""
    if isinstance(summary, Record) or (not isinstance(summary, dict)) or (
        summary and all(isinstance(v, (list, tuple)) for v in summary.values())
    ):
        summary = seed_summary(summary if not isinstance(summary, Record) else [summary])
    if not summary:
        raise ValueError("empty summary")
    names = list(summary)
    cmap = matplotlib.colormaps["tab10"]
    n_tasks = max(len(s["tasks"]) for s in summary.values())
    groups = [f"task {summary[names[0]]['tasks'][i]['task'] + 1}" if i < len(summary[names[0]]["tasks"]) else f"segment {i + 1}" for i in range(n_tasks)]
    panels = [("rms_error", "RMS tracking error ||e|| (rad, rad/s)", "all"), ("cost", "summed cost", "total")]
    width = 0.8 / max(1, len(names))
    with matplotlib.rc_context(_STYLE):
        fig, axes = _new_figure(1, 2, sharex=False)
        for ax, (key, ylabel, total_name) in zip(axes[0], panels):
            xs = np.arange(n_tasks + 1)
            heights = []
            for ci, name in enumerate(names):
                s = summary[name]
                entries = list(s["tasks"]) + [None] * (n_tasks - len(s["tasks"])) + [s["total"]]
                means = [np.nan if e is None or e[key]["mean"] is None else e[key]["mean"] for e in entries]
                sds = [0.0 if e is None or e[key]["sd"] is None else e[key]["sd"] for e in entries]
                ns = [0 if e is None else e[key]["n"] for e in entries]
                nmax = max(ns) if ns else 0
                pos = xs - 0.4 + width * (ci + 0.5)
                heights += [m for m in means if np.isfinite(m) and m > 0]
                ax.bar(pos, means, width * 0.92, yerr=sds, capsize=3, color=cmap(ci % 10),
                       label=f"{name} (n={nmax})", error_kw={"lw": 1.0})
                for p, mval, sd, e in zip(pos, means, sds, entries):
                    nd = 0 if e is None else e.get("n_diverged", 0)
                    if nd:
                        if np.isfinite(mval):
                            ax.text(p, mval + sd, f"{nd} div.", ha="center", va="bottom", fontsize=8, color="firebrick")
                        else:  # no seed left: write it at the bottom of the axes
                            ax.text(p, 0.02, f"{nd} div.", ha="center", va="bottom", fontsize=8, color="firebrick",
                                    transform=blended_transform_factory(ax.transData, ax.transAxes))
            ax.set_xticks(xs, groups + [total_name])
            ax.set_ylabel(ylabel)
            ax.set_title(f"{'RMS tracking error' if key == 'rms_error' else 'cost'} per task (mean ± sd over seeds)")
            if heights and max(heights) > 30 * min(heights):  # values spanning decades
                ax.set_yscale("log")
                ylabel += " (log scale)"
                ax.set_ylabel(ylabel)
            ax.grid(True, axis="y", alpha=0.3)
            ax.grid(False, axis="x")
            ax.legend(loc="upper left", framealpha=0.85)
        fig.suptitle("Across-seed comparison", fontsize=13)
        fig.tight_layout()
        return _save(fig, path)


# ---------------------------------------------------------------------------- all figures
_FIGURES = (
    ("states", plot_states, ()),
    ("errors", plot_errors, ()),
    ("controls", plot_controls, ()),
    ("td", plot_td, ("td",)),
    ("cumulative_cost", plot_cumulative_cost, ()),
    ("u_tilde", plot_u_tilde, ("u_tilde",)),
    ("weight_norms", plot_weight_norms, ("critic_norm", "actor_norm")),
    ("replay_rank", plot_replay_rank, ("replay_rank", "replay_sigma_min")),
    ("feedforward", plot_feedforward, ("feedforward",)),
)


def make_all(records, outdir, prefix: str = "") -> list[Path]:
    """Write every figure that has data to ``outdir/{prefix}{name}.png``; return the paths.

    A diagnostic figure is skipped when its traces are missing or all-NaN in every record.
    ``seed_bars`` is drawn when some label has more than one record (several seeds)."""
    recs = _as_list(records)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fn, needs in _FIGURES:
        if needs and not any(_any(recs, n) for n in needs):
            continue
        paths.append(fn(recs, outdir / f"{prefix}{name}.png"))
    if any(c > 1 for c in _counts(recs).values()):
        paths.append(plot_seed_bars(recs, outdir / f"{prefix}seed_bars.png"))
    return paths
