"""Metrics on rollout records: per-task tracking quality, convergence speed, seed statistics
and the paper's three headline claims.

Conventions
-----------
* Step window.  A task segment [start, stop) (``Record.task_bounds``) is scored on the errors
  ``e(k) = x(k) - x_d(k)`` and costs ``cost(k)`` for k in [start, stop): the same k that
  ``cost(k) = e(k)'Qe(k) + u(k)'Ru(k)`` uses, so ``cost`` and ``rms_error`` see the same
  samples.  The final state x(K) is not scored (it has no control and no cost).
* Error components.  The state is ``x = [q; q_dot]``; ``rms_error`` uses all n components,
  ``rms_position_error`` the first n/2 (joint angles, rad), ``rms_velocity_error`` the rest.
  RMS means sqrt(mean over steps of ||e(k)||^2) (a norm over components, a mean over steps).
* Divergence.  A record with ``diverged_at = d`` is scored on steps k < d only.  A segment is
  flagged ``diverged`` if d < stop (or, for the last segment, whenever the run diverged);
  its metrics cover its steps before d (None when it has none).
* Sign of reductions.  ``percent_reduction(method, baseline) = 100 (baseline - method) /
  baseline``: positive means the method is lower (better) than the baseline.
* Output.  Every function except ``utility``, ``moving_rms`` and ``moving_median`` returns
  plain JSON types (float, int, bool, list, dict, None); NaN and inf become None.
"""
from __future__ import annotations

import math
import statistics
import warnings
from typing import Iterable, Mapping, Sequence

import numpy as np

from lhl_mujoco.core.problem import stage_cost
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.record import Record, jsonable

__all__ = [
    "utility",
    "window_metrics",
    "task_metrics",
    "total_metrics",
    "record_metrics",
    "moving_rms",
    "moving_median",
    "trace_floor",
    "steps_to_level",
    "steps_to_fraction_of_floor",
    "convergence",
    "summarize",
    "percent_reduction",
    "paired_summary",
    "seed_summary",
    "claims_table",
    "claims_markdown",
    "PAPER_CLAIMS",
    "jsonable",
]

#: The paper's headline numbers (percent reductions of LHL-OAT against OAT without LHL).
PAPER_CLAIMS = {
    "task3_rms_reduction": 44.0,
    "task3_cost_reduction": 31.0,
    "total_cost_reduction": 68.0,
}

DEFAULT_FINAL_WINDOW = 1000


# ---------------------------------------------------------------------------- utility
utility = stage_cost  # eq (7), defined once in core/problem.py


# ---------------------------------------------------------------------------- tracking metrics
def _rms_rows(a: np.ndarray):
    """sqrt(mean_k ||a_k||^2) over rows, or None for no rows."""
    if a.shape[0] == 0 or a.shape[-1] == 0:
        return None
    return float(np.sqrt(np.mean(np.sum(a * a, axis=-1))))


def _diverged_for(record: Record, stop: int, last: bool) -> bool:
    d = record.diverged_at
    if d is None:
        return False
    return True if last else d < stop


