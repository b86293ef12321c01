"""The figure of the critic / actor diagnostic (runs/diagnostics.py, issue 17): the critic's greedy
gain over training against the true value's."""
from __future__ import annotations

from typing import Sequence

import matplotlib
import numpy as np

from lhl_mujoco.analysis.figures.style import STYLE, as_list, label_colors, legend_columns, new_figure, save, title_of
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.record import Record

__all__ = ["DIAGNOSTIC_CAPTIONS", "plot_greedy_gain"]

#: One-line captions of the diagnostic figures, by the end of their file stem (report.md prints them).
DIAGNOSTIC_CAPTIONS = {
    "greedy_gain": "The greedy gain du*/de_q on each joint's own position error over training, from the critic (solid) "
                   "and from the true value of the frozen policy (dashed; the closed loop linearised at each task's "
                   "operating point, discrete Lyapunov), every seed; rows with identical gains on every seed are one line, named "
                   "'a = b', and each row is drawn thinner than the one before, so a row lying on another shows as its border; symmetric log scale, linear within +-10. Shaded red: the sign opposite to the true value's "
                   "on that joint (its median over the samples); there the actor's target grows with the error its own "
                   "overshoot causes, a runaway (on the paper arm, above zero).",
}


def _samples(r: Record):
    d = r.meta.get("diagnostics") if isinstance(r.meta, dict) else None
    s = (d or {}).get("samples") or {}
    if not s or not len(s.get("k", [])):
        return None
    return {k: np.asarray(v, float) if k != "in_quarter" else np.asarray(v, bool) for k, v in s.items()}


def plot_greedy_gain(records: Sequence[Record], path, *, subtitle: str = ""):
    """du*/de_q (diagonal, one panel per joint) from the critic and from the true value, over the run.
    Rows whose gains are identical on every seed are drawn once and named together ("a = b"); each
    row is drawn thinner than the one before, so a row lying on another shows as its border.

    Parameters
    ----------
    records : Record or sequence of Record
        Records whose ``meta["diagnostics"]`` has samples (``RunSpec(diagnose_every=...)``); others are left out.
    path : str or os.PathLike
        The PNG to write (an SVG is written beside it).
    subtitle : str
        Appended to the title.

    Returns
    -------
    pathlib.Path
    """
    recs = [r for r in as_list(records) if _samples(r) is not None]
    if not recs:
        raise ConfigError("no record has diagnostic samples (run with RunSpec(diagnose_every=...))")
    colors = label_colors(recs)
    # rows whose gains are identical on every seed (e.g. rows that share one critic) are drawn once, named together
    same: dict[bytes, list[str]] = {}
    for label in dict.fromkeys(r.label for r in recs):
        mine = sorted((r for r in recs if r.label == label), key=lambda r: int(r.seed))
        key = b"".join(np.round(np.r_[_samples(r)["gain_critic"].ravel(), _samples(r)["gain_true"].ravel()], 9).tobytes()
                       + str(int(r.seed)).encode() for r in mine)
        same.setdefault(key, []).append(label)
    name = {labels[0]: " = ".join(labels) for labels in same.values()}
    recs = [r for r in recs if r.label in name]
    m = _samples(recs[0])["gain_critic"].shape[1]
    fig = new_figure()
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    dt = recs[0].dt
    seen = set()
    # the first row drawn widest, each later one thinner: a row lying on another shows as its border
    order = list(dict.fromkeys(r.label for r in recs))
    width = {lab: max(3.4 - 1.2 * i, 0.9) for i, lab in enumerate(order)}
    for j, ax in enumerate(axes):
        lo, hi = [0.0], [0.0]
        for r in recs:
            s = _samples(r)
            t = s["k"] * dt
            kc, kt = s["gain_critic"][:, j, j], s["gain_true"][:, j, j]
            first = r.label not in seen and j == 0
            ax.plot(t, kc, color=colors[r.label], lw=width[r.label], alpha=0.9, label=f"{name[r.label]}: critic" if first else None)
            ax.plot(t, kt, color=colors[r.label], lw=width[r.label], ls="--", alpha=0.9, label=f"{name[r.label]}: true value" if first else None)
            if j == 0:
                seen.add(r.label)
            lo.append(np.nanmin(np.r_[kc, kt]))
            hi.append(np.nanmax(np.r_[kc, kt]))
        top, bot = max(max(hi) * 1.5, 30.0), min(min(lo) * 1.5, -30.0)
        # the wrong sign is the one opposite to the true value's gain on this joint (negative on the paper arm)
        true_sign = np.sign(np.nanmedian(np.concatenate([_samples(r)["gain_true"][:, j, j] for r in recs])))
        wrong_up = not true_sign > 0
        ax.axhspan(0.0, top, color="tab:red", alpha=0.10, lw=0) if wrong_up else ax.axhspan(bot, 0.0, color="tab:red", alpha=0.10, lw=0)
        ax.axhline(0.0, color="k", lw=1.2)
        ax.set_yscale("symlog", linthresh=10.0)  # both signs and their magnitudes (tens to thousands) readable
        ax.set_ylim(bot, top)
        ax.set_ylabel(f"du*$_{j + 1}$/de$_{{q{j + 1}}}$ (N m/rad)")
        ax.text(0.005, 0.97 if wrong_up else 0.03, "wrong sign (runaway)", transform=ax.transAxes, va="top" if wrong_up else "bottom",
                color="tab:red", fontsize=8)
        for b0, _ in recs[0].task_bounds[1:]:
            ax.axvline(b0 * dt, color="0.6", lw=0.8, ls=":")
    axes[-1].set_xlabel("time (s)")
    hs, _ = axes[0].get_legend_handles_labels()
    fig.legend(handles=hs, loc="outside lower center", ncol=legend_columns(hs), frameon=False)
    fig.suptitle(title_of("Critic's greedy gain vs the true value's", recs, subtitle))
    with matplotlib.rc_context(STYLE):
        return save(fig, path)
