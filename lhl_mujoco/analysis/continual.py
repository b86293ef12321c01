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
from lhl_mujoco.core.switching import DEFAULT_TOLERANCE, score_detections
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.record import Record, jsonable

__all__ = ["continual_metrics", "continual_summary", "continual_markdown", "SCALARS", "suite_metrics", "suite_summary",
           "suite_markdown", "detection_metrics", "SUITE_SCALARS", "EVIDENCE_RISE", "aim_cell", "aim_reason", "aim_shortfall", "HOLDS_WHAT_MOVES",
           "is_context_label"]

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
        raise ConfigError(f"continual metrics need at least two tasks, the record has {len(bounds)}")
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

    Parameters
    ----------
    records : sequence of Record
        The study's records, all controllers and seeds (grouped by label).
    method : str, optional
        The label paired with the baselines; None: no pairing.
    baselines : sequence of str
        The labels ``method`` is paired with.
    window, skip : int
        As in :func:`continual_metrics` (default 500 and 300 steps).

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
    """Two tables: the per-controller measures, and the method's paired reductions.

    Parameters
    ----------
    summary : dict
        What :func:`continual_summary` returned.

    Returns
    -------
    str
        Markdown.
    """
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


# ------------------------------------------------------------------------- suites with revisits
# Continual-learning measures of a run over a suite of >= 2 tasks in which operating points recur
# (runs/suites.py: revisit, revisit-conflict, revisit-three), read from the frozen-controller probes
# (runs/probes.py: p_j(t) = the RMS ||e|| of the controller frozen at step t on distinct task j's probe
# window; its checkpoints include every switch).  Errors: lower is better.  Segment i = the i-th task
# of the schedule, [a_i, b_i), at distinct task j = tau(i).
#
# * ACC  = mean_j p_j(K): the final average frozen error over every task seen (Continual World's
#          average performance, as an error);
# * forgetting of a departure (segment i left, task j): p_j at the next visit's start (or at K) minus
#          p_j(b_i), and relative to p_j(b_i) (``rise``); per task, the mean over its departures;
# * BWT  = mean over segments i < N of p_tau(i)(b_i) - p_tau(i)(K) (Lopez-Paz and Ranzato 2017 as an
#          error: positive = tracked better at the end than when it was left);
# * forward transfer of a first visit i > 0: (E_fresh - E_i) / E_fresh, E the online RMS ||e|| over
#          the segment and E_fresh that of the same controller trained from scratch on that segment
#          alone (RunSpec(segment=i)): positive = what came before helped;
# * per segment: the online RMS, the tail RMS (last ``tail`` steps, noise-free in these suites), the
#          cost, the recall (p_j(a_i), the frozen error before the task trains) and p_j(b_i);
# * the suite's forgetting evidence: the largest relative rise of any departure (its hybrid-only row
#          must show >= 30 %, ``EVIDENCE_RISE``).
#: The relative rise of a left task's frozen error that counts as forgetting evidence.
EVIDENCE_RISE = 0.30
#: Tail (steps) of each segment scored as the noise-free tail.
SEGMENT_TAIL = 400


def _probe_at(pr, step: int, column: int):
    hit = np.flatnonzero(pr.steps == int(step))
    if not hit.size:
        return None
    v = float(pr.rms[hit[0], column])
    return v if np.isfinite(v) else None


def _rel(a, b):
    return None if a is None or b is None or b == 0 else (a - b) / b


