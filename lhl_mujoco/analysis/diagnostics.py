"""The issue-17 diagnostic over seeds: is the critic's greedy gain right-signed, is the learned
feed-forward the holding torque, does the actor settle?  Reads each record's
``meta["diagnostics"]`` (:mod:`lhl_mujoco.runs.diagnostics`); the figure is
:func:`lhl_mujoco.analysis.figures.plot_greedy_gain`.
"""
from __future__ import annotations

import numpy as np

__all__ = ["CLIMB_TOLERANCE", "FF_TOLERANCE", "NET_CLIPPED_NOTE", "feedforward_within", "operating_point_summary", "summarize_operating_points",
           "operating_points_markdown"]

#: A learned feed-forward within this fraction of the holding torque counts as right (issue 17's aim).
FF_TOLERANCE = 0.10
#: The table's note on its two clip columns.
NET_CLIPPED_NOTE = ("Net clipped: per motor, the actor's steps clipped upward less those clipped downward, as a fraction of "
                    "the quarter's steps, the largest over the motors (runs/diagnostics.py, `clipped_net`). A ramp, or an actor "
                    "held off its target (by a consolidation anchor, say), clips one way: the net equals the clipped fraction. "
                    "An actor at a noisy fixed point, or tracking a target that sweeps past the clip both ways within the "
                    "quarter, clips both ways: the net is near zero. A quarter shorter than the reference's period can see "
                    "one side of the sweep only, and then a tracking actor clips one way too; the next column nets the "
                    "window's last three quarters, a span longer than one period of the suites' reference (the first "
                    "quarter, the start-up, left out). A net near the raw fraction over that span is a ramp or an actor "
                    "held off its target.")
#: A climb of the frozen error inside the learning window above this fraction of the window's lowest error counts.
CLIMB_TOLERANCE = 0.10


def _ops(r):
    d = r.meta.get("diagnostics") if isinstance(r.meta, dict) else None
    return (d or {}).get("operating_points") or []


def operating_point_summary(groups: dict) -> dict:
    """Per controller and task: the diagnostic's operating-point entries over seeds.

    Parameters
    ----------
    groups : dict
        ``{label: [Record]}``; records without diagnostics (context rows, runs without
        ``RunSpec(diagnose_every=...)``) are left out, and so are diverged runs.

    Returns
    -------
    dict
        ``{label: [per task: {"task", "q", "n", "feedforward" (mean), "feedforward_sd", "holding_torque",
        "n_feedforward_within" (seeds within FF_TOLERANCE on every joint that carries gravity there; None
        when none does), "feedforward_judged" (per joint: judged, i.e. its holding torque is not 0),
        "gain_critic" / "gain_true"
        (mean of the diagonal of du*/de_q, per joint), "n_gain_sign_right" (seeds whose critic gain
        diagonal has the true gain's sign on every joint), "clipped_fraction" (mean), "clipped_net_fraction"
        (mean; :func:`lhl_mujoco.runs.diagnostics.clipped_net`, None for records without it),
        "clipped_net_fraction_window" (the same over the window's last three quarters), "climb" (mean of
        the frozen error's climb inside the learning window, :func:`lhl_mujoco.runs.diagnostics.window_climb`;
        None without probes), "n_climb" (seeds that state one), "n_climbing" (seeds whose climb is
        above CLIMB_TOLERANCE of the window's lowest error)}]}``.
    """
    out = {}
    for lab, recs in groups.items():
        rows = summarize_operating_points([_ops(r) for r in recs if r.diverged_at is None and _ops(r)])
        if rows:
            out[lab] = rows
    return out


def summarize_operating_points(per: list) -> list:
    """:func:`operating_point_summary`'s rows for one controller, from each run's ``operating_points``.

    Parameters
    ----------
    per : list of list of dict
        One entry per run (seed): its ``operating_points`` (metrics.json's, or a sweep unit's).

    Returns
    -------
    list of dict
        Per task, as in :func:`operating_point_summary`; empty when no run has any.
    """
    per = [p for p in per if p]
    rows = []
    if per:
        for i in range(min(len(p) for p in per)):
            ops = [p[i] for p in per]
            ff = np.array([o["feedforward"] for o in ops if o.get("feedforward") is not None], float)
            g = np.array(ops[0]["holding_torque"], float)
            kc = np.array([np.diag(np.asarray(o["greedy_gain_critic"], float)) for o in ops if o.get("greedy_gain_critic") is not None])
            kt = np.array([np.diag(np.asarray(o["greedy_gain_true"], float)) for o in ops if o.get("greedy_gain_true") is not None])
            cf = [o["clipped_fraction"] for o in ops if o.get("clipped_fraction") is not None]
            cn = [o["clipped_net_fraction"] for o in ops if o.get("clipped_net_fraction") is not None]
            cw = [o["clipped_net_fraction_window"] for o in ops if o.get("clipped_net_fraction_window") is not None]
            cl = [o["climb"] for o in ops if o.get("climb")]
            within, judged = feedforward_within(ff.reshape(-1, g.size), g)
            right = np.all(np.sign(kc) == np.sign(kt), axis=1) if kc.size and kt.shape == kc.shape else np.zeros(0, bool)
            rows.append({"task": int(ops[0]["task"]), "q": list(np.asarray(ops[0]["q"], float)), "n": len(ops),
                         "feedforward": ff.mean(0).tolist() if ff.size else None,
                         "feedforward_sd": (ff.std(0, ddof=1) if len(ff) > 1 else np.zeros(g.shape)).tolist() if ff.size else None,
                         "holding_torque": g.tolist(), "n_feedforward_within": int(within.sum()) if judged.any() else None,
                         "feedforward_judged": judged.tolist(),
                         "gain_critic": kc.mean(0).tolist() if kc.size else None,
                         "gain_true": kt.mean(0).tolist() if kt.size else None,
                         "n_gain_sign_right": int(right.sum()),
                         "clipped_fraction": float(np.mean(cf)) if cf else None,
                         "clipped_net_fraction": float(np.mean(cn)) if cn else None,
                         "clipped_net_fraction_window": float(np.mean(cw)) if cw else None,
                         "climb": float(np.mean([c["climb"] for c in cl])) if cl else None, "n_climb": len(cl),
                         "n_climbing": int(sum(c["climb"] > CLIMB_TOLERANCE * c["lowest"] for c in cl))})
    return rows


