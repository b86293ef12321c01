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

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from lhl_mujoco.analysis.metrics import moving_rms, seed_summary
from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.networks import critic_features
from lhl_mujoco.plants.dynamics import gravity_torque
from lhl_mujoco.runs.executor import run_all
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.rundir import atomic_path
from lhl_mujoco.runs.spec import CONTEXT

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
    "CAPTIONS",
    "make_all",
    "MAX_POINTS",
    "FIGSIZE",
    "DPI",
    "ZOOM_FRACTION",
]

FIGSIZE = (12.0, 7.0)
DPI = 100  # -> 1200 x 700 px
MAX_POINTS = 4000
#: A run that diverges before this fraction of the schedule gets zoom panels of its own.
ZOOM_FRACTION = 0.2
#: At most this many off-scale peaks are marked per record, panel and edge.
MAX_PEAKS = 3

_STYLE = {
    "font.size": 11,
    "axes.titlesize": 11,
    "axes.labelsize": 10.5,
    "legend.fontsize": 9.5,
    "xtick.labelsize": 9.5,
    "ytick.labelsize": 9.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
    "svg.fonttype": "none",  # text stays text in the SVG (editable, small)
    "svg.hashsalt": "lhl-mujoco",  # the same figure gives the same SVG bytes
}
_TIME_LABEL = "time t = k dt (s)"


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


def literal(text) -> str:
    """User text (a scenario, task or label name) as matplotlib draws it literally: ``$`` escaped,
    so ``a $\\foo{$ b`` is not read as mathtext (which fails, or draws something else)."""
    return str(text).replace("$", r"\$")


def _legend_label(label: str, count: int) -> str:
    label = literal(label)
    return label if count == 1 else f"{label} ({count} seeds)"


def _is_context(r: Record) -> bool:
    """A context controller (u0, computed torque, LQ): drawn for comparison, not for scale."""
    ctrl = r.meta.get("controller") if isinstance(r.meta, dict) else None
    if ctrl:
        return ctrl in CONTEXT
    return r.label.split(" [")[0] in CONTEXT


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


def _moving_mean(y: np.ndarray, window: int) -> np.ndarray:
    """Causal moving mean over ``window`` samples; NaNs ignored (NaN where a window has none)."""
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    c = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])
    n = np.concatenate([[0], np.cumsum(ok)])
    i = np.arange(1, y.size + 1)
    j = np.maximum(0, i - int(window))
    cnt = n[i] - n[j]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (c[i] - c[j]) / cnt
    out[cnt == 0] = np.nan
    out[~ok] = np.nan  # no value where the trace itself has none (e.g. after divergence)
    return out


def _new_figure() -> Figure:
    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path) -> Path:
    """Write ``path`` (PNG) and the same figure as SVG beside it, each atomically."""
    path = Path(path)
    with matplotlib.rc_context(_STYLE):
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=DPI, format="png")
        with atomic_path(path.with_suffix(".svg")) as tmp:
            fig.savefig(tmp, format="svg", metadata={"Date": None})
    return path


def _config(cfg) -> ControllerConfig | None:
    if cfg is None or isinstance(cfg, ControllerConfig):
        return cfg
    if isinstance(cfg, Mapping):
        return ControllerConfig.from_dict(dict(cfg))
    raise TypeError(f"a controller configuration must be a ControllerConfig or its dict, got {type(cfg).__name__}")


def _configs(configs) -> dict[str, ControllerConfig]:
    return {str(k): c for k, c in ((k, _config(v)) for k, v in (configs or {}).items()) if c is not None}


def _title(title: str, recs: Sequence[Record], subtitle: str = "") -> str:
    seeds = sorted({int(r.seed) for r in recs})
    parts = [title]
    if subtitle:
        parts.append(literal(subtitle))
    elif len(seeds) == 1:
        parts.append(f"seed {seeds[0]}")
    return " | ".join(parts)


def _valid(r: Record, y) -> np.ndarray:
    """``y`` (aligned with the steps, K or K+1 long) as float with steps >= divergence blanked."""
    y = np.array(y, dtype=float)
    if r.diverged_at is not None:
        y[int(r.diverged_at):] = np.nan
    return y


@dataclass
class _Panel:
    title: str
    ylabel: str
    get: Callable[[Record], np.ndarray | None]
    log: bool | str = False  # True | False | 'auto' (log when positive and spanning > 3 decades)
    robust: bool = True  # the learners set the scale; others are clipped and marked
    step: bool = False  # draw as a step line
    extra: Callable | None = None  # extra(ax, t0, t1) -> (legend handles, y values that must be in view)
    ylim: tuple | None = None  # fixed limits (then no clipping marks either)


def _divergence_text(recs: Sequence[Record]) -> str:
    ks = sorted({int(r.diverged_at) for r in recs if r.diverged_at is not None})
    if not ks:
        return ""
    dt = float(recs[0].dt)
    n_div = sum(r.diverged_at is not None for r in recs)
    who = "" if n_div == len(recs) else f"{n_div} of {len(recs)} "
    steps = ", ".join(str(k) for k in ks[:4]) + (", ..." if len(ks) > 4 else "")
    return f": {who}diverged at step {steps} (t = {ks[0] * dt:.3g} s)"