def suite_metrics(record: Record, fresh: dict | None = None, tail: int = SEGMENT_TAIL) -> dict:
    """The measures above for one probed record of a suite.

    Parameters
    ----------
    record : Record
        A rollout with probes (``RunSpec(probe_every=...)``) over a schedule of >= 2 tasks.
    fresh : dict, optional
        {segment i: the fresh learner's record of segment i} for the forward transfer.
    tail : int
        Steps of each segment's noise-free tail.

    Returns
    -------
    dict
        ``segments`` (per segment), ``departures``, ``forgetting`` / ``forgetting_rel`` (per distinct
        task), ``acc``, ``bwt``, ``fwt``, ``max_rise``, ``revisit_rms`` / ``new_rms`` (mean online RMS
        over the revisits / the first visits after the first task), ``revisit_tail``, ``total_cost``,
        ``diverged_at``; None where a window is missing or diverged.
    """
    pr = record.probes
    if pr is None:
        raise ConfigError("suite metrics need a probed record (RunSpec(probe_every=...))")
    bounds = record.task_bounds
    if len(bounds) < 2:
        raise ConfigError(f"suite metrics need at least two tasks, the record has {len(bounds)}")
    if len(pr.same_as) != len(bounds):
        raise ConfigError(f"the probes map {len(pr.same_as)} tasks, the record has {len(bounds)}")
    tau = [int(v) for v in pr.same_as]
    K = record.n_steps
    e = record.e[:-1]
    valid = record.valid_steps
    fresh = fresh or {}
    segs = []
    for i, (a, b) in enumerate(bounds):
        ok = b <= valid
        rms = _rms(e[a:b]) if ok else None
        seg = {"task": tau[i], "revisit": tau[i] in tau[:i], "rms": rms,
               "tail_rms": _rms(e[max(a, b - tail):b]) if ok else None,
               "cost": float(np.sum(record.cost[a:b])) if ok else None,
               "recall": _probe_at(pr, a, tau[i]), "end_probe": _probe_at(pr, b, tau[i]),
               "fresh_rms": None, "forward_transfer": None}
        f = fresh.get(i)
        if f is not None and not seg["revisit"] and i > 0:
            fr = _rms(f.e[:-1][: f.valid_steps]) if f.diverged_at is None else None
            seg["fresh_rms"] = fr
            seg["forward_transfer"] = None if fr is None or rms is None or fr == 0 else (fr - rms) / fr
        segs.append(seg)
    deps = []
    for i, (_, b) in enumerate(bounds[:-1]):
        j = tau[i]
        nxt = next((bounds[t][0] for t in range(i + 1, len(bounds)) if tau[t] == j), K)
        left = _probe_at(pr, b, j)
        back = _probe_at(pr, nxt, j)
        inside = [float(pr.rms[c, j]) for c in np.flatnonzero((pr.steps >= b) & (pr.steps <= nxt)) if np.isfinite(pr.rms[c, j])]
        deps.append({"segment": i, "task": j, "left": left, "back": back, "returns_at": int(nxt),
                     "rise": None if left is None or back is None else back - left, "rise_rel": _rel(back, left),
                     "peak_rel": _rel(max(inside), left) if inside else None})
    tasks = sorted(set(tau))
    finals = [_probe_at(pr, K, j) for j in tasks] if record.diverged_at is None else [None] * len(tasks)
    forgetting, forgetting_rel = {}, {}
    for j in tasks:
        r = [d["rise"] for d in deps if d["task"] == j and d["rise"] is not None]
        rr = [d["rise_rel"] for d in deps if d["task"] == j and d["rise_rel"] is not None]
        forgetting[j] = float(np.mean(r)) if r else None
        forgetting_rel[j] = float(np.mean(rr)) if rr else None
    bwt = [segs[i]["end_probe"] - finals[tasks.index(tau[i])] for i in range(len(bounds) - 1)
           if segs[i]["end_probe"] is not None and finals[tasks.index(tau[i])] is not None]
    fwt = [s["forward_transfer"] for s in segs if s["forward_transfer"] is not None]
    rises = [d["rise_rel"] for d in deps if d["rise_rel"] is not None]

    def mean_of(key, pick):
        v = [s[key] for s in segs if pick(s) and s[key] is not None]
        return float(np.mean(v)) if v and len(v) == sum(1 for s in segs if pick(s)) else None

    return jsonable({
        "label": record.label, "seed": int(record.seed), "diverged_at": record.diverged_at,
        "segments": segs, "departures": deps, "tasks": tasks, "final": finals,
        "acc": float(np.mean(finals)) if finals and all(v is not None for v in finals) else None,
        "bwt": float(np.mean(bwt)) if bwt else None, "fwt": float(np.mean(fwt)) if fwt else None,
        "forgetting": forgetting, "forgetting_rel": forgetting_rel, "max_rise": max(rises) if rises else None,
        "revisit_rms": mean_of("rms", lambda s: s["revisit"]), "revisit_tail": mean_of("tail_rms", lambda s: s["revisit"]),
        "revisit_recall": mean_of("recall", lambda s: s["revisit"]),
        "new_rms": mean_of("rms", lambda s: not s["revisit"] and s is not segs[0]),
        "new_tail": mean_of("tail_rms", lambda s: not s["revisit"] and s is not segs[0]),
        "total_cost": float(np.sum(record.cost)) if record.diverged_at is None else None,
        "switches": detection_metrics(record),
    })