def window_metrics(record: Record, start: int, stop: int, final_window: int = DEFAULT_FINAL_WINDOW, last: bool | None = None) -> dict:
    """Metrics of steps [start, stop) of ``record`` (clipped to the steps before divergence).

    Parameters
    ----------
    record : Record
        A rollout; steps from ``diverged_at`` on are not scored.
    start, stop : int
        The window [start, stop) of steps, 0 <= start <= stop <= K.
    final_window : int
        Steps at the end of each scored window that the ``final_*`` keys score (all of them if
        fewer; default 1000 = 10 s at 10 ms): the tail, where the learning has settled.
    last : bool, optional
        Whether the window ends the run: it decides the divergence flag when ``diverged_at`` equals
        ``stop``; default ``stop == K``.

    Returns
    -------
    dict
        The :func:`task_metrics` keys (without task and segment), JSON-able.
    """
    K = record.n_steps
    start, stop = int(start), int(stop)
    if not (0 <= start <= stop <= K):
        raise ConfigError(f"window [{start}, {stop}) outside the record's steps [0, {K})")
    if last is None:
        last = stop == K
    valid_stop = max(start, min(stop, record.valid_steps))
    e = record.e[start:valid_stop]
    nq = record.n_state // 2
    n = valid_stop - start
    fw = min(int(final_window), n)
    with np.errstate(all="ignore"):
        tail = e[n - fw :] if fw > 0 else e[:0]
        out = {
            "start": start,
            "stop": stop,
            "n_steps": n,
            "rms_error": _rms_rows(e),
            "rms_position_error": _rms_rows(e[:, :nq]),
            "rms_velocity_error": _rms_rows(e[:, nq:]),
            "max_abs_error": float(np.max(np.abs(e))) if e.size else None,
            "cost": float(np.sum(record.cost[start:valid_stop])) if n else None,
            "mean_cost": float(np.mean(record.cost[start:valid_stop])) if n else None,
            "final_rms_error": _rms_rows(tail),
            "final_rms_position_error": _rms_rows(tail[:, :nq]),
            "final_window": fw,
            "diverged": _diverged_for(record, stop, last),
            "diverged_at": record.diverged_at if _diverged_for(record, stop, last) else None,
        }
    return jsonable(out)


def task_metrics(record: Record, final_window: int = DEFAULT_FINAL_WINDOW) -> list[dict]:
    """One dict per contiguous task segment (``record.task_bounds``), in order.

    Keys: task, segment, start, stop, n_steps (steps scored), rms_error, rms_position_error,
    rms_velocity_error, max_abs_error, cost (sum over the scored steps), mean_cost,
    final_rms_error / final_rms_position_error (over the last ``final_window`` scored steps,
    all of them if fewer), final_window, diverged, diverged_at.

    Parameters
    ----------
    record : Record
        A rollout; steps from ``diverged_at`` on are not scored.
    final_window : int
        Steps at the end of each scored window that the ``final_*`` keys score (all of them if
        fewer; default 1000 = 10 s at 10 ms): the tail, where the learning has settled.

    Returns
    -------
    list of dict
    """
    bounds = record.task_bounds
    out = []
    for i, (s, t) in enumerate(bounds):
        m = window_metrics(record, s, t, final_window, last=(i == len(bounds) - 1))
        out.append({"task": int(record.task[s]), "segment": i, **m})
    return out


def total_metrics(record: Record, final_window: int = DEFAULT_FINAL_WINDOW) -> dict:
    """The ``task_metrics`` keys over the whole run (cost = total cost), plus n_tasks.

    Parameters
    ----------
    record : Record
        A rollout; steps from ``diverged_at`` on are not scored.
    final_window : int
        Steps at the end of each scored window that the ``final_*`` keys score (all of them if
        fewer; default 1000 = 10 s at 10 ms): the tail, where the learning has settled.

    Returns
    -------
    dict
    """
    m = window_metrics(record, 0, record.n_steps, final_window, last=True)
    m["n_tasks"] = len(record.task_bounds)
    return m


def record_metrics(record: Record, final_window: int = DEFAULT_FINAL_WINDOW) -> dict:
    """{label, seed, diverged_at, tasks: task_metrics, total: total_metrics}.

    Parameters
    ----------
    record : Record
        A rollout; steps from ``diverged_at`` on are not scored.
    final_window : int
        Steps at the end of each scored window that the ``final_*`` keys score (all of them if
        fewer; default 1000 = 10 s at 10 ms): the tail, where the learning has settled.

    Returns
    -------
    dict
        JSON-able.
    """
    return jsonable(
        {
            "label": record.label,
            "seed": int(record.seed),
            "diverged_at": record.diverged_at,
            "tasks": task_metrics(record, final_window),
            "total": total_metrics(record, final_window),
        }
    )