def _limits(vals: list[np.ndarray], log: bool):
    v = np.concatenate([np.ravel(a) for a in vals]) if vals else np.array([])
    v = v[np.isfinite(v)]
    if log:
        v = v[v > 0]
    if v.size == 0:
        return None
    lo, hi = float(v.min()), float(v.max())
    if log:
        a, b = math.log10(lo), math.log10(hi)
        pad = max(0.06 * (b - a), 0.15)
        return 10 ** (a - pad), 10 ** (b + pad)
    span = hi - lo
    if span <= 1e-12 * max(1.0, abs(hi)):
        span = max(abs(hi), 1.0) * 0.2
        return lo - span, hi + span
    return lo - 0.06 * span, hi + 0.06 * span


def _robust(v: np.ndarray, q: float = 0.5) -> np.ndarray:
    v = v[np.isfinite(v)]
    if v.size < 20:
        return v
    return np.percentile(v, [q, 100 - q])


class _PeakMarks:
    """Triangles with the peak value at the axis edge where a line leaves the y-range."""

    def __init__(self, ax, window):
        self.ax = ax
        self.t0, self.t1 = window
        self.placed: list[tuple[float, int, int]] = []  # (x fraction, side, level)
        self.count = 0

    def _level(self, frac: float, side: int) -> int:
        used = {lv for f, s, lv in self.placed if s == side and abs(f - frac) < 0.07}
        lv = 0
        while lv in used:
            lv += 1
        self.placed.append((frac, side, lv))
        return lv

    def mark(self, t, y, lo, hi, color, unit: str = ""):
        span_steps = max(1, int(0.02 * len(t)))
        tr = blended_transform_factory(self.ax.transData, self.ax.transAxes)
        for side in (1, -1):
            out = (y > hi) if side > 0 else (y < lo)
            out &= np.isfinite(y)
            if not out.any():
                continue
            idx = np.flatnonzero(out)
            groups = np.split(idx, np.flatnonzero(np.diff(idx) > span_steps) + 1)
            peaks = [int(g[np.argmax(side * y[g])]) for g in groups]
            peaks = sorted(peaks, key=lambda k: -side * y[k])[:MAX_PEAKS]
            for k in sorted(peaks):
                frac = (t[k] - self.t0) / max(self.t1 - self.t0, 1e-300)
                lv = self._level(frac, side)
                ya = 0.99 if side > 0 else 0.01
                self.ax.plot([t[k]], [ya], transform=tr, ls="none", marker="^" if side > 0 else "v", ms=7,
                             color=color, mec="0.15", mew=0.6, clip_on=False, zorder=6, gid="peak-marker")
                right = frac > 0.8  # near the right edge the value goes to the left of the mark
                self.ax.annotate(f"{y[k]:.3g}{unit}", xy=(t[k], ya), xycoords=tr,
                                 xytext=(-5 if right else 5, (-3 - 10 * lv) if side > 0 else (3 + 10 * lv)),
                                 textcoords="offset points", ha="right" if right else "left", va="top" if side > 0 else "bottom", fontsize=7.5, color=color,
                                 bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.75),
                                 zorder=7, gid="peak-value", annotation_clip=False)
                self.count += 1


def _task_names(ref: Record) -> list[str]:
    names = ref.meta.get("task_names") if isinstance(ref.meta, dict) else None
    out = []
    for s, _ in ref.task_bounds:
        tid = int(ref.task[s])
        out.append(literal(names[tid]) if isinstance(names, (list, tuple)) and tid < len(names) else f"task {tid + 1}")
    return out


def _time_figure(recs: Sequence[Record], panels: Sequence[_Panel], title: str, **kw) -> Figure:
    with matplotlib.rc_context(_STYLE):
        return _draw_time_figure(recs, panels, title, **kw)