def detection_metrics(record: Record, tolerance: int = DEFAULT_TOLERANCE) -> dict | None:
    """The switch detector's delays and false alarms in one record (None when the switches were given).

    Parameters
    ----------
    record : Record
    tolerance : int
        A detection within this many steps after a true switch counts as its detection (default 500).

    Returns
    -------
    dict or None
    """
    log = (record.meta or {}).get("switches")
    if not log or log.get("mode", "given") == "given":
        return None
    out = score_detections(record.switch_steps, log.get("detected", []), tolerance)
    out["mode"] = log["mode"]
    return out


#: The per-seed scalars of :func:`suite_metrics` that :func:`suite_summary` reduces and pairs.
SUITE_SCALARS = ("acc", "bwt", "fwt", "max_rise", "revisit_rms", "revisit_tail", "revisit_recall", "new_rms", "new_tail",
                 "total_cost")
#: Paired against the baseline (percent reductions, positive = the row lower).
SUITE_PAIRED = ("revisit_rms", "revisit_tail", "revisit_recall", "new_rms", "new_tail", "acc", "total_cost")
#: The aim of issue 17 item 3: a row beats the baseline on the revisits by this much ...
AIM_REVISIT = 20.0
#: ... on at least this fraction of the seeds, without costing a new task more than AIM_NEW_COST percent.
AIM_SEEDS = 0.8
AIM_NEW_COST = 5.0