# ---------------------------------------------------------------------------- convergence speed
def _windows(a: np.ndarray, window: int):
    """Trailing windows of a (len N) with partial windows at the start, in row blocks."""
    window = int(window)
    if window < 1:
        raise ConfigError(f"window must be >= 1, got {window}")
    padded = np.concatenate([np.full(window - 1, np.nan), a])
    view = np.lib.stride_tricks.sliding_window_view(padded, window)
    block = max(1, 2_000_000 // window)
    for i in range(0, view.shape[0], block):
        yield i, view[i : i + block]


def _smooth(trace, window: int, how: str) -> np.ndarray:
    a = np.abs(np.asarray(trace, dtype=float).ravel())
    out = np.full(a.shape, np.nan)
    if a.size == 0:
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for i, w in _windows(a, window):
            w = np.where(np.isfinite(w), w, np.nan)
            if how == "rms":
                out[i : i + len(w)] = np.sqrt(np.nanmean(w * w, axis=1))
            elif how == "median":
                out[i : i + len(w)] = np.nanmedian(w, axis=1)
            else:
                raise ConfigError(f"smoothing must be 'rms' or 'median', got {how!r}")
    return out


def moving_rms(trace, window: int = 100) -> np.ndarray:
    """Causal moving RMS: s(k) = sqrt(mean of trace(j)^2, j in [k-window+1, k]).

    Partial windows at the start; non-finite entries are ignored (NaN if a window has none).
    Computed window by window (no running sums), so a trace spanning many decades keeps
    its small values exact.

    Parameters
    ----------
    trace : array_like
        A per-step trace (an error norm, a TD error); non-finite entries are ignored.
    window : int
        Length of the trailing window, steps (default 100 = 1 s).

    Returns
    -------
    numpy.ndarray
        The same length as ``trace``.
    """
    return _smooth(trace, window, "rms")


def moving_median(trace, window: int = 100) -> np.ndarray:
    """Causal running median of |trace| over trailing windows (same conventions as moving_rms).

    Parameters
    ----------
    trace : array_like
        A per-step trace (an error norm, a TD error); non-finite entries are ignored.
    window : int
        Length of the trailing window, steps (default 100 = 1 s).

    Returns
    -------
    numpy.ndarray
        The same length as ``trace``.
    """
    return _smooth(trace, window, "median")


def _smoothed(trace, window, smoothing):
    return _smooth(trace, window, smoothing)


def trace_floor(trace, window: int = 100, floor_window: int | None = None, smoothing: str = "rms"):
    """The final floor of a trace: median of its moving RMS over the last ``floor_window``
    steps (default: the last fifth, at least ``window`` steps).  None if not finite.

    Parameters
    ----------
    trace : array_like
        A per-step trace (an error norm, a TD error); non-finite entries are ignored.
    window : int
        Length of the trailing window, steps (default 100 = 1 s).
    floor_window : int, optional
        Steps at the end over which the floor is taken (default the last fifth, at least ``window``).
    smoothing : {'rms', 'median'}
        Moving RMS (default) or running median of |trace|.

    Returns
    -------
    float or None
    """
    s = _smoothed(trace, window, smoothing)
    if s.size == 0:
        return None
    fw = max(int(window), s.size // 5) if floor_window is None else int(floor_window)
    fw = min(max(fw, 1), s.size)
    tail = s[-fw:]
    tail = tail[np.isfinite(tail)]
    return jsonable(float(np.median(tail))) if tail.size else None


def steps_to_level(trace, level: float, window: int = 100, smoothing: str = "rms"):
    """First step k after which the smoothed |trace| stays below ``level``: s(j) < level for
    every j >= k up to the end of the trace.  ``smoothing``: 'rms' (moving RMS) or 'median'
    (running median) over a trailing ``window``.  A NaN smoothed value counts as not below.
    Returns an int (0 if always below) or None if the trace does not end below ``level``.

    To time convergence after a task switch, pass the slice of the trace from the switch.

    Parameters
    ----------
    trace : array_like
        A per-step trace (an error norm, a TD error); non-finite entries are ignored.
    level : float
        The level, in the trace's units.
    window : int
        Length of the trailing window, steps (default 100 = 1 s).
    smoothing : {'rms', 'median'}
        Moving RMS (default) or running median of |trace|.

    Returns
    -------
    int or None
    """
    s = _smoothed(trace, window, smoothing)
    if s.size == 0:
        return None
    below = s < float(level)  # NaN -> False
    if not below[-1]:
        return None
    above = np.flatnonzero(~below)
    return 0 if above.size == 0 else int(above[-1] + 1)


def steps_to_fraction_of_floor(
    trace,
    factor: float = 1.5,
    window: int = 100,
    floor_window: int | None = None,
    smoothing: str = "rms",
    stay: bool = False,
):
    """First step at which the moving RMS of the trace reaches ``factor`` x its final floor
    (``trace_floor``): the first k with s(k) <= factor * floor.  With ``stay=True``, the
    first k after which it stays at or below that level instead.  None if never (or no
    finite floor).

    Parameters
    ----------
    trace : array_like
        A per-step trace (an error norm, a TD error); non-finite entries are ignored.
    factor : float
        The multiple of the floor that counts as reached (default 1.5).
    window : int
        Length of the trailing window, steps (default 100 = 1 s).
    floor_window : int, optional
        Steps at the end over which the floor is taken (default the last fifth, at least ``window``).
    smoothing : {'rms', 'median'}
        Moving RMS (default) or running median of |trace|.
    stay : bool
        Require the trace to stay at or below the level from that step on (default False: first reach).

    Returns
    -------
    int or None
    """
    floor = trace_floor(trace, window, floor_window, smoothing)
    if floor is None:
        return None
    thr = float(factor) * floor
    s = _smoothed(trace, window, smoothing)
    ok = s <= thr
    if stay:
        if not ok[-1]:
            return None
        bad = np.flatnonzero(~ok)
        return 0 if bad.size == 0 else int(bad[-1] + 1)
    hit = np.flatnonzero(ok)
    return int(hit[0]) if hit.size else None


def convergence(trace, level: float | None = None, factor: float = 1.5, window: int = 100, floor_window: int | None = None, smoothing: str = "rms") -> dict:
    """{floor, threshold, steps_to_floor, level, steps_to_level} for one trace.

    Parameters
    ----------
    trace : array_like
        A per-step trace (an error norm, a TD error); non-finite entries are ignored.
    level : float, optional
        An absolute level to time as well (:func:`steps_to_level`); None: not timed.
    factor : float
        The multiple of the floor for ``steps_to_floor`` (default 1.5).
    window : int
        Length of the trailing window, steps (default 100 = 1 s).
    floor_window : int, optional
        Steps at the end over which the floor is taken (default the last fifth, at least ``window``).
    smoothing : {'rms', 'median'}
        Moving RMS (default) or running median of |trace|.

    Returns
    -------
    dict
        JSON-able; also ``factor`` and ``window``.
    """
    floor = trace_floor(trace, window, floor_window, smoothing)
    return jsonable(
        {
            "floor": floor,
            "factor": float(factor),
            "threshold": None if floor is None else float(factor) * floor,
            "steps_to_floor": steps_to_fraction_of_floor(trace, factor, window, floor_window, smoothing),
            "level": level,
            "steps_to_level": None if level is None else steps_to_level(trace, level, window, smoothing),
            "window": int(window),
        }
    )


# ---------------------------------------------------------------------------- seed statistics
def _finite(v) -> float | None:
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def summarize(values: Iterable) -> dict:
    """{mean, sd, n, values, n_missing} over the finite entries of ``values``.

    sd uses ddof=1 when n > 1, 0 when n == 1; mean and sd are None when n == 0.
    ``values`` echoes the input with non-finite entries as None.

    Parameters
    ----------
    values : iterable of float or None
        One value per seed; None and non-finite entries count as missing.

    Returns
    -------
    dict
    """
    vals = [_finite(v) for v in values]
    ok = [v for v in vals if v is not None]
    n = len(ok)
    return {
        "mean": float(statistics.fmean(ok)) if n else None,
        "sd": (float(statistics.stdev(ok)) if n > 1 else 0.0) if n else None,
        "n": n,
        "values": vals,
        "n_missing": len(vals) - n,
    }


def _reduction(m, b):
    m, b = _finite(m), _finite(b)
    if m is None or b is None or b == 0:
        return None
    return jsonable(100.0 * (b - m) / b)


def percent_reduction(method, baseline):
    """100 (baseline - method) / baseline; positive = method lower than baseline.

    Scalars give a float (None if either is missing/non-finite or baseline == 0);
    equal-length sequences give a list, element by element (per seed).

    Parameters
    ----------
    method, baseline : float or sequence of float
        The method's and the baseline's values (lower is better), scalars or one per seed.

    Returns
    -------
    float, list of float or None
    """
    if np.ndim(method) == 0 and np.ndim(baseline) == 0:
        return _reduction(method, baseline)
    m, b = list(np.ravel(np.asarray(method, dtype=object))), list(np.ravel(np.asarray(baseline, dtype=object)))
    if len(m) != len(b):
        raise ConfigError(f"method and baseline need the same number of values, got {len(m)} and {len(b)}")
    return [_reduction(x, y) for x, y in zip(m, b)]


def paired_summary(method_values: Sequence, baseline_values: Sequence) -> dict:
    """Per-seed (paired) percent reductions of ``method_values`` against ``baseline_values``.

    Returns summarize(per-seed reductions) -- mean, sd, n, values, n_missing -- plus
    n_improved (seeds with reduction > 0), reduction_of_means (the reduction of the mean
    method value against the mean baseline value, over the complete pairs), and the
    summaries ``method`` and ``baseline`` of the values of the complete pairs.

    Parameters
    ----------
    method_values, baseline_values : sequence of float or None
        One value per seed, in the same seed order; a pair with a missing side is left out.

    Returns
    -------
    dict
    """
    m = [_finite(v) for v in method_values]
    b = [_finite(v) for v in baseline_values]
    if len(m) != len(b):
        raise ConfigError(f"method and baseline need the same number of values, got {len(m)} and {len(b)}")
    red = percent_reduction(m, b) if m else []
    pairs = [(x, y) for x, y, r in zip(m, b, red) if r is not None]
    out = summarize(red)
    out["n_improved"] = int(sum(1 for r in red if r is not None and r > 0))
    pm = summarize([x for x, _ in pairs])
    pb = summarize([y for _, y in pairs])
    out["reduction_of_means"] = _reduction(pm["mean"], pb["mean"]) if pairs else None
    out["method"] = pm
    out["baseline"] = pb
    return out


def _as_groups(records) -> dict[str, list[Record]]:
    if isinstance(records, Mapping):
        return {str(k): list(v) for k, v in records.items()}
    groups: dict[str, list[Record]] = {}
    for r in records:
        groups.setdefault(r.label, []).append(r)
    return groups


_SEED_KEYS = ("rms_error", "rms_position_error", "cost", "final_rms_error", "max_abs_error")


def seed_summary(records, final_window: int = DEFAULT_FINAL_WINDOW, include_diverged: bool = False) -> dict:
    """Statistics across seeds, per controller and task segment.

    ``records``: {controller: [Record, ...]} or a list of records (grouped by label).
    Returns {controller: {seeds, n_records, tasks: [{task, segment, n_diverged,
    <key>: summarize(...) for key in rms_error, rms_position_error, cost, final_rms_error,
    max_abs_error}], total: {...same...}}}.  Segments are matched by position.  Diverged
    segments are left out of the statistics (counted in n_diverged) unless
    ``include_diverged``.

    Parameters
    ----------
    records : dict of str to list of Record, or list of Record
        The records, by controller or as a list grouped by label.
    final_window : int
        Steps at the end of each scored window that the ``final_*`` keys score (all of them if
        fewer; default 1000 = 10 s at 10 ms): the tail, where the learning has settled.
    include_diverged : bool
        Score diverged segments too (default False: they are counted in ``n_diverged`` only).

    Returns
    -------
    dict
        JSON-able.
    """
    out = {}
    for name, recs in _as_groups(records).items():
        per = [task_metrics(r, final_window) for r in recs]
        tot = [total_metrics(r, final_window) for r in recs]
        n_seg = max((len(p) for p in per), default=0)
        tasks = []
        for i in range(n_seg):
            segs = [p[i] if i < len(p) else None for p in per]
            keep = [s if s is not None and (include_diverged or not s["diverged"]) else None for s in segs]
            entry = {
                "task": next((s["task"] for s in segs if s is not None), i),
                "segment": i,
                "n_diverged": int(sum(1 for s in segs if s is not None and s["diverged"])),
            }
            for key in _SEED_KEYS:
                entry[key] = summarize([None if s is None else s[key] for s in keep])
            tasks.append(entry)
        keep_t = [t if include_diverged or not t["diverged"] else None for t in tot]
        total = {"n_diverged": int(sum(1 for t in tot if t["diverged"]))}
        for key in _SEED_KEYS:
            total[key] = summarize([None if t is None else t[key] for t in keep_t])
        out[name] = {"seeds": [int(r.seed) for r in recs], "n_records": len(recs), "tasks": tasks, "total": total}
    return jsonable(out)


# ---------------------------------------------------------------------------- the paper's claims
def _by_seed(recs: Sequence[Record], name: str) -> dict[int, Record]:
    out: dict[int, Record] = {}
    for r in recs:
        s = int(r.seed)
        if s in out:
            raise ConfigError(f"controller {name!r} has two records for seed {s}")
        out[s] = r
    return out


def _segment(metrics: list[dict], task_index: int):
    for m in metrics:
        if m["task"] == task_index:
            return m
    return None


def claims_table(
    records_by_controller: Mapping[str, Sequence[Record]],
    method: str = "lhl",
    baseline: str = "no-lhl",
    task_index: int = 2,
    rms_key: str = "rms_error",
    exclude_diverged: bool = True,
    final_window: int = DEFAULT_FINAL_WINDOW,
) -> dict:
    """The paper's three claims, measured as paired (same-seed) percent reductions.

    Claims (keys of ``claims``): ``task3_rms_reduction`` (``rms_key`` of the first segment
    with task index ``task_index``; paper 44 %), ``task3_cost_reduction`` (its summed cost;
    paper 31 %) and ``total_cost_reduction`` (the whole run's cost; paper 68 %).  "task3"
    means task index ``task_index`` (0-based; default 2 = the paper's third task).

    Each claim holds paired_summary's keys (mean, sd, n, values, n_improved,
    reduction_of_means, method, baseline), plus paper_percent, description, metric,
    diverged_seeds {method: [...], baseline: [...]} (seeds whose scope diverged; their pairs
    are excluded when ``exclude_diverged``) and the per-seed method_values/baseline_values.
    Records are paired by seed; seeds present for one controller only are listed under
    ``unpaired_seeds`` and not used.

    Parameters
    ----------
    records_by_controller : mapping of str to sequence of Record
        The records of each controller (one per seed).
    method, baseline : str
        The controllers compared (default 'lhl' against 'no-lhl').
    task_index : int
        The task of the task-3 claims (0-based; default 2).
    rms_key : str
        The :func:`task_metrics` key of the RMS claim (default 'rms_error'; 'final_rms_error' scores
        the noise-free tail).
    exclude_diverged : bool
        Leave out the pairs in which either side diverged (default True).
    final_window : int
        Steps at the end of each scored window that the ``final_*`` keys score (all of them if
        fewer; default 1000 = 10 s at 10 ms): the tail, where the learning has settled.

    Returns
    -------
    dict
        JSON-able.
    """
    for name in (method, baseline):
        if name not in records_by_controller:
            raise ConfigError(f"no records for controller {name!r}; have {sorted(records_by_controller)}")
    mr = _by_seed(records_by_controller[method], method)
    br = _by_seed(records_by_controller[baseline], baseline)
    seeds = sorted(set(mr) & set(br))
    specs = [
        ("task3_rms_reduction", "task", rms_key, f"RMS tracking error ({rms_key}) on task index {task_index}"),
        ("task3_cost_reduction", "task", "cost", f"summed cost on task index {task_index}"),
        ("total_cost_reduction", "total", "cost", "summed cost over the whole run"),
    ]
    mets = {}
    for s in seeds:
        for side, r in (("method", mr[s]), ("baseline", br[s])):
            mets[(side, s)] = {"task": _segment(task_metrics(r, final_window), task_index), "total": total_metrics(r, final_window)}
    claims = {}
    for key, scope, metric, desc in specs:
        vals = {"method": [], "baseline": []}
        div = {"method": [], "baseline": []}
        for s in seeds:
            for side in ("method", "baseline"):
                m = mets[(side, s)][scope]
                if m is None:
                    raise ConfigError(f"seed {s} of {method if side == 'method' else baseline!r} has no segment with task index {task_index}")
                vals[side].append(m[metric])
                if m["diverged"]:
                    div[side].append(s)
        used_m, used_b = list(vals["method"]), list(vals["baseline"])
        if exclude_diverged:
            bad = set(div["method"]) | set(div["baseline"])
            used_m = [None if s in bad else v for s, v in zip(seeds, used_m)]
            used_b = [None if s in bad else v for s, v in zip(seeds, used_b)]
        entry = {
            "description": desc,
            "scope": scope,
            "metric": metric,
            "paper_percent": PAPER_CLAIMS[key],
            **paired_summary(used_m, used_b),
            "diverged_seeds": div,
            "method_values": vals["method"],
            "baseline_values": vals["baseline"],
        }
        claims[key] = entry
    return jsonable(
        {
            "method": method,
            "baseline": baseline,
            "task_index": int(task_index),
            "sign": "percent reduction = 100 (baseline - method) / baseline; positive = method lower",
            "seeds": seeds,
            "unpaired_seeds": {"method": sorted(set(mr) - set(br)), "baseline": sorted(set(br) - set(mr))},
            "exclude_diverged": bool(exclude_diverged),
            "claims": claims,
        }
    )


def _fmt(v, spec=".1f"):
    return "n/a" if v is None else format(v, spec)


#: The paper's three claims, in words.
CLAIM_NAMES = {
    "task3_rms_reduction": "task-3 RMS reduction",
    "task3_cost_reduction": "task-3 cost reduction",
    "total_cost_reduction": "total cost reduction",
}


def claims_markdown(table: dict) -> str:
    """A Markdown table of :func:`claims_table`'s result, one row per claim in words.

    Parameters
    ----------
    table : dict
        The output of :func:`claims_table`.

    Returns
    -------
    str
        The table; each measured cell carries its n (paired seeds).
    """
    lines = [
        f"| claim (`{table['method']}` vs `{table['baseline']}`) | paper | measured, mean ± sd over paired seeds | reduction of the means | seeds improved | diverged (method / baseline) |",
        "|---|---|---|---|---|---|",
    ]
    for key, c in table["claims"].items():
        lines.append(
            f"| {CLAIM_NAMES.get(key, key)} | {_fmt(c['paper_percent'], '.0f')} % | "
            + (f"{_fmt(c['mean'])} ± {_fmt(c['sd'])} % (n = {c['n']})" if c["mean"] is not None else "n/a (no pair where both ran to the end)")
            + " | "
            + ("n/a" if c["reduction_of_means"] is None else f"{_fmt(c['reduction_of_means'])} %") + f" | {c['n_improved']}/{c['n']} | "
            f"{len(c['diverged_seeds']['method'])} / {len(c['diverged_seeds']['baseline'])} |"
        )
    return "\n".join(lines)
