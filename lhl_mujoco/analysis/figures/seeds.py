"""Seed and ablation figures: every seed of every controller, per task, beside its mean ± sd."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from lhl_mujoco.analysis.figures.style import (
    STYLE,
    distinct_colors,
    legend_columns,
    literal,
    new_figure,
    save,
    title_of,
)
from lhl_mujoco.analysis.metrics import seed_summary
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.record import Record


def plot_seed_bars(summary, path, *, subtitle: str = "") -> Path:
    """Per-task RMS tracking error and cost of every seed, per controller, beside the mean ± sd.

    Each seed is a dot (spread sideways so that equal values stay apart); a light bar with an
    error line gives the mean ± sd of the finished seeds.  Diverged seeds are left out of the
    statistics and counted above them; a controller none of whose seeds finished a segment has no
    bar and no legend entry there, and is named below the axes.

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
        raise ConfigError("empty summary")
    allnames = list(summary)
    color = distinct_colors(allnames)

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
    with matplotlib.rc_context(STYLE):
        fig = new_figure()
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
                ax.bar(pos, means, width * 0.92, yerr=sds, capsize=3, color=color[name], alpha=0.3, ec=color[name],
                       error_kw={"lw": 1.0, "ecolor": "0.25"}, gid=f"bars:{name}")
                for p, e in zip(pos, es):
                    vals = np.array([np.nan if v is None else v for v in ([] if e is None else e[key]["values"])], float)
                    vals = vals[np.isfinite(vals)]
                    if vals.size:
                        jitter = (np.arange(vals.size) - 0.5 * (vals.size - 1)) / max(vals.size, 1) * width * 0.6
                        ax.plot(p + jitter, vals, ls="none", marker="o", ms=3.5, color=color[name], mec="0.15", mew=0.4,
                                zorder=4, gid=f"seeds:{name}")
                        heights.append(float(vals.max()))
                handles.setdefault(name, Patch(fc=color[name], label=f"{literal(name)} (n = {max(ns) if ns else 0} seeds)"))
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
            ax.set_title(f"{what} per task: every seed (dots), mean ± sd (bar)")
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
            leg = fig.legend(handles=hs, loc="outside lower center", ncol=min(3, legend_columns(hs)), frameon=False,
                             title=note, title_fontsize=9.5)
            if note:
                leg.get_title().set_color("firebrick")
        elif note:
            fig.text(0.5, 0.01, note, ha="center", va="bottom", color="firebrick", fontsize=9.5)
        fig.suptitle(title_of("Every seed: RMS tracking error and cost per task", [], subtitle), fontsize=12.5)
        return save(fig, path)
