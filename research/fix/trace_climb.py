"""Why a revisit suite's frozen task error "climbs back" inside a learning window (issue 17 item 2's climb aim).

    python research/fix/trace_climb.py [--suite revisit-three] [--rows lifelong-cl,lifelong-cl-hybrid-only]
                                       [--seeds 0-1] [--every 25] [--workers 2] [--json FILE] [KEY=VALUE ...]

Each row runs the suite with the frozen probes of runs/probes.py every ``--every`` steps (a multiple of 250, or a
divisor of it, so that the study's own grid of 250 is a subset), and at every checkpoint also the frozen
feed-forward u_hat at each distinct operating point (e = 0, q_d' = 0) against the holding torque.  Per task:

* ``stored``: runs/diagnostics.window_climb on the study's grid (checkpoints at global multiples of 250 and at
  the switches, as ``reproduce lifelong --suite`` probes) with the measure as it was before round 17 (the
  checkpoints in [start + w0, start + w1], the last one the end), and ``fixed``: window_climb as it is now (the
  end = the first checkpoint at or after the window's stop: the window's own W_a, after the iterate average);
* ``raw``: on the fine grid, the error of the raw iterates inside the window (min, max, the mean of each
  600-step period of the reference W1, i.e. [w0, w0 + 600) and [w1 - 600, w1)) and at the window's end;
* ``ff``: u_hat at the task's point at the window's end, and the per-joint range of the raw iterates' u_hat
  over the averaging span [average_start, w1), beside the holding torque;
* ``phase``: the raw error over the averaging span binned by the reference's phase ((task-local k mod 600) in
  bins of 150 steps): an iterate that follows the target along the sweep scores by the phase it was read at.

KEY=VALUE: config overrides for every row (JSON values).
"""
import argparse
import json
import math
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from lhl_mujoco.core.continual import unwrap
from lhl_mujoco.plants.linear import holding_control
from lhl_mujoco.runs.diagnostics import window_climb
from lhl_mujoco.runs.probes import Prober, frozen_copy, frozen_policy
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant
from lhl_mujoco.runs.suites import get_suite

GRID = 250  # the suite study's probe grid (runs/probes.py DEFAULT_EVERY)
PERIOD = 600  # one period of the revisit suites' reference (W1: 6 s at dt 0.01)


class FFProber(Prober):
    """A Prober that also records u_hat at each operating point at every checkpoint."""

    def __init__(self, *a, ops=(), **kw):
        super().__init__(*a, **kw)
        self.ops = np.asarray(ops, float)
        self.ff_at = []

    def checkpoint(self, k, controller):
        super().checkpoint(k, controller)
        _, ff = frozen_policy(frozen_copy(controller))
        n = self.schedule.n_state
        rows = []
        for q in self.ops:
            xd = np.concatenate([q, np.zeros(n - q.size)])
            rows.append(np.asarray(ff(xd, xd), float))
        self.ff_at.append(np.array(rows))


def old_climb(probes, bounds, window):
    """window_climb as it was before round 17: the checkpoints in [start + w0, start + w1], the last one the end."""
    out = []
    for i, (a, b) in enumerate(bounds):
        w0, w1 = window if len(window) == 2 else (0, b - a)
        sel = (probes.steps >= a + w0) & (probes.steps <= min(a + w1, b))
        e = probes.rms[sel, int(probes.same_as[i])]
        if e.size < 2 or not np.all(np.isfinite(e)):
            out.append(None)
            continue
        j = int(np.argmin(e))
        out.append({"climb": float(e[-1] - e[j]), "lowest": float(e[j]), "end": float(e[-1]),
                    "lowest_at": int(probes.steps[sel][j] - a), "end_at": int(probes.steps[sel][-1] - a)})
    return out


class _Sub:
    def __init__(self, probes, keep):
        self.steps, self.rms, self.same_as = probes.steps[keep], probes.rms[keep], probes.same_as