def suite_summary(records: Sequence[Record], fresh: Sequence[Record] = (), baseline: str | None = None,
                  given_of: dict | None = None) -> dict:
    """Per row (label): every scalar of :data:`SUITE_SCALARS` and each segment's RMS over seeds, the
    forgetting per task, the diverged seeds, the detector's delays and false alarms; each row paired
    seed by seed with ``baseline`` (:data:`SUITE_PAIRED`, and the aim of issue 17), and each row with
    detected switches with its row with given ones (``given_of``: {detected label: given label}).

    ``fresh``: the fresh learners' records (``meta['segment']`` says which), matched by label and seed.
    The forgetting evidence: the baseline row's seeds with a relative rise of at least
    :data:`EVIDENCE_RISE` on some departure.

    Parameters
    ----------
    records : sequence of Record
        The suite study's records (probed: ``RunSpec(probe_every=...)``), all rows and seeds.
    fresh : sequence of Record
        The fresh learners of the later tasks (:func:`~lhl_mujoco.runs.spec.fresh_specs`), for the
        forward transfer; empty: no forward transfer.
    baseline : str, optional
        The label every row is paired with; None: no pairing.
    given_of : dict of str to str, optional
        {label with detected switches: its label with given switches}.

    Returns
    -------
    dict
        JSON-able.
    """
    fr: dict = {}
    for f in fresh:
        fr.setdefault((f.label, int(f.seed)), {})[int(f.meta["segment"])] = f
    mets: dict[str, dict[int, dict]] = {}
    for r in records:
        mets.setdefault(r.label, {})[int(r.seed)] = suite_metrics(r, fr.get((r.label, int(r.seed))))
    per = {}
    for label, ms in mets.items():
        ok = [m for m in ms.values() if m["diverged_at"] is None]
        entry = {"n": len(ms), "diverged": sorted(s for s, m in ms.items() if m["diverged_at"] is not None)}
        for k in SUITE_SCALARS:
            entry[k] = summarize([m[k] for m in ok])
        nseg = max((len(m["segments"]) for m in ok), default=0)
        entry["segment_rms"] = [summarize([m["segments"][i]["rms"] for m in ok if i < len(m["segments"])]) for i in range(nseg)]
        entry["segment_tail"] = [summarize([m["segments"][i]["tail_rms"] for m in ok if i < len(m["segments"])]) for i in range(nseg)]
        entry["revisit"] = [s["revisit"] for s in ok[0]["segments"]] if ok else []
        tasks = sorted({j for m in ok for j in m["forgetting_rel"]}, key=int)
        entry["forgetting_rel"] = {j: summarize([m["forgetting_rel"].get(j) for m in ok]) for j in tasks}
        entry["forgetting"] = {j: summarize([m["forgetting"].get(j) for m in ok]) for j in tasks}
        entry["evidence_seeds"] = sorted(s for s, m in ms.items() if m["max_rise"] is not None and m["max_rise"] >= EVIDENCE_RISE)
        sw = [m["switches"] for m in ms.values() if m["switches"]]
        if sw:
            delays = [d for s in sw for d in s["delays"] if d is not None]
            entry["detection"] = {"mode": sw[0]["mode"], "runs": len(sw), "switches": sum(s["n_given"] for s in sw),
                                  "missed": sum(s["missed"] for s in sw), "false_alarms": sum(len(s["false_alarms"]) for s in sw),
                                  "delay": summarize(delays), "max_delay": max(delays) if delays else None}
        per[label] = entry

    def pair(a, b):
        seeds = sorted(set(mets[a]) & set(mets[b]))
        both = [s for s in seeds if mets[a][s]["diverged_at"] is None and mets[b][s]["diverged_at"] is None]
        out = {"n_pairs": len(seeds), "n_pairs_diverged": len(seeds) - len(both)}
        for k in SUITE_PAIRED:
            out[k] = paired_summary([mets[a][s][k] for s in both], [mets[b][s][k] for s in both])
        rv = out["revisit_rms"]["values"]
        out["revisit_seeds_20"] = sum(1 for v in rv if v is not None and v >= AIM_REVISIT)
        nv = [v for v in out["new_rms"]["values"] if v is not None]
        out["aim_met"] = bool(both) and out["revisit_seeds_20"] >= AIM_SEEDS * len(both) and bool(nv) \
            and float(np.mean(nv)) >= -AIM_NEW_COST
        return out

    paired = {}
    if baseline in mets:
        paired = {label: pair(label, baseline) for label in mets if label != baseline}
    vs_given = {a: pair(a, b) for a, b in (given_of or {}).items() if a in mets and b in mets}
    return jsonable({"per_row": per, "baseline": baseline, "paired": paired, "vs_given": vs_given,
                     "evidence_rise": EVIDENCE_RISE, "evidence": _evidence(per.get(baseline)) if baseline in per else None})


def _evidence(entry) -> dict:
    n = entry["n"] - len(entry["diverged"])
    return {"seeds": entry["evidence_seeds"], "n": n, "holds": n > 0 and len(entry["evidence_seeds"]) == n,
            "max_rise": entry["max_rise"]}


def _pct(p) -> str:
    return "—" if p is None or p.get("mean") is None else f"{p['mean']:+.1f} ± {p['sd']:.1f} % ({p['n_improved']}/{p['n']})"


#: paired means (percent) below this are read as the baseline's own numbers (a row equal to it)
SAME_AS_BASELINE = 0.05
#: the smallest recall gain and tail loss (percent) that :func:`aim_reason` calls starting better and ending worse
START_END_MIN = 5.0


def _mean(p) -> float | None:
    return None if p is None or p.get("mean") is None else float(p["mean"])


def is_context_label(label: str) -> bool:
    """A context row of a family ('u0 [family]', 'computed-torque [family]'): no learner, no reason to give.

    Parameters
    ----------
    label : str

    Returns
    -------
    bool
    """
    return label.endswith("]") and " [" in label


def aim_cell(label: str, p: dict) -> str:
    """The aim column: 'met' / 'not met' for a learner, '—' for a context row (no learner to judge).

    Parameters
    ----------
    label : str
        The row.
    p : dict
        Its entry of :func:`suite_summary`'s ``paired``.

    Returns
    -------
    str
    """
    if is_context_label(label):
        return "— (context)"
    return "met" if p["aim_met"] else "not met"


#: the words of :func:`aim_reason`'s first cause, which the verdict explains once
HOLDS_WHAT_MOVES = "holds from the earlier visits what the revisit has to move, while the baseline relearns within the visit"


