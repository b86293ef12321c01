"""Continual-learning measures of a lifelong run whose last task returns to its first (docs/lifelong-suite.md).

For one record, with task ``first`` (default 0) and the return task ``ret`` (default the last):

* ``end_rms``        RMS ||e|| over the last ``window`` steps of the first task (what was learned);
* ``return_rms``     RMS ||e|| over the first ``window`` steps of the return task;
* ``recall_rms``     RMS ||e|| over steps [skip, skip + window) of the return task: back at the first
                     task's reference once the blend (``skip`` steps) is over, before the actor relearns;
* ``forgetting``     recall_rms - end_rms (positive: worse on return than when the task was left);
* ``backward_transfer``  end_rms - final_rms, final_rms the RMS over the return task's last ``window``
                     steps (positive: the first task is tracked better at the end than when it was left,
                     the BWT of Lopez-Paz and Ranzato 2017 with task 3 as the re-test of task 1);
* ``ff_end``, ``ff_recall``, ``ff_drift``  the mean learned feed-forward (Record.feedforward) over the
                     same two windows and the norm of their difference (the actor's forgetting, N m);
* per-task RMS and cost, total cost, diverged_at.

:func:`continual_summary` reduces over seeds (mean, sd, n per controller) and pairs a method with
baselines seed by seed (percent reductions, seeds improved) through :func:`metrics.paired_summary`.
Diverged records are left out of the per-controller means and counted; a pair with a diverged side is
left out of the paired reductions and counted too.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from lhl_mujoco.analysis.metrics import paired_summary, summarize
from lhl_mujoco.runs.record import Record, jsonable

__all__ = ["continual_metrics", "continual_summary", "continual_markdown", "SCALARS"]

SCALARS = ("end_rms", "return_rms", "recall_rms", "final_rms", "forgetting", "backward_transfer", "ff_drift",
           "rms_t1", "rms_t2", "rms_t3", "cost_t1", "cost_t2", "cost_t3", "total_cost")


def _rms(e) -> float | None:
    e = np.asarray(e, float)
    if not len(e) or not np.all(np.isfinite(e)):
        return None
    return float(np.sqrt(np.mean(np.sum(e * e, axis=-1))))


def _mean_ff(record: Record, a: int, b: int):
    ff = record.feedforward
    if ff is None or b <= a:
        return None
    f = np.asarray(ff[a:b], float)
    if not np.all(np.isfinite(f)):
        return None
    return f.mean(axis=0)


def continual_metrics(record: Record, window: int = 500, skip: int = 300, first: int = 0, ret: int = -1) -> dict:
    """The measures of the module docstring for one record (None where a window is missing or diverged).

    Parameters
    ----------
    record : Record
        A lifelong rollout with at least two tasks.
    window : int
        Steps per measuring window.
    skip : int
        Steps of the return task before ``recall_rms`` starts (the suite's blend, 3 s = 300 steps).
    first, ret : int
        Indices (into ``record.task_bounds``) of the first task and of the task that returns to it.

    Returns
    -------
    dict
    """
    bounds = record.task_bounds
    if len(bounds) < 2:
        raise ValueError(f"continual metrics need at least two tasks, the record has {len(bounds)}")
    (a1, b1), (a3, b3) = bounds[first], bounds[ret]
    e = record.e[:-1]
    valid = record.valid_steps
    w = int(window)
    # every window is clipped to its task (short tasks give shorter windows, none past the task)
    end_w = (max(a1, b1 - w), b1)
    ret_w = (a3, min(b3, a3 + w))
    rec_w = (min(b3, a3 + skip), min(b3, a3 + skip + w))
    fin_w = (max(a3, b3 - w), b3)

    def rms(win):
        a, b = win
        return _rms(e[a:b]) if b <= valid else None

    def ff(win):
        return _mean_ff(record, *win) if win[1] <= valid else None

    end, recall, final = rms(end_w), rms(rec_w), rms(fin_w)
    f_end, f_rec = ff(end_w), ff(rec_w)
    out = {
        "label": record.label, "seed": int(record.seed), "diverged_at": record.diverged_at,
        "end_rms": end, "return_rms": rms(ret_w), "recall_rms": recall, "final_rms": final,
        "forgetting": None if end is None or recall is None else recall - end,
        "backward_transfer": None if end is None or final is None else end - final,
        "ff_end": None if f_end is None else f_end.tolist(),
        "ff_recall": None if f_rec is None else f_rec.tolist(),
        "ff_drift": None if f_end is None or f_rec is None else float(np.linalg.norm(f_rec - f_end)),
        "total_cost": float(np.sum(record.cost)) if record.diverged_at is None else None,
    }
    for i, (a, b) in enumerate(bounds[:3]):
        out[f"rms_t{i + 1}"] = rms((a, b))
        out[f"cost_t{i + 1}"] = float(np.sum(record.cost[a:b])) if b <= valid else None
    return jsonable(out)


def _groups(records) -> dict[str, list[Record]]:
    g: dict[str, list[Record]] = {}
    for r in records:
        g.setdefault(r.label, []).append(r)
    return g


def continual_summary(records: Sequence[Record], method: str | None = None, baselines: Sequence[str] = (),
                      window: int = 500, skip: int = 300) -> dict:
    """Per controller: each scalar of :data:`SCALARS` summarised over seeds, the diverged seeds; and
    ``method`` paired with every label of ``baselines`` seed by seed (task-3 RMS / cost, total cost,
    return and recall RMS: percent reductions, positive = method lower).

    Returns
    -------
    dict
        {"per_controller": {label: {"n": .., "diverged": [seeds], scalar: summarize(..)}},
         "paired": {baseline: {key: paired_summary(..) + "n_pairs_diverged"}}, "window", "skip"}
    """
    per, mets = {}, {}
    for label, recs in _groups(records).items():
        ms = {int(r.seed): continual_metrics(r, window, skip) for r in recs}
        mets[label] = ms
        ok = [m for m in ms.values() if m["diverged_at"] is None]
        entry = {"n": len(ms), "diverged": sorted(s for s, m in ms.items() if m["diverged_at"] is not None)}
        for k in SCALARS:
            entry[k] = summarize([m[k] for m in ok])
        per[label] = entry
    paired = {}
    if method is not None and method in mets:
        for b in baselines:
            if b not in mets:
                continue
            seeds = sorted(set(mets[method]) & set(mets[b]))
            both = [s for s in seeds if mets[method][s]["diverged_at"] is None and mets[b][s]["diverged_at"] is None]
            entry = {"n_pairs": len(seeds), "n_pairs_diverged": len(seeds) - len(both)}
            for k in ("rms_t3", "cost_t3", "total_cost", "return_rms", "recall_rms", "rms_t1", "rms_t2"):
                entry[k] = paired_summary([mets[method][s][k] for s in both], [mets[b][s][k] for s in both])
            paired[b] = entry
    return jsonable({"per_controller": per, "paired": paired, "method": method, "window": window, "skip": skip})


def _ms(s, spec=".3f") -> str:
    if s is None or s.get("mean") is None:
        return "—"
    return f"{s['mean']:{spec}}±{s['sd']:{spec}}"


def continual_markdown(summary: dict) -> str:
    """Two tables: the per-controller measures, and the method's paired reductions."""
    cols = ("rms_t1", "rms_t2", "rms_t3", "return_rms", "recall_rms", "forgetting", "backward_transfer", "ff_drift", "total_cost")
    lines = ["| controller | n | diverged | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 3)]
    for label, e in summary["per_controller"].items():
        cells = [_ms(e[c], ".0f" if c == "total_cost" else (".1f" if c == "ff_drift" else ".3f")) for c in cols]
        lines.append(f"| {label} | {e['n']} | {len(e['diverged'])} {e['diverged'] if e['diverged'] else ''} | " + " | ".join(cells) + " |")
    if summary.get("paired"):
        lines += ["", f"{summary['method']} against each baseline: per-seed percent reduction, mean ± sd "
                      "(positive = lower), seeds improved / pairs",
                  "", "| baseline | pairs (diverged) | task-3 RMS | task-3 cost | total cost | return RMS | recall RMS | task-1 RMS | task-2 RMS |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for b, e in summary["paired"].items():
            def red(k, e=e):
                p = e[k]
                return "—" if p["mean"] is None else f"{p['mean']:+.1f} ± {p['sd']:.1f} % ({p['n_improved']}/{p['n']})"
            lines.append(f"| {b} | {e['n_pairs']} ({e['n_pairs_diverged']}) | " + " | ".join(
                red(k) for k in ("rms_t3", "cost_t3", "total_cost", "return_rms", "recall_rms", "rms_t1", "rms_t2")) + " |")
    return "\n".join(lines) + "\n"