def _vec(v, spec=".1f"):
    return "n/a" if v is None else " / ".join(f"{x:{spec}}" for x in v)


def feedforward_within(ff, holding):
    """Which learned feed-forwards are right: within FF_TOLERANCE of the holding torque on every joint
    that carries gravity at the point.  A joint whose holding torque is 0 there (a vertical axis) has
    no relative tolerance to meet and is not judged.

    Parameters
    ----------
    ff : array_like, shape (S, m)
        The feed-forward of S runs (N m).
    holding : array_like, shape (m,)
        The holding torque (N m).

    Returns
    -------
    within : numpy.ndarray of bool, shape (S,)
        Per run; all False when no joint is judged.
    judged : numpy.ndarray of bool, shape (m,)
        Per joint.
    """
    ff, g = np.atleast_2d(np.asarray(ff, float)), np.asarray(holding, float)
    judged = np.abs(g) > 1e-9 * max(1.0, float(np.abs(g).max(initial=0.0)))
    if not ff.size or not judged.any():
        return np.zeros(len(ff) if ff.size else 0, bool), judged
    return np.all((np.abs(ff - g) <= FF_TOLERANCE * np.abs(g))[:, judged], axis=1), judged


def _within(t: dict) -> str:
    """The table's "seeds within 10 %" cell: n/N, with the joints left out (holding torque 0) named."""
    if t.get("n_feedforward_within") is None:
        return "n/a (no gravity)"
    free = [str(j + 1) for j, ok in enumerate(t.get("feedforward_judged") or []) if not ok]
    return f"{t['n_feedforward_within']}/{t['n']}" + (f" (joint {', '.join(free)}: no gravity, not judged)" if free else "")


def operating_points_markdown(summary: dict) -> str:
    """The report's table of :func:`operating_point_summary`.

    Parameters
    ----------
    summary : dict
        From :func:`operating_point_summary`.

    Returns
    -------
    str
        A markdown table, one row per controller and task.
    """
    L = ["| controller | task | q (rad) | n | critic du\\*/de_q (diag, N m/rad) | true du\\*/de_q | seeds with the true sign | "
         "feed-forward (N m) | holding torque | seeds within 10 % | clipped (last quarter) | net clipped (one-sided) | "
         "net clipped, last 3/4 of the window | climb in the window (seeds > 10 %) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for lab, rows in summary.items():
        for t in rows:
            ff = "n/a" if t["feedforward"] is None else " / ".join(f"{m:.1f} ± {s:.1f}" for m, s in zip(t["feedforward"], t["feedforward_sd"]))
            cf = "n/a" if t["clipped_fraction"] is None else f"{100 * t['clipped_fraction']:.0f} %"
            cn = "n/a" if t.get("clipped_net_fraction") is None else f"{100 * t['clipped_net_fraction']:.0f} %"
            cw = "n/a" if t.get("clipped_net_fraction_window") is None else f"{100 * t['clipped_net_fraction_window']:.0f} %"
            cl = "n/a" if t.get("climb") is None else f"{t['climb']:.3f} ({t['n_climbing']}/{t['n_climb']})"
            L.append(f"| {lab} | {t['task'] + 1} | ({_vec(t['q'], '.2f').replace(' / ', ', ')}) | {t['n']} | {_vec(t['gain_critic'], '+.0f')} | "
                     f"{_vec(t['gain_true'], '+.0f')} | {t['n_gain_sign_right']}/{t['n']} | {ff} | {_vec(t['holding_torque'])} | "
                     f"{_within(t)} | {cf} | {cn} | {cw} | {cl} |")
    L += ["", NET_CLIPPED_NOTE]
    return "\n".join(L)