def _aim_parts(p: dict) -> list[tuple[str, str]]:
    """The reasons a row paired with the baseline misses the aim, each as (long, short) words: the one
    source of :func:`aim_reason` (continual.md) and :func:`aim_shortfall` (the report's verdict)."""
    if p.get("aim_met"):
        return []
    rv, rc, tl, nw = (_mean(p.get(k)) for k in ("revisit_rms", "revisit_recall", "revisit_tail", "new_rms"))
    if rv is None or all(v is None or abs(v) < SAME_AS_BASELINE for v in (rv, rc, tl, nw)):
        return []  # nothing measured, or the baseline's own numbers (a row equal to it)
    parts = []
    if rc is not None and tl is not None and rc >= START_END_MIN and tl <= -START_END_MIN:
        parts.append((f"it starts each revisit {rc:.0f} % lower (recall) but ends it {-tl:.0f} % higher (tail): it "
                      f"{HOLDS_WHAT_MOVES}",
                      f"starts the revisits {rc:.0f} % lower, ends them {-tl:.0f} % higher"))
    elif rc is not None and rc <= 0:
        parts.append((f"it does not start the revisits lower (recall {rc:+.0f} %)", f"no lower start (recall {rc:+.0f} %)"))
    if rv < AIM_REVISIT:
        parts.append((f"net, the revisits' RMS is {rv:+.1f} % against the aim's {AIM_REVISIT:.0f} %", f"revisit RMS {rv:+.1f} %"))
    elif p.get("revisit_seeds_20", 0) < AIM_SEEDS * p["revisit_rms"].get("n", 0):
        parts.append((f"{rv:+.1f} % on the mean, but only {p['revisit_seeds_20']}/{p['revisit_rms']['n']} seeds reach {AIM_REVISIT:.0f} %",
                      f"revisit RMS {rv:+.1f} %, {p['revisit_seeds_20']}/{p['revisit_rms']['n']} seeds >= {AIM_REVISIT:.0f} %"))
    if nw is not None and nw < -AIM_NEW_COST:
        parts.append((f"and it costs the new tasks {-nw:.1f} % (the aim allows {AIM_NEW_COST:.0f} %)", f"new tasks {-nw:.1f} % worse"))
    return parts


def aim_reason(p: dict) -> str | None:
    """Why a row paired with the baseline misses the aim of issue 17, item 3, in words from its own
    paired reductions: the recall (each revisit's start), the revisit tail (its end), the revisit RMS
    and the new tasks' RMS.  None where the aim is met or nothing was measured.

    Parameters
    ----------
    p : dict
        One entry of :func:`suite_summary`'s ``paired``.

    Returns
    -------
    str or None
    """
    parts = _aim_parts(p)
    return "; ".join(a for a, _ in parts) if parts else None


def aim_shortfall(p: dict) -> str | None:
    """:func:`aim_reason` in a few words (the same conditions and numbers), for the report's verdict.

    Parameters
    ----------
    p : dict
        One entry of :func:`suite_summary`'s ``paired``.

    Returns
    -------
    str or None
    """
    parts = _aim_parts(p)
    return "; ".join(b for _, b in parts) if parts else None