def _draw_time_figure(recs: Sequence[Record], panels: Sequence[_Panel], title: str, *, ncols: int = 1,
                      subtitle: str = "", unit: Sequence[str] | str = "") -> Figure:
    """The engine of every time-series figure: one axes per panel (plus a zoom axes per panel
    when a run diverged early), robust y-limits, off-scale marks, a legend below the axes."""
    colors = _colors(recs)
    counts = _counts(recs)
    dt = float(recs[0].dt)
    T = max(r.n_steps * float(r.dt) for r in recs) or dt
    units = [unit] * len(panels) if isinstance(unit, str) else list(unit)

    # ---- the data of every panel: (record, t, y), blanked after divergence, only rows with data
    series, logs = [], []
    for p in panels:
        rows = []
        for r in recs:
            y = p.get(r)
            if y is None:
                continue
            y = _valid(r, y)
            rows.append((r, np.arange(y.shape[0]) * float(r.dt), y))
        lg = p.log
        if lg == "auto":
            v = np.concatenate([y[np.isfinite(y)] for _, _, y in rows]) if rows else np.array([])
            lg = bool(v.size and v.min() > 0 and v.max() > 1e3 * v.min())
        if lg:
            rows = [(r, t, np.where(y > 0, y, np.nan)) for r, t, y in rows]
        series.append([row for row in rows if np.any(np.isfinite(row[2]))])
        logs.append(bool(lg))
    # learners above the context, and the first listed (the method) on top of the rest
    order = {id(r): (2.0 if _is_context(r) else 3.0) + 0.001 * (len(recs) - i) for i, r in enumerate(recs)}
    drawn = {id(r) for rows in series for r, _, _ in rows}
    has_data = {lab for lab in counts if any(id(r) in drawn for r in recs if r.label == lab)}
    short = [r for r in recs if id(r) in drawn and r.diverged_at is not None and r.diverged_at * float(r.dt) < ZOOM_FRACTION * T]
    short_ids = {id(r) for r in short}  # by identity: Records compare by value (arrays)
    t_zoom = max(1.3 * max(r.diverged_at * float(r.dt) for r in short), 10 * dt) if short else None

    # ---- layout: [zoom | main] per panel when a run diverged early
    fig = _new_figure()
    nrows = int(math.ceil(len(panels) / ncols))
    per = 2 if short else 1
    gs = fig.add_gridspec(nrows, ncols * per, width_ratios=[1, 3] * ncols if short else None)
    mains, zooms = [], []
    for i in range(len(panels)):
        row, col = divmod(i, ncols)
        ax = fig.add_subplot(gs[row, col * per + per - 1], sharex=mains[0] if mains else None)
        mains.append(ax)
        if short:
            zooms.append(fig.add_subplot(gs[row, col * per], sharex=zooms[0] if zooms else None))
    switches = sorted({k * float(r.dt) for r in recs for k in r.switch_steps})
    task_names = _task_names(recs[0]) if len(recs[0].task_bounds) > 1 else []

    extra_handles: dict[str, object] = {}
    any_peaks = False
    for i, (p, rows) in enumerate(zip(panels, series)):
        below = i + ncols < len(panels)
        targets = [(mains[i], (0.0, T), False)] + ([(zooms[i], (0.0, t_zoom), True)] if short else [])
        for ax, (t0, t1), is_zoom in targets:
            scale, context, fixed = [], [], []
            for r, t, y in rows:
                sel = (t >= t0) & (t <= t1 * (1 + 1e-9))
                ts, ys = t[sel], y[sel]
                if not np.any(np.isfinite(ys)):
                    continue
                td, yd = _decimate(ts, ys)
                ax.plot(td, yd, color=colors[r.label], drawstyle="steps-post" if p.step else "default",
                        lw=0.9 if counts[r.label] > 1 else 1.3, alpha=0.7 if counts[r.label] > 1 else 0.95,
                        gid=f"data:{r.label}", zorder=order[id(r)])
                if not p.robust:
                    scale.append(ys)
                elif _is_context(r):
                    context.append(ys)
                elif r.diverged_at is None or is_zoom:
                    scale.append(ys)
                elif id(r) not in short_ids:  # a late divergence: its last blow-up must not set the scale
                    scale.append(_robust(ys, 1.0))
            if p.extra is not None:
                handles, vals = p.extra(ax, t0, t1)
                for h in handles:
                    extra_handles.setdefault(h.get_label(), h)
                fixed = [np.asarray(v, dtype=float) for v in vals]
            if not scale and context:  # no learner here: the context's bulk sets the scale
                scale = [_robust(np.concatenate(context))]
            scale += fixed
            lim = p.ylim or _limits(scale, logs[i])
            if lim is not None and logs[i] and p.ylim is None and context:
                # on a log axis a context controller's dips are not spikes: show them, down to 3 decades below
                c = np.concatenate(context)
                c = c[np.isfinite(c) & (c > 0)]
                if c.size:
                    lim = (max(min(lim[0], c.min() / 1.3), lim[0] * 1e-3), lim[1])
            if logs[i]:
                ax.set_yscale("log")
            if lim is not None:
                ax.set_ylim(*lim)
                if p.ylim is None:
                    marks = _PeakMarks(ax, (t0, t1))
                    for r, t, y in rows:
                        if id(r) in short_ids and not is_zoom:
                            continue  # drawn whole in the zoom panel
                        sel = (t >= t0) & (t <= t1 * (1 + 1e-9))
                        marks.mark(t[sel], y[sel], lim[0], lim[1], colors[r.label], units[i])
                    any_peaks |= marks.count > 0
            # divergence: an X at the last valid sample, a dotted line at the divergence time
            for r, t, y in rows:
                if r.diverged_at is None or not (t0 <= r.diverged_at * float(r.dt) <= t1):
                    continue
                ok = np.flatnonzero(np.isfinite(y))
                if ok.size:
                    j = ok[-1]
                    yj = float(np.clip(y[j], *ax.get_ylim()))
                    ax.plot([t[j]], [yj], ls="none", marker="X", ms=8, color=colors[r.label], mec="0.1", mew=0.7,
                            zorder=8, gid=f"divergence:{r.label}")
                ax.axvline(r.diverged_at * float(r.dt), color=colors[r.label], ls=":", lw=1.4, zorder=1)
            for ts in switches:
                if t0 < ts < t1:
                    ax.axvline(ts, color="0.4", ls="--", lw=1.0, zorder=1)
            ax.set_xlim(t0, t1)
            ax.set_ylabel(p.ylabel if not is_zoom or not short else p.ylabel)
            if below:
                ax.tick_params(labelbottom=False)
            else:
                ax.set_xlabel(_TIME_LABEL)
            if is_zoom:
                ax.set_title(f"zoom: first {t1:.3g} s", fontsize=9.5, pad=14 if (i < ncols and task_names) else 6)
                ax.set_ylabel("")
            else:
                ptitle = p.title
                if short and rows and all(id(r) in short_ids for r, _, _ in rows):
                    ptitle += f" (all diverged by {max(r.diverged_at for r in short) * dt:.3g} s)"
                ax.set_title(ptitle, pad=14 if (i < ncols and task_names) else 6)
        if i < ncols and task_names:  # task names above the top row, inside the time range
            ax = mains[i]
            tr = blended_transform_factory(ax.transData, ax.transAxes)
            for (s, e), name in zip(recs[0].task_bounds, task_names):
                ax.text(0.5 * (s + e) * dt, 1.005, name, transform=tr, ha="center", va="bottom", fontsize=8.5,
                        color="0.3", clip_on=False, gid="task-label")
    if short:
        for z in zooms:
            z.set_ylabel(z.get_ylabel())

    # ---- the legend: only what is drawn
    handles = list(extra_handles.values())
    for lab, c in counts.items():
        if lab not in has_data:
            continue
        group = [r for r in recs if r.label == lab]
        div = _divergence_text(group)
        handles.append(Line2D([], [], color=colors[lab], lw=2, marker="X" if div else None, ms=7, mec="0.1",
                              label=_legend_label(lab, c) + div))
    if switches:
        handles.append(Line2D([], [], color="0.4", ls="--", lw=1.0, label="task switch"))
    if any_peaks:
        handles.append(Line2D([], [], color="0.3", ls="none", marker="^", ms=7, mec="0.15",
                              label="off-scale (value of the peak beside it)"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=_ncol(handles), frameon=False)
    fig.suptitle(_title(title, recs, subtitle), fontsize=12.5)
    return fig


def _ncol(handles) -> int:
    """Legend columns so that a row fits the figure's width (about 170 characters at this size)."""
    widest = max(len(h.get_label()) for h in handles) + 6
    return max(1, min(len(handles), 4, 170 // widest))


def _col(name: str, j: int | None = None):
    def get(r: Record):
        a = getattr(r, name)
        if a is None:
            return None
        return a if j is None else a[:, j]

    return get


def _any(recs: Sequence[Record], name: str) -> bool:
    return any(r.has_trace(name) for r in recs)


def _sym(n: int, j: int) -> tuple[str, str, str]:
    """(name, symbol, unit) of state component j of an n-state arm."""
    nq = n // 2
    if j < nq:
        return f"joint {j + 1} angle", f"$q_{{{j + 1}}}$", "rad"
    return f"joint {j - nq + 1} velocity", f"$\\dot q_{{{j - nq + 1}}}$", "rad/s"


# ---------------------------------------------------------------------------- time-series figures
def plot_states(records, path, *, subtitle: str = "") -> Path:
    """States x(k) (solid, one colour per controller) against the references x_d(k) (black
    dashed), one panel per state component: angles on top, velocities below (Fig 6).

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    subtitle : str
        Appended to the figure title (e.g. the family and seed).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    n = recs[0].n_state
    def same(a, b):
        if a.shape != b.shape:
            return False
        ok = np.isfinite(a) & np.isfinite(b)
        return bool(np.allclose(a[ok], b[ok]))

    refs: list[Record] = []  # records whose reference differs from those already drawn
    for r in sorted(recs, key=lambda q: q.diverged_at is not None):  # a whole reference first
        xd = _valid(r, r.xd)
        if np.any(np.isfinite(xd)) and not any(same(_valid(q, q.xd), xd) for q in refs):
            refs.append(r)

    def ref_extra(j):
        def draw(ax, t0, t1):
            vals = []
            for i, q in enumerate(refs):
                t = q.time
                sel = (t >= t0) & (t <= t1)
                y = _valid(q, q.xd[:, j])[sel]
                td, yd = _decimate(t[sel], y)
                ax.plot(td, yd, color="k", ls="--", lw=1.1, alpha=0.85 if i == 0 else 0.5, zorder=4, gid="reference")
                vals.append(y)
            h = Line2D([], [], color="k", ls="--", lw=1.1, label="reference $x_d$")
            return ([h] if refs else []), vals
        return draw

    panels = []
    for j in range(n):
        name, sym, u = _sym(n, j)
        panels.append(_Panel(f"{name} {sym}", f"{sym} ({u})", (lambda r, j=j: r.x[:, j]), extra=ref_extra(j)))
    return _save(_time_figure(recs, panels, "Joint angles and velocities against the reference x_d",
                              ncols=max(1, n // 2) if n % 2 == 0 else 1, subtitle=subtitle), path)


def plot_errors(records, path, *, subtitle: str = "") -> Path:
    """Tracking error norms ||e(k)|| (all states) and ||e_q(k)|| (joint angles), log y (Figs 4/7).

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    nq = recs[0].n_state // 2
    panels = [
        _Panel("tracking error norm of all states $\\|x - x_d\\|$", "$\\|e\\|$ (rad and rad/s)",
               lambda r: np.linalg.norm(r.e, axis=1), log=True),
        _Panel("joint-angle error norm $\\|q - q_d\\|$", "$\\|e_q\\|$ (rad)",
               lambda r: np.linalg.norm(r.e[:, :nq], axis=1), log=True),
    ]
    return _save(_time_figure(recs, panels, "Tracking error (log scale)", subtitle=subtitle), path)


def plot_controls(records, path, *, subtitle: str = "") -> Path:
    """Applied joint torques u_i(k), one panel per input (Figs 3/8); the learners set the
    scale, context controllers' spikes are clipped and their peak written at the edge.

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    panels = [_Panel(f"torque applied at joint {j + 1}, $u_{{{j + 1}}}$", f"$u_{{{j + 1}}}$ (N m)", _col("u", j))
              for j in range(recs[0].n_input)]
    return _save(_time_figure(recs, panels, "Applied control torques u(k)", subtitle=subtitle, unit=" N m"), path)


def plot_td(records, path, window: int = 50, *, subtitle: str = "") -> Path:
    """Moving RMS of the TD error (eq 14) over ``window`` steps, log y (Fig 5a).

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    window : int
        The moving-RMS window in steps.
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    dt = float(recs[0].dt)
    panels = [
        _Panel(f"moving RMS of the TD error over {window} steps ({window * dt:g} s)", "RMS TD error (cost units)",
               lambda r: None if r.td is None else moving_rms(_valid(r, r.td), window), log=True),
    ]
    return _save(_time_figure(recs, panels, "Critic's temporal-difference error (eq 14)", subtitle=subtitle), path)


def plot_cumulative_cost(records, path, window: int = 50, *, subtitle: str = "") -> Path:
    """Cumulative cost sum_{j<=k} L(j) (linear) and the per-step utility L(k) moving mean,
    log y (Figs 5b/9).  A diverged run's curves stop at divergence.

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    window : int
        The moving-mean window of the per-step cost, in steps.
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)

    def cum(r: Record):
        c = np.cumsum(np.nan_to_num(_valid(r, r.cost)))
        return _valid(r, c)

    def per_step(r: Record):
        c = _valid(r, r.cost)
        return _valid(r, moving_rms(np.sqrt(np.abs(c)), window) ** 2)  # moving mean of c >= 0

    dt = float(recs[0].dt)
    panels = [
        _Panel("cumulative cost $\\Sigma_{j \\leq k} L(j)$", "cumulative cost (cost units)", cum, robust=False),
        _Panel(f"utility $L(k) = e^T Q e + u^T R u$, moving mean over {window} steps ({window * dt:g} s)",
               "$L(k)$ (cost units)", per_step, log=True),
    ]
    return _save(_time_figure(recs, panels, "Cost: cumulative and per step", subtitle=subtitle), path)


def _clip_of(cfg: ControllerConfig | None) -> tuple[float, str] | None:
    if cfg is None:
        return None
    clip = float(cfg.actor.error_clip)
    if not math.isfinite(clip):
        return None
    return clip, str(getattr(cfg.actor, "error_clip_mode", "elementwise"))


def plot_u_tilde(records, path, configs: Mapping | None = None, *, subtitle: str = "") -> Path:
    """The actor's control-input error u~ = u_hat - u* (eq 25) with its clip band (D16).

    With an elementwise clip each component is drawn against the band |u~_j| <= clip; with a
    norm clip the norm ||u~|| is drawn against the clip first, then the components.

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    configs : mapping, optional
        ``{label: ControllerConfig or its dict}``: where ``actor.error_clip`` (and
        ``actor.error_clip_mode``) come from.  Without it no band is drawn.
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    cfgs = _configs(configs)
    m = recs[0].n_input
    clips = {r.label: _clip_of(cfgs.get(r.label)) for r in recs if r.has_trace("u_tilde")}
    known = {c for c in clips.values() if c is not None}
    modes = {mode for _, mode in known}
    colors = _colors(recs)
    one = len(known) == 1

    def band(which: str, j: int | None):
        def draw(ax, t0, t1):
            handles, vals = [], []
            for lab, c in clips.items():
                if c is None:
                    continue
                clip, mode = c
                if (which == "norm") != (mode == "norm"):
                    continue
                lo = 0.0 if which == "norm" else -clip
                if one:
                    ax.axhspan(lo, clip, color="0.5", alpha=0.12, lw=0, zorder=0, gid="clip-band")
                    for v in ([clip] if which == "norm" else [-clip, clip]):
                        ax.axhline(v, color="0.25", ls="-.", lw=1.0, zorder=1, gid="clip-line")
                    what = "$\\|\\tilde u\\| \\leq$" if which == "norm" else "$|\\tilde u_j| \\leq$"
                    handles.append(Patch(fc="0.5", alpha=0.25, ec="0.25", ls="-.",
                                         label=f"clip band {what} {clip:g} N m ({mode} clip, D16)"))
                    vals.append([lo, clip])
                    break
                for v in ([clip] if which == "norm" else [-clip, clip]):
                    ax.axhline(v, color=colors[lab], ls="-.", lw=1.0, zorder=1, gid="clip-line")
                handles.append(Line2D([], [], color="0.3", ls="-.", label="clip of each controller (its colour; D16)"))
                vals.append([lo, clip])
            return handles, vals
        return draw

    panels = []
    if "norm" in modes:
        panels.append(_Panel("norm of the control-input error $\\|\\tilde u\\|$ against the clip",
                             "$\\|\\tilde u\\|$ (N m)",
                             lambda r: None if r.u_tilde is None else np.linalg.norm(r.u_tilde, axis=1),
                             extra=band("norm", None)))
    for j in range(m):
        s = j + 1
        panels.append(_Panel(f"control-input error of joint {s}",
                             f"$\\tilde u_{{{s}}} = \\hat u_{{{s}}} - u^*_{{{s}}}$ (N m)", _col("u_tilde", j),
                             extra=band("elementwise", j) if "elementwise" in modes else None))
    if not known:
        note = "unclipped (no error_clip)" if clips and all(lab in cfgs for lab in clips) else "clip not known"
    elif one:
        clip, mode = next(iter(known))
        note = f"{mode} clip at {clip:g} N m"
    else:
        note = "clips differ by controller"
    return _save(_time_figure(recs, panels, f"Actor's control-input error (eq 25), {note}", subtitle=subtitle), path)


def plot_weight_norms(records, path, *, subtitle: str = "") -> Path:
    """Critic and actor weight norms over time (Fig 9); a panel per norm that was recorded.

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    panels = []
    if _any(recs, "critic_norm"):
        panels.append(_Panel("critic: norm of all weights (hidden and output)", "$\\|W_c\\|$ (dimensionless)",
                             _col("critic_norm"), log="auto"))
    if _any(recs, "actor_norm"):
        panels.append(_Panel("actor: norm of all weights (hidden and output)", "$\\|W_a\\|$ (dimensionless)",
                             _col("actor_norm"), log="auto"))
    if not panels:
        panels.append(_Panel("critic weight norm (not recorded)", "$\\|W_c\\|$", _col("critic_norm")))
    return _save(_time_figure(recs, panels, "Weight norms of the critic and the actor", subtitle=subtitle), path)


def _feature_dim(cfg: ControllerConfig | None, n: int) -> int | None:
    """p, the number of critic output weights (full rank of the replay stack, Theorem 1)."""
    if cfg is None:
        return None
    cc = cfg.critic
    d = 2 * n
    if cc.kind == "quadratic":
        return int(critic_features(cc, d).dim)
    return int(cc.hidden[-1]) if cc.hidden else None


def plot_replay_rank(records, path, configs: Mapping | None = None, window_s: float = 1.0, *, subtitle: str = "") -> Path:
    """The replay (experience) stack: its rank against the feature dimension p, its smallest
    singular value (log; 0 while the rank is below p), and the critic iterations per step as a
    moving mean.

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    configs : mapping, optional
        ``{label: ControllerConfig or its dict}``: gives p (the critic's output weights).
    window_s : float
        The moving-mean window of the iteration count, in seconds.
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    cfgs = _configs(configs)
    n = recs[0].n_state
    dims = {r.label: _feature_dim(cfgs.get(r.label), n) for r in recs if r.has_trace("replay_rank")}
    ps = sorted({p for p in dims.values() if p})
    colors = _colors(recs)

    def rank_extra(ax, t0, t1):
        hs = []
        for p in ps:
            who = [lab for lab, q in dims.items() if q == p]
            ax.axhline(p, color="0.2" if len(ps) == 1 else colors[who[0]], ls="-.", lw=1.1, zorder=1, gid="feature-dim")
            hs.append(Line2D([], [], color="0.2" if len(ps) == 1 else colors[who[0]], ls="-.",
                             label=f"full rank: p = {p} critic features" + ("" if len(ps) == 1 else f" ({', '.join(who)})")))
        return hs, [[0.0] + list(ps)]

    # sigma_min is exactly 0 while the stack has fewer than p independent rows: show those steps
    # in a grey band at the bottom of the log axis instead of dropping them
    sig = {id(r): _valid(r, r.replay_sigma_min) for r in recs if r.replay_sigma_min is not None}
    pos = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in sig.values()]) if sig else np.array([])
    any_zero = any(np.any(v == 0) for v in sig.values())
    if pos.size:
        a, b = math.log10(pos.min()), math.log10(pos.max())
        lo, hi = 10 ** (math.floor(a) - 1), 10 ** (max(math.ceil(b), math.floor(a) + 1) + 0.3)
    else:
        lo, hi = 1e-12, 1e1
    floor = lo * (hi / lo) ** 0.045
    band_top = lo * (hi / lo) ** 0.09

    def sig_get(r: Record):
        v = sig.get(id(r))
        return None if v is None else np.where(v == 0, floor, v)

    def sig_extra(ax, t0, t1):
        if not any_zero:
            return [], []
        ax.axhspan(lo, band_top, color="0.5", alpha=0.18, lw=0, zorder=0, gid="sigma-zero-band")
        h = Patch(fc="0.5", alpha=0.3, label="grey band: $\\sigma_{min} = 0$ (rank below p)")
        return [h], []

    dt = float(recs[0].dt)
    w = max(1, int(round(window_s / dt)))
    panels = [
        _Panel("rank of the replay stack $\\Psi$ (eq 22)", "rank (independent samples)", _col("replay_rank"), step=True, extra=rank_extra),
        _Panel("$\\sigma_{min}$, the p-th singular value of $\\Psi$"
               + ("" if pos.size or not any_zero else ": 0 at every step"),
               "$\\sigma_{min}(\\Psi)$ (log scale)",
               sig_get, log=True, extra=sig_extra, ylim=(lo, hi)),
    ]
    if _any(recs, "inner_iterations"):
        panels.append(_Panel(f"critic iterations per step, moving mean over {w} steps ({w * dt:g} s)",
                             "iterations per step", lambda r: None if r.inner_iterations is None else
                             _moving_mean(_valid(r, r.inner_iterations), w)))
    return _save(_time_figure(recs, panels, "Experience replay: rank, conditioning and critic iterations",
                              subtitle=subtitle), path)


def _reference_gravity(recs: Sequence[Record], gravity) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, G(q_d(t))): the true gravity torque at the reference pose, the torque that holds the
    arm still there (at rest, the feed-forward a perfect controller needs).  None when not drawn."""
    if gravity is None:
        gravity = all(isinstance(r.meta, dict) and r.meta.get("plant") in ("analytic", "mujoco")
                      and not r.meta.get("model_path") for r in recs)
    if gravity is False:
        return None
    fn = gravity_torque if gravity is True else gravity
    ref = min(recs, key=lambda r: (r.diverged_at is not None, -r.n_steps))  # a whole reference if there is one
    nq = ref.n_state // 2
    if ref.n_input != nq:
        return None
    qd = ref.xd[:, :nq]
    ok = np.all(np.isfinite(qd), axis=1)
    if not ok.any():
        return None
    G = np.full((qd.shape[0], ref.n_input), np.nan)
    G[ok] = np.asarray(fn(qd[ok]), dtype=float).reshape(-1, ref.n_input)
    return ref.time, G


def plot_feedforward(records, path, gravity=None, *, subtitle: str = "") -> Path:
    """The learned feed-forward part of the control u_hat, one panel per input, against the
    true gravity torque at the reference's rest pose (the torque that holds the arm there).

    Parameters
    ----------
    records : Record or list of Record
        The runs to draw.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    gravity : None, bool or callable
        ``True``: the paper arm's G(q) (:func:`lhl_mujoco.plants.dynamics.gravity_torque`);
        a callable ``q -> torque`` for another arm; ``False``: no line; ``None`` (default):
        the paper arm's when every record's meta names the analytic or MuJoCo paper plant.
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    recs = _as_list(records)
    rest = _reference_gravity(recs, gravity)

    def grav(j):
        def draw(ax, t0, t1):
            t, G = rest
            sel = (t >= t0) & (t <= t1) & np.isfinite(G[:, j])
            if not sel.any():
                return [], []
            td, gd = _decimate(t[sel], G[sel, j])
            ax.plot(td, gd, color="k", ls="--", lw=1.5, zorder=5, gid="gravity")
            last = np.flatnonzero(sel)[-1]
            ax.annotate(f"{G[last, j]:.3g} N m", xy=(t[last], G[last, j]), xytext=(-3, 3), textcoords="offset points",
                        ha="right", va="bottom", fontsize=8, color="k", gid="gravity-value")
            h = Line2D([], [], color="k", ls="--", lw=1.5,
                       label="true gravity torque $G(q_d)$ at the reference pose")
            return [h], [G[sel, j]]
        return draw

    panels = [_Panel(f"learned feed-forward torque of joint {j + 1}", f"$\\hat u_{{{j + 1}}}$ (N m)",
                     _col("feedforward", j), extra=grav(j) if rest else None)
              for j in range(recs[0].n_input)]
    what = " against the true gravity torque" if rest else ""
    return _save(_time_figure(recs, panels, f"Learned feed-forward torque $\\hat u${what}", subtitle=subtitle,
                              unit=" N m"), path)


# ---------------------------------------------------------------------------- seed bars
def plot_seed_bars(summary, path, *, subtitle: str = "") -> Path:
    """Per-task RMS tracking error and cost, mean ± sd across seeds, per controller.

    Diverged seeds are left out of the bars and counted above them; a controller none of whose
    seeds finished a segment has no bar and no legend entry there, and is named below the axes.

    Parameters
    ----------
    summary : dict or list of Record
        The result of ``metrics.seed_summary`` ({controller: {tasks, total, ...}}), or records
        ({controller: [Record]} or a list) from which it is computed.
    path : str or os.PathLike
        The PNG to write (the SVG goes beside it).
    subtitle : str
        Appended to the figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    if isinstance(summary, Record) or (not isinstance(summary, dict)) or (
        summary and all(isinstance(v, (list, tuple)) for v in summary.values())
    ):
        summary = seed_summary(summary if not isinstance(summary, Record) else [summary])
    if not summary:
        raise ValueError("empty summary")
    allnames = list(summary)
    cmap = matplotlib.colormaps["tab10"]
    color = {nm: cmap(i % 10) for i, nm in enumerate(allnames)}

    def entries(s):
        return list(s["tasks"]) + [None] * (n_tasks - len(s["tasks"])) + [s["total"]]

    def mean_of(e, key):
        return np.nan if e is None or e[key]["mean"] is None else float(e[key]["mean"])

    n_tasks = max(len(s["tasks"]) for s in summary.values())
    first = summary[allnames[0]]["tasks"]
    groups = [f"task {first[i]['task'] + 1}" if i < len(first) else f"segment {i + 1}" for i in range(n_tasks)]
    panels = [("rms_error", "RMS tracking error $\\|e\\|$ (rad and rad/s)", "all tasks", "RMS tracking error"),
              ("cost", "summed cost (cost units)", "total", "summed cost")]
    # controllers with a bar somewhere; the rest (every seed diverged everywhere) are named in a note
    names = [nm for nm in allnames if any(np.isfinite(mean_of(e, k)) for e in entries(summary[nm]) for k, *_ in panels)]
    gone = [nm for nm in allnames if nm not in names]
    width = 0.8 / max(1, len(names))
    with matplotlib.rc_context(_STYLE):
        fig = _new_figure()
        axes = fig.subplots(1, 2)
        handles = {}
        n_div_marks = 0
        for ax, (key, ylabel, total_name, what) in zip(axes, panels):
            xs = np.arange(n_tasks + 1)
            heights = []
            for ci, name in enumerate(names):
                s = summary[name]
                es = entries(s)
                means = [mean_of(e, key) for e in es]
                sds = [0.0 if e is None or e[key]["sd"] is None else e[key]["sd"] for e in es]
                ns = [0 if e is None else e[key]["n"] for e in es]
                pos = xs - 0.4 + width * (ci + 0.5)
                heights += [m + sd for m, sd in zip(means, sds) if np.isfinite(m) and m > 0]
                bars = ax.bar(pos, means, width * 0.92, yerr=sds, capsize=3, color=color[name], error_kw={"lw": 1.0},
                              gid=f"bars:{name}")
                handles.setdefault(name, Patch(fc=color[name], label=f"{literal(name)} (n = {max(ns) if ns else 0} seeds)"))
                del bars
                for p, mval, sd, e in zip(pos, means, sds, entries(s)):
                    nd = 0 if e is None else e.get("n_diverged", 0)
                    n_div_marks += bool(nd)
                    if nd and np.isfinite(mval):
                        ax.annotate(f"{nd} div.", xy=(p, mval + sd), xytext=(0, 2), textcoords="offset points",
                                    ha="center", va="bottom", fontsize=7.5, color="firebrick", rotation=90)
                    elif nd:
                        ax.text(p, 0.01, f"{nd} div.", ha="center", va="bottom", fontsize=7.5, color="firebrick", rotation=90,
                                transform=blended_transform_factory(ax.transData, ax.transAxes))
            ax.set_xticks(xs, groups + [total_name])
            log = bool(heights) and max(heights) > 30 * min(heights)
            if log:
                ax.set_yscale("log")
            ax.set_ylabel(ylabel + (" (log scale)" if log else ""))
            ax.set_title(f"{what} per task (mean ± sd over seeds)")
            if heights:
                top = max(heights)
                ax.set_ylim(top=top * (3.0 if log else 1.18))  # room for the divergence counts
            ax.grid(True, axis="y", alpha=0.3)
            ax.grid(False, axis="x")
        hs = list(handles.values())
        if n_div_marks:
            hs.append(Patch(fc="white", ec="none", label="red 'k div.': k seeds diverged, left out of that bar"))
        note = ("no bar, every seed diverged: " + ", ".join(f"{nm} ({summary[nm]['n_records']} seeds)" for nm in gone)
                if gone else None)
        if hs:
            leg = fig.legend(handles=hs, loc="outside lower center", ncol=min(3, _ncol(hs)), frameon=False,
                             title=note, title_fontsize=9.5)
            if note:
                leg.get_title().set_color("firebrick")
        elif note:
            fig.text(0.5, 0.01, note, ha="center", va="bottom", color="firebrick", fontsize=9.5)
        fig.suptitle(_title("Across-seed comparison: RMS tracking error and cost per task", [], subtitle), fontsize=12.5)
        return _save(fig, path)


# ---------------------------------------------------------------------------- continual-learning probes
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
        raise ValueError(f"band must be one of {sorted(_BAND)}, got {band!r}")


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
    is a thin dashed line without a band.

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
    recs = _probed(_as_list(records))
    if not recs:
        raise ValueError("no record has probes (run with RunSpec(probe_every=...))")
    colors, counts = _colors(recs), _counts(recs)
    ref = max(recs, key=lambda r: r.n_steps)
    pr = ref.probes
    P = pr.tasks.size
    w0, w1 = (int(v) for v in pr.window)
    names = list(pr.names)
    task_names = _task_names(ref)
    with matplotlib.rc_context(_STYLE):
        fig = _new_figure()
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
                ctx = _is_context(group[0])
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
                                               label=f"{lab} (n = {len(group)} seed{'s' if len(group) != 1 else ''}){div}"))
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
        fig.legend(handles=hs, loc="outside lower center", ncol=_ncol(hs), frameon=False)
        line = "median" if band == "iqr" else "mean"
        fig.suptitle(_title(f"Forgetting: each task's error of the frozen controller during training ({line} over seeds)",
                            recs, subtitle), fontsize=12.5)
        return _save(fig, path)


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
    recs = [r for r in _probed(_as_list(records)) if r.probes.ff_steps.size and not _is_context(r)]
    if not recs:
        raise ValueError("no learning controller's record has feed-forward probes (run with RunSpec(probe_every=...))")
    counts = _counts(recs)
    labels = list(counts)
    ref = max(recs, key=lambda r: r.n_steps)
    pr = ref.probes
    m = pr.ff.shape[2]
    s = pr.ff_s
    # each snapshot: the task that had just ended there
    ends = [int(ref.task[min(max(int(k) - 1, 0), ref.n_steps - 1)]) for k in pr.ff_steps]
    names = _task_names(ref)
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
    with matplotlib.rc_context(_STYLE):
        fig = _new_figure()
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
        leg = fig.legend(handles=hs, loc="outside lower center", ncol=_ncol(hs), frameon=False,
                         title=f"A = {pose(pts[0])} rad ({', '.join(at[0]) or 'one end'}), B = {pose(pts[1])} rad "
                               f"({', '.join(at[1]) or 'other end'}); $\\hat u$ at e = 0, $\\dot q_d$ = 0",
                         title_fontsize=9.5)
        del leg
        line = "median" if band == "iqr" else "mean"
        fig.suptitle(_title(f"Learned feed-forward over the workspace at the end of each task ({line} over seeds)",
                            recs, subtitle), fontsize=12.5)
        return _save(fig, path)


# ---------------------------------------------------------------------------- all figures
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

    Parameters and selection as in :func:`make_all`.

    Returns
    -------
    list of tuple
        One ``(function, args, kwargs)`` per figure.
    """
    recs = _as_list(records)
    outdir = Path(outdir)
    opts = {"configs": configs, "gravity": gravity}
    jobs = []
    for name, fn, needs, kws in _FIGURES:
        if needs and not any(_any(recs, n) for n in needs):
            continue
        jobs.append((fn, (recs, outdir / f"{prefix}{name}.png"), {"subtitle": subtitle, **{k: opts[k] for k in kws}}))
    if any(c > 1 for c in _counts(recs).values()):
        jobs.append((plot_seed_bars, (recs, outdir / f"{prefix}seed_bars.png"), {"subtitle": subtitle}))
    return jobs


def _run_job(job) -> Path:
    fn, args, kwargs = job
    with matplotlib.rc_context(_STYLE):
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
    if lost:  # a drawing worker died (out of memory, a crash): draw those here, or fail here with the real error
        for x in lost:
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
