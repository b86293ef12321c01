"""Time-series figures: states, errors, controls, TD error, cost, u~, weight norms, replay rank, feed-forward.

Each has the whole schedule on its time axis, task switches as grey dashed lines, and, when a run
diverged early, a zoom panel on the first moments (only the zoom when nothing survived)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from lhl_mujoco.analysis.figures.style import (
    MAX_PEAKS,
    STYLE,
    TIME_LABEL,
    ZOOM_FRACTION,
    any_trace,
    as_configs,
    as_list,
    decimate,
    is_context,
    label_colors,
    label_counts,
    legend_columns,
    legend_label,
    moving_mean,
    new_figure,
    save,
    state_symbol,
    task_labels,
    title_of,
    trace,
    valid,
)
from lhl_mujoco.analysis.metrics import moving_rms
from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.networks import critic_features
from lhl_mujoco.plants.dynamics import gravity_torque
from lhl_mujoco.runs.record import Record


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


def _time_figure(recs: Sequence[Record], panels: Sequence[_Panel], title: str, **kw) -> Figure:
    with matplotlib.rc_context(STYLE):
        return _draw_time_figure(recs, panels, title, **kw)


def _draw_time_figure(recs: Sequence[Record], panels: Sequence[_Panel], title: str, *, ncols: int = 1,
                      subtitle: str = "", unit: Sequence[str] | str = "") -> Figure:
    """The engine of every time-series figure: one axes per panel (plus a zoom axes per panel
    when a run diverged early), robust y-limits, off-scale marks, a legend below the axes."""
    colors = label_colors(recs)
    counts = label_counts(recs)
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
            y = valid(r, y)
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
    order = {id(r): (2.0 if is_context(r) else 3.0) + 0.001 * (len(recs) - i) for i, r in enumerate(recs)}
    drawn = {id(r) for rows in series for r, _, _ in rows}
    has_data = {lab for lab in counts if any(id(r) in drawn for r in recs if r.label == lab)}
    short = [r for r in recs if id(r) in drawn and r.diverged_at is not None and r.diverged_at * float(r.dt) < ZOOM_FRACTION * T]
    short_ids = {id(r) for r in short}  # by identity: Records compare by value (arrays)
    t_zoom = max(1.3 * max(r.diverged_at * float(r.dt) for r in short), 10 * dt) if short else None
    all_short = bool(short) and all(id(r) in short_ids for r in recs if id(r) in drawn)
    if all_short:  # nothing ran on: the zoom is the whole figure, with no empty frame beside it
        T, short, t_zoom = min(t_zoom, T), [], None

    # ---- layout: [zoom | main] per panel when a run diverged early (only the zoom when all did)
    fig = new_figure()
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
    switches = sorted(ts for ts in {k * float(r.dt) for r in recs for k in r.switch_steps} if ts < T)
    task_names = task_labels(recs[0]) if len(recs[0].task_bounds) > 1 else []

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
                td, yd = decimate(ts, ys)
                ax.plot(td, yd, color=colors[r.label], drawstyle="steps-post" if p.step else "default",
                        lw=0.9 if counts[r.label] > 1 else 1.3, alpha=0.7 if counts[r.label] > 1 else 0.95,
                        gid=f"data:{r.label}", zorder=order[id(r)])
                if not p.robust:
                    scale.append(ys)
                elif is_context(r):
                    context.append(ys)
                elif r.diverged_at is None or is_zoom or all_short:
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
                ax.set_xlabel(TIME_LABEL)
            if is_zoom:
                ax.set_title(f"zoom: first {t1:.3g} s", fontsize=9.5, pad=14 if (i < ncols and task_names) else 6)
                ax.set_ylabel("")
            else:
                ptitle = p.title
                if rows and all(id(r) in short_ids for r, _, _ in rows):
                    last = max(r.diverged_at for r, _, _ in rows) * dt
                    ptitle += (f" (all diverged by {last:.3g} s; first {T:.3g} s shown)" if all_short
                               else f" (all diverged by {last:.3g} s)")
                ax.set_title(ptitle, pad=14 if (i < ncols and task_names) else 6)
        if i < ncols and task_names:  # task names above the top row, inside the time range
            ax = mains[i]
            tr = blended_transform_factory(ax.transData, ax.transAxes)
            for (s, e), name in zip(recs[0].task_bounds, task_names):
                if s * dt >= T:
                    continue
                ax.text(0.5 * (s + min(e, T / dt)) * dt, 1.005, name, transform=tr, ha="center", va="bottom", fontsize=8.5,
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
                              label=legend_label(lab, c) + div))
    if switches:
        handles.append(Line2D([], [], color="0.4", ls="--", lw=1.0, label="task switch"))
    if any_peaks:
        handles.append(Line2D([], [], color="0.3", ls="none", marker="^", ms=7, mec="0.15",
                              label="off-scale (value of the peak beside it)"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=legend_columns(handles), frameon=False)
    fig.suptitle(title_of(title, recs, subtitle), fontsize=12.5)
    return fig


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
    recs = as_list(records)
    n = recs[0].n_state
    def same(a, b):
        if a.shape != b.shape:
            return False
        ok = np.isfinite(a) & np.isfinite(b)
        return bool(np.allclose(a[ok], b[ok]))

    refs: list[Record] = []  # records whose reference differs from those already drawn
    for r in sorted(recs, key=lambda q: q.diverged_at is not None):  # a whole reference first
        xd = valid(r, r.xd)
        if np.any(np.isfinite(xd)) and not any(same(valid(q, q.xd), xd) for q in refs):
            refs.append(r)

    def ref_extra(j):
        def draw(ax, t0, t1):
            vals = []
            for i, q in enumerate(refs):
                t = q.time
                sel = (t >= t0) & (t <= t1)
                y = valid(q, q.xd[:, j])[sel]
                td, yd = decimate(t[sel], y)
                ax.plot(td, yd, color="k", ls="--", lw=1.1, alpha=0.85 if i == 0 else 0.5, zorder=4, gid="reference")
                vals.append(y)
            h = Line2D([], [], color="k", ls="--", lw=1.1, label="reference $x_d$")
            return ([h] if refs else []), vals
        return draw

    panels = []
    for j in range(n):
        name, sym, u = state_symbol(n, j)
        panels.append(_Panel(f"{name} {sym}", f"{sym} ({u})", (lambda r, j=j: r.x[:, j]), extra=ref_extra(j)))
    return save(_time_figure(recs, panels, "Joint angles and velocities against the reference x_d",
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
    recs = as_list(records)
    nq = recs[0].n_state // 2
    panels = [
        _Panel("tracking error norm of all states $\\|x - x_d\\|$", "$\\|e\\|$ (rad and rad/s)",
               lambda r: np.linalg.norm(r.e, axis=1), log=True),
        _Panel("joint-angle error norm $\\|q - q_d\\|$", "$\\|e_q\\|$ (rad)",
               lambda r: np.linalg.norm(r.e[:, :nq], axis=1), log=True),
    ]
    return save(_time_figure(recs, panels, "Tracking error (log scale)", subtitle=subtitle), path)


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
    recs = as_list(records)
    panels = [_Panel(f"torque applied at joint {j + 1}, $u_{{{j + 1}}}$", f"$u_{{{j + 1}}}$ (N m)", trace("u", j))
              for j in range(recs[0].n_input)]
    return save(_time_figure(recs, panels, "Applied control torques u(k)", subtitle=subtitle, unit=" N m"), path)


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
    recs = as_list(records)
    dt = float(recs[0].dt)
    panels = [
        _Panel(f"moving RMS of the TD error over {window} steps ({window * dt:g} s)", "RMS TD error (cost units)",
               lambda r: None if r.td is None else moving_rms(valid(r, r.td), window), log=True),
    ]
    return save(_time_figure(recs, panels, "Critic's temporal-difference error (eq 14)", subtitle=subtitle), path)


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
    recs = as_list(records)

    def cum(r: Record):
        c = np.cumsum(np.nan_to_num(valid(r, r.cost)))
        return valid(r, c)

    def per_step(r: Record):
        c = valid(r, r.cost)
        return valid(r, moving_rms(np.sqrt(np.abs(c)), window) ** 2)  # moving mean of c >= 0

    dt = float(recs[0].dt)
    panels = [
        _Panel("cumulative cost $\\Sigma_{j \\leq k} L(j)$", "cumulative cost (cost units)", cum, robust=False),
        _Panel(f"utility $L(k) = e^T Q e + u^T R u$, moving mean over {window} steps ({window * dt:g} s)",
               "$L(k)$ (cost units)", per_step, log=True),
    ]
    return save(_time_figure(recs, panels, "Cost: cumulative and per step", subtitle=subtitle), path)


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
    recs = as_list(records)
    cfgs = as_configs(configs)
    m = recs[0].n_input
    clips = {r.label: _clip_of(cfgs.get(r.label)) for r in recs if r.has_trace("u_tilde")}
    known = {c for c in clips.values() if c is not None}
    modes = {mode for _, mode in known}
    colors = label_colors(recs)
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
                             f"$\\tilde u_{{{s}}} = \\hat u_{{{s}}} - u^*_{{{s}}}$ (N m)", trace("u_tilde", j),
                             extra=band("elementwise", j) if "elementwise" in modes else None))
    if not known:
        note = "unclipped (no error_clip)" if clips and all(lab in cfgs for lab in clips) else "clip not known"
    elif one:
        clip, mode = next(iter(known))
        note = f"{mode} clip at {clip:g} N m"
    else:
        note = "clips differ by controller"
    return save(_time_figure(recs, panels, f"Actor's control-input error (eq 25), {note}", subtitle=subtitle), path)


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
    recs = as_list(records)
    panels = []
    if any_trace(recs, "critic_norm"):
        panels.append(_Panel("critic: norm of all weights (hidden and output)", "$\\|W_c\\|$ (dimensionless)",
                             trace("critic_norm"), log="auto"))
    if any_trace(recs, "actor_norm"):
        panels.append(_Panel("actor: norm of all weights (hidden and output)", "$\\|W_a\\|$ (dimensionless)",
                             trace("actor_norm"), log="auto"))
    if not panels:
        panels.append(_Panel("critic weight norm (not recorded)", "$\\|W_c\\|$", trace("critic_norm")))
    return save(_time_figure(recs, panels, "Weight norms of the critic and the actor", subtitle=subtitle), path)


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
    recs = as_list(records)
    cfgs = as_configs(configs)
    n = recs[0].n_state
    dims = {r.label: _feature_dim(cfgs.get(r.label), n) for r in recs if r.has_trace("replay_rank")}
    ps = sorted({p for p in dims.values() if p})
    colors = label_colors(recs)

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
    sig = {id(r): valid(r, r.replay_sigma_min) for r in recs if r.replay_sigma_min is not None}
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
        _Panel("rank of the replay stack $\\Psi$ (eq 22)", "rank (independent samples)", trace("replay_rank"), step=True, extra=rank_extra),
        _Panel("$\\sigma_{min}$, the p-th singular value of $\\Psi$"
               + ("" if pos.size or not any_zero else ": 0 at every step"),
               "$\\sigma_{min}(\\Psi)$ (log scale)",
               sig_get, log=True, extra=sig_extra, ylim=(lo, hi)),
    ]
    if any_trace(recs, "inner_iterations"):
        panels.append(_Panel(f"critic iterations per step, moving mean over {w} steps ({w * dt:g} s)",
                             "iterations per step", lambda r: None if r.inner_iterations is None else
                             moving_mean(valid(r, r.inner_iterations), w)))
    return save(_time_figure(recs, panels, "Experience replay: rank, conditioning and critic iterations",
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
    recs = as_list(records)
    rest = _reference_gravity(recs, gravity)

    def grav(j):
        def draw(ax, t0, t1):
            t, G = rest
            sel = (t >= t0) & (t <= t1) & np.isfinite(G[:, j])
            if not sel.any():
                return [], []
            td, gd = decimate(t[sel], G[sel, j])
            ax.plot(td, gd, color="k", ls="--", lw=1.5, zorder=5, gid="gravity")
            last = np.flatnonzero(sel)[-1]
            ax.annotate(f"{G[last, j]:.3g} N m", xy=(t[last], G[last, j]), xytext=(-3, 3), textcoords="offset points",
                        ha="right", va="bottom", fontsize=8, color="k", gid="gravity-value")
            h = Line2D([], [], color="k", ls="--", lw=1.5,
                       label="true gravity torque $G(q_d)$ at the reference pose")
            return [h], [G[sel, j]]
        return draw

    panels = [_Panel(f"learned feed-forward torque of joint {j + 1}", f"$\\hat u_{{{j + 1}}}$ (N m)",
                     trace("feedforward", j), extra=grav(j) if rest else None)
              for j in range(recs[0].n_input)]
    what = " against the true gravity torque" if rest else ""
    return save(_time_figure(recs, panels, f"Learned feed-forward torque $\\hat u${what}", subtitle=subtitle,
                              unit=" N m"), path)
