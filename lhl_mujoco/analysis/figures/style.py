"""The shared style of every figure: size, fonts, colours by label, legends, decimation, atomic PNG + SVG."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.errors import ConfigError, ConfigTypeError
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.rundir import atomic_path
from lhl_mujoco.runs.spec import CONTEXT

FIGSIZE = (12.0, 7.0)


DPI = 100  # -> 1200 x 700 px


MAX_POINTS = 4000


#: A run that diverges before this fraction of the schedule gets zoom panels of its own.
ZOOM_FRACTION = 0.2


#: At most this many off-scale peaks are marked per record, panel and edge.
MAX_PEAKS = 3


STYLE = {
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


TIME_LABEL = "time t = k dt (s)"


def as_list(records) -> list[Record]:
    if isinstance(records, Record):
        return [records]
    recs = list(records)
    if not recs:
        raise ConfigError("no records to plot")
    return recs


def distinct_colors(names: Sequence[str]) -> dict[str, tuple]:
    """One colour per name, none repeated: tab10 for up to 10 names, tab20 for up to 20, then a
    sampled hsv ring."""
    names = list(dict.fromkeys(names))
    if len(names) <= 10:
        cmap = matplotlib.colormaps["tab10"]
        return {nm: cmap(i) for i, nm in enumerate(names)}
    if len(names) <= 20:
        cmap = matplotlib.colormaps["tab20"]
        order = [*range(0, 20, 2), *range(1, 20, 2)]  # the ten strong colours first, then their light twins
        return {nm: cmap(order[i]) for i, nm in enumerate(names)}
    cmap, n = matplotlib.colormaps["hsv"], len(names)
    return {nm: cmap(i / n) for i, nm in enumerate(names)}


def label_colors(recs: Sequence[Record]) -> dict[str, tuple]:
    """One colour per record label, in order of first appearance, none repeated (:func:`distinct_colors`)."""
    return distinct_colors([r.label for r in recs])


def label_counts(recs: Sequence[Record]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in recs:
        out[r.label] = out.get(r.label, 0) + 1
    return out


def literal(text) -> str:
    """User text (a scenario, task or label name) as matplotlib draws it literally: ``$`` escaped,
    so ``a $\\foo{$ b`` is not read as mathtext (which fails, or draws something else)."""
    return str(text).replace("$", r"\$")


def legend_label(label: str, count: int) -> str:
    label = literal(label)
    return label if count == 1 else f"{label} ({count} seeds)"


def is_context(r: Record) -> bool:
    """A context controller (u0, computed torque, LQ): drawn for comparison, not for scale."""
    ctrl = r.meta.get("controller") if isinstance(r.meta, dict) else None
    if ctrl:
        return ctrl in CONTEXT
    return r.label.split(" [")[0] in CONTEXT


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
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


def moving_mean(y: np.ndarray, window: int) -> np.ndarray:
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


def new_figure() -> Figure:
    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path) -> Path:
    """Write ``path`` (PNG) and the same figure as SVG beside it, each atomically."""
    path = Path(path)
    with matplotlib.rc_context(STYLE):
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=DPI, format="png")
        with atomic_path(path.with_suffix(".svg")) as tmp:
            fig.savefig(tmp, format="svg", metadata={"Date": None})
    return path


def as_config(cfg) -> ControllerConfig | None:
    if cfg is None or isinstance(cfg, ControllerConfig):
        return cfg
    if isinstance(cfg, Mapping):
        return ControllerConfig.from_dict(dict(cfg))
    raise ConfigTypeError(f"a controller configuration must be a ControllerConfig or its dict, got {type(cfg).__name__}")


def as_configs(configs) -> dict[str, ControllerConfig]:
    return {str(k): c for k, c in ((k, as_config(v)) for k, v in (configs or {}).items()) if c is not None}


def title_of(title: str, recs: Sequence[Record], subtitle: str = "") -> str:
    seeds = sorted({int(r.seed) for r in recs})
    parts = [title]
    if subtitle:
        parts.append(literal(subtitle))
    elif len(seeds) == 1:
        parts.append(f"seed {seeds[0]}")
    return " | ".join(parts)


def valid(r: Record, y) -> np.ndarray:
    """``y`` (aligned with the steps, K or K+1 long) as float with steps >= divergence blanked."""
    y = np.array(y, dtype=float)
    if r.diverged_at is not None:
        y[int(r.diverged_at):] = np.nan
    return y


def task_labels(ref: Record) -> list[str]:
    names = ref.meta.get("task_names") if isinstance(ref.meta, dict) else None
    out = []
    for s, _ in ref.task_bounds:
        tid = int(ref.task[s])
        out.append(literal(names[tid]) if isinstance(names, (list, tuple)) and tid < len(names) else f"task {tid + 1}")
    return out


def legend_columns(handles) -> int:
    """Legend columns so that a row fits the figure's width (about 170 characters at this size)."""
    widest = max(len(h.get_label()) for h in handles) + 6
    return max(1, min(len(handles), 4, 170 // widest))


def trace(name: str, j: int | None = None):
    def get(r: Record):
        a = getattr(r, name)
        if a is None:
            return None
        return a if j is None else a[:, j]

    return get


def any_trace(recs: Sequence[Record], name: str) -> bool:
    return any(r.has_trace(name) for r in recs)


def state_symbol(n: int, j: int) -> tuple[str, str, str]:
    """(name, symbol, unit) of state component j of an n-state arm."""
    nq = n // 2
    if j < nq:
        return f"joint {j + 1} angle", f"$q_{{{j + 1}}}$", "rad"
    return f"joint {j - nq + 1} velocity", f"$\\dot q_{{{j - nq + 1}}}$", "rad/s"