def suite_markdown(summary: dict, suite: str = "") -> str:
    """The tables of :func:`suite_summary`: per row, per segment, the paired reductions and the aim,
    the forgetting evidence, and the switch detection.

    Parameters
    ----------
    summary : dict
        What :func:`suite_summary` returned.
    suite : str
        The suite's name, for the headings ('' when unnamed).

    Returns
    -------
    str
        Markdown.
    """
    per = summary["per_row"]
    L = []
    ev = summary.get("evidence")
    base = summary.get("baseline")
    if ev:
        mr = ev["max_rise"]
        L += [f"**Forgetting evidence** ({base}): the largest relative rise of a left task's frozen error while other "
              f"tasks train is {_ms(mr, '.2f')} (mean ± sd over seeds); >= {100 * summary['evidence_rise']:.0f} % on "
              f"{len(ev['seeds'])}/{ev['n']} seeds ({'holds' if ev['holds'] else 'does NOT hold on every seed'}).", ""]
    cols = ("acc", "bwt", "fwt", "max_rise", "revisit_rms", "revisit_recall", "revisit_tail", "new_rms", "new_tail", "total_cost")
    L += ["| row | n | diverged | ACC | BWT | FWT | max rise | revisit RMS | revisit recall | revisit tail | new-task RMS | new-task tail | total cost |",
          "|" + "---|" * (len(cols) + 3)]
    for label, e in per.items():
        cells = [_ms(e[c], ".0f" if c == "total_cost" else ".3f") for c in cols]
        L.append(f"| {label} | {e['n']} | {len(e['diverged'])} | " + " | ".join(cells) + " |")
    L += ["", "Per segment, online RMS ||e|| (tail in brackets); * = a revisit:", ""]
    nseg = max(len(e["segment_rms"]) for e in per.values()) if per else 0
    rv = next((e["revisit"] for e in per.values() if e["revisit"]), [False] * nseg)
    L += ["| row | " + " | ".join(f"{i + 1}{'*' if i < len(rv) and rv[i] else ''}" for i in range(nseg)) + " | forgetting per task (relative) |",
          "|" + "---|" * (nseg + 2)]
    for label, e in per.items():
        segs = [f"{_ms(a)} ({_ms(b)})" for a, b in zip(e["segment_rms"], e["segment_tail"])]
        fg = ", ".join(f"{j}: {v['mean']:+.2f}±{v['sd']:.2f}" if v.get('mean') is not None else f"{j}: —" for j, v in e["forgetting_rel"].items())
        L.append(f"| {label} | " + " | ".join(segs) + f" | {fg} |")
    if summary.get("paired"):
        L += ["", f"Against {base}, per-seed percent reduction (positive = the row lower), mean ± sd (seeds improved / "
                  f"pairs); aim: revisit RMS >= {AIM_REVISIT:.0f} % on >= {100 * AIM_SEEDS:.0f} % of the seeds with the "
                  f"new tasks' RMS at most {AIM_NEW_COST:.0f} % worse:", "",
              "| row | pairs | revisit RMS | seeds >= 20 % | revisit recall | revisit tail | new-task RMS | new-task tail | ACC | total cost | aim |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for label, p in summary["paired"].items():
            L.append(f"| {label} | {p['n_pairs']} | {_pct(p['revisit_rms'])} | {p['revisit_seeds_20']} | {_pct(p['revisit_recall'])} | "
                     f"{_pct(p['revisit_tail'])} | {_pct(p['new_rms'])} | {_pct(p['new_tail'])} | {_pct(p['acc'])} | "
                     f"{_pct(p['total_cost'])} | {aim_cell(label, p)} |")
        why = {label: aim_reason(p) for label, p in summary["paired"].items() if not is_context_label(label)}
        why = {k: v for k, v in why.items() if v}
        if why:
            L += ["", "Why the aim is missed (from the paired means above):", ""]
            L += [f"- {label}: {text}." for label, text in why.items()]
    det = {k: e["detection"] for k, e in per.items() if "detection" in e}
    if det:
        L += ["", "Switch detection (delay in steps of 10 ms over the switches found; a false alarm is a detection "
                  f"that is not the first within {DEFAULT_TOLERANCE} steps after a switch):", "",
              "| row | detector | runs | switches | missed | false alarms | delay mean ± sd | max delay |", "|---|---|---|---|---|---|---|---|"]
        for k, d in det.items():
            L.append(f"| {k} | {d['mode']} | {d['runs']} | {d['switches']} | {d['missed']} | {d['false_alarms']} | "
                     f"{_ms(d['delay'], '.1f')} | {d['max_delay'] if d['max_delay'] is not None else '—'} |")
    if summary.get("vs_given"):
        L += ["", "Detected against given switches (the same row), per-seed percent reduction (positive = lower with detection):", "",
              "| row | pairs | revisit RMS | new-task RMS | ACC | total cost |", "|---|---|---|---|---|---|"]
        for label, p in summary["vs_given"].items():
            L.append(f"| {label} | {p['n_pairs']} | {_pct(p['revisit_rms'])} | {_pct(p['new_rms'])} | {_pct(p['acc'])} | {_pct(p['total_cost'])} |")
    head = f"## Suite {suite}\n\n" if suite else ""
    return head + "\n".join(L) + "\n"