def one(job):
    suite_name, row, seed, every, overrides = job
    warnings.simplefilter("ignore")
    spec = RunSpec(row, row, seed=seed, suite=suite_name, steps=None, probe_every=every, overrides=tuple(overrides))
    suite = get_suite(suite_name)
    sched = spec.schedule()
    plant = make_plant(spec)
    outer = make_controller(spec, plant, sched)
    ctrl = unwrap(outer)
    ac = ctrl.config.actor
    pts = suite.points
    ends = [pts[0], next((p for p in pts[1:] if not np.allclose(p, pts[0])), pts[-1])]
    distinct = suite.distinct
    ops = [pts[distinct.index(d)] for d in sorted(set(distinct))]
    probe = FFProber(sched, make_plant(spec), every, spec.probe_window, ends, divergence_state=ctrl.config.divergence_state, ops=ops)
    rec = rollout(plant, outer, sched, np.array(spec.x0), label=row, seed=seed, divergence_state=ctrl.config.divergence_state,
                  probe=probe)
    pr = rec.probes
    ffa = np.array(probe.ff_at)  # (C, P, m)
    K = sched.bounds[-1][1]
    grid = (pr.steps % GRID == 0) | np.isin(pr.steps, list(sched.switch_steps) + [K])
    sub = _Sub(pr, grid)
    stored, fixed = old_climb(sub, sched.bounds, ac.learn_window), window_climb(sub, sched.bounds, ac.learn_window)
    fine_fixed = window_climb(pr, sched.bounds, ac.learn_window)
    model = plant.model
    w0, w1 = ac.learn_window
    s0 = ac.average_start if ac.average_start >= 0 else w1
    tasks = []
    for i, (a, b) in enumerate(sched.bounds):
        col, d = int(pr.same_as[i]), distinct[i]
        hold = holding_control(model, np.asarray(pts[i], float))
        loc = pr.steps - a
        raw = (loc >= w0) & (loc < w1)
        span = (loc >= s0) & (loc < w1)
        endi = int(np.flatnonzero((loc >= w1) & (pr.steps <= b))[0])
        e = pr.rms[:, col]
        ph = (loc % PERIOD) // 150
        # one period apart at the same phase of the reference: the iterate's drift without its sweep
        k1 = int(np.flatnonzero(raw)[-1])
        k0 = int(np.flatnonzero(loc == loc[k1] - PERIOD)[0]) if np.any(loc == loc[k1] - PERIOD) else k1
        tasks.append({
            "task": i, "stored": stored[i], "fixed": fixed[i], "fine_fixed": fine_fixed[i],
            "raw": {"min": float(e[raw].min()), "min_at": int(loc[raw][np.argmin(e[raw])]), "max": float(e[raw].max()),
                    "first_period": float(e[raw & (loc < w0 + PERIOD)].mean()), "last_period": float(e[raw & (loc >= w1 - PERIOD)].mean()),
                    "end": float(e[endi]), "after_window_constant": bool(np.ptp(e[(loc >= w1) & (pr.steps <= b)]) == 0.0)},
            "phase": [float(e[span & (ph == j)].mean()) if np.any(span & (ph == j)) else None for j in range(PERIOD // 150)],
            "ff": {"hold": hold.tolist(), "end": ffa[endi, d].tolist(), "span_min": ffa[span, d].min(axis=0).tolist(),
                   "span_max": ffa[span, d].max(axis=0).tolist(), "span_mean": ffa[span, d].mean(axis=0).tolist(),
                   "last_raw": ffa[k1, d].tolist(), "last_raw_at": int(loc[k1]),
                   "drift_last_period": (ffa[k1, d] - ffa[k0, d]).tolist(), "error_drift_last_period": float(e[k1] - e[k0])},
            "series": {"k": loc[raw | (loc == loc[endi])].tolist(), "error": e[raw | (loc == loc[endi])].tolist(),
                       "ff": ffa[raw | (loc == loc[endi]), d].tolist()},
        })
    return {"row": row, "seed": seed, "diverged_at": rec.diverged_at, "window": [w0, w1], "average_start": s0, "tasks": tasks}


def seeds_of(text):
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="revisit-three")
    ap.add_argument("--rows", default="lifelong-cl,lifelong-cl-hybrid-only")
    ap.add_argument("--seeds", default="0-1")
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default="")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    if GRID % a.every:
        sys.exit("--every must divide 250")
    ov = []
    for s in a.overrides:
        k, v = s.split("=", 1)
        try:
            ov.append((k, json.loads(v)))
        except json.JSONDecodeError:
            ov.append((k, v))
    jobs = [(a.suite, r, s, a.every, ov) for r in a.rows.split(",") for s in seeds_of(a.seeds)]
    with ProcessPoolExecutor(a.workers) as ex:
        res = list(ex.map(one, jobs))
    if a.json:
        json.dump(res, open(a.json, "w"), indent=1)
    f = lambda v: "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4f}"
    for r in res:
        print(f"## {r['row']} seed {r['seed']} (window {r['window']}, average from {r['average_start']}; diverged {r['diverged_at']})")
        for t in r["tasks"]:
            s, x, w = t["stored"], t["fixed"], t["raw"]
            print(f"task {t['task']}: stored climb {f(s and s['climb'])} (end@{s and s['end_at']} {f(s and s['end'])}, lowest@{s and s['lowest_at']} "
                  f"{f(s and s['lowest'])}) | fixed {f(x and x['climb'])} (end@{x and x['end_at']} {f(x and x['end'])}) | "
                  f"fine: raw min {f(w['min'])}@{w['min_at']} max {f(w['max'])}, periods {f(w['first_period'])} -> {f(w['last_period'])}, "
                  f"end {f(w['end'])} (constant after: {w['after_window_constant']}), fine-fixed climb {f(t['fine_fixed'] and t['fine_fixed']['climb'])}")
            p = t["ff"]
            print(f"    phase bins (0-150-300-450-600): {' '.join(f(v) for v in t['phase'])}; ff end {np.round(p['end'], 2).tolist()} "
                  f"span [{np.round(p['span_min'], 2).tolist()} .. {np.round(p['span_max'], 2).tolist()}] hold {np.round(p['hold'], 2).tolist()}; "
                  f"raw@{p['last_raw_at']} {np.round(p['last_raw'], 2).tolist()}, its drift over the last period {np.round(p['drift_last_period'], 2).tolist()} "
                  f"(error {p['error_drift_last_period']:+.4f})")


if __name__ == "__main__":
    main()
