"""Record, metrics and claims on hand-made trajectories with hand-computable answers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lhl_mujoco.analysis import metrics as M
from lhl_mujoco.runs.record import OPTIONAL_TRACES, Record, jsonable, pad_nan

STEPS = (10, 20, 30)


def const_record(levels=(1.0, 2.0, 3.0), steps=STEPS, u=(1.0, 0.0), label="r", seed=0, diverged_at=None, **traces):
    """Error e = c_i * [1, 1, 1, 1] throughout task i, u constant, Q = R = I.

    Per step of task i: ||e||^2 = 4 c_i^2, cost = 4 c_i^2 + ||u||^2."""
    K = sum(steps)
    task = np.repeat(np.arange(len(steps)), steps)
    c = np.repeat(np.asarray(levels, float), steps)
    xd = np.stack([np.sin(np.arange(K + 1) * 0.01)] * 4, axis=1)
    x = xd.copy()
    x[:K] += c[:, None]
    x[K] += 100.0  # the state after the last step is never scored
    uu = np.tile(np.asarray(u, float), (K, 1))
    cost = M.utility(x[:K] - xd[:K], uu, np.eye(4), np.eye(2))
    if diverged_at is not None:
        x[diverged_at + 1 :] = np.nan
        uu[diverged_at:] = np.nan
        cost[diverged_at:] = np.nan
    return Record(label, seed, 0.01, x, xd, uu, cost, task, diverged_at=diverged_at, meta={"controller": label}, **traces).validate()


# ---------------------------------------------------------------------------- Record
def test_task_bounds_switches_and_views():
    r = const_record()
    assert r.n_steps == 60 and r.n_state == 4 and r.n_input == 2
    assert r.switch_steps == [10, 30]
    assert r.task_bounds == [(0, 10), (10, 30), (30, 60)]
    assert r.task_ids == [0, 1, 2]
    assert r.e.shape == (61, 4)
    np.testing.assert_allclose(r.e[:10], 1.0)
    np.testing.assert_allclose(r.time[[0, -1]], [0.0, 0.6])
    assert r.valid_steps == 60


def test_npz_round_trip(tmp_path):
    K = sum(STEPS)
    r = const_record(td=np.linspace(0, 1, K), u_tilde=np.ones((K, 2)), replay_rank=np.full(K, np.nan), diverged_at=45)
    r.meta = {"controller": "lhl", "preset": "paper", "L": np.int64(10), "gain": np.float32(0.5), "nan": float("nan"), "nested": {"a": (1, 2)}}
    p = r.save_npz(tmp_path / "sub" / "run.rec")  # exact name kept, folders made
    assert p == tmp_path / "sub" / "run.rec" and p.exists()
    q = Record.load_npz(p)
    assert (q.label, q.seed, q.dt, q.diverged_at) == (r.label, r.seed, r.dt, 45)
    assert q.meta == {"controller": "lhl", "preset": "paper", "L": 10, "gain": 0.5, "nan": None, "nested": {"a": [1, 2]}}
    for name in ("x", "xd", "u", "cost", "task", "td", "u_tilde", "replay_rank"):
        np.testing.assert_array_equal(getattr(q, name), getattr(r, name))
    assert q.task.dtype.kind == "i"
    for name in set(OPTIONAL_TRACES) - {"td", "u_tilde", "replay_rank"}:
        assert getattr(q, name) is None
    assert q.has_trace("td") and not q.has_trace("replay_rank") and not q.has_trace("critic_norm")


def test_npz_round_trip_not_diverged(tmp_path):
    r = const_record()
    q = Record.load_npz(r.save_npz(tmp_path / "a.npz"))
    assert q.diverged_at is None and q.meta == {"controller": "r"}


@pytest.mark.parametrize(
    "field, value",
    [
        ("x", np.zeros((61,))),
        ("xd", np.zeros((61, 3))),
        ("u", np.zeros((61, 2))),
        ("cost", np.zeros(59)),
        ("task", np.zeros(60) + 0.5),
        ("task", np.zeros(59, dtype=int)),
        ("td", np.zeros(59)),
        ("u_tilde", np.zeros((60, 3))),
        ("feedforward", np.zeros(60)),
        ("inner_iterations", np.zeros((60, 2))),
        ("diverged_at", 61),
        ("dt", 0.0),
        ("seed", 1.5),
        ("label", 3),
        ("meta", [1]),
    ],
)
def test_validate_names_the_field(field, value):
    r = const_record()
    setattr(r, field, value)
    with pytest.raises(ValueError, match=rf"^{field} "):
        r.validate()


def test_pad_nan():
    a = pad_nan(np.ones((3, 2)), 5)
    assert a.shape == (5, 2) and np.isnan(a[3:]).all() and (a[:3] == 1).all()
    with pytest.raises(ValueError):
        pad_nan(np.ones(6), 5)


# ---------------------------------------------------------------------------- utility and task metrics
def test_utility_matrix_and_diagonal():
    e = np.array([[1.0, 2.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]])
    u = np.array([[1.0, 1.0], [2.0, 0.0]])
    Q = np.diag([1.0, 2.0, 3.0, 4.0])
    R = np.diag([0.5, 0.1])
    want = np.array([1 + 8 + 0.5 + 0.1, 3 + 4 + 2.0])
    np.testing.assert_allclose(M.utility(e, u, Q, R), want)
    np.testing.assert_allclose(M.utility(e, u, np.diag(Q), np.diag(R)), want)
    assert isinstance(M.utility(e[0], u[0], Q, R), float)


def test_constant_error_task_metrics():
    r = const_record()
    tm = M.task_metrics(r)
    assert [(t["task"], t["start"], t["stop"], t["n_steps"]) for t in tm] == [(0, 0, 10, 10), (1, 10, 30, 20), (2, 30, 60, 30)]
    for t, c, n in zip(tm, (1.0, 2.0, 3.0), STEPS):
        assert t["rms_error"] == pytest.approx(2 * c)  # sqrt(4 c^2)
        assert t["rms_position_error"] == pytest.approx(math.sqrt(2) * c)
        assert t["rms_velocity_error"] == pytest.approx(math.sqrt(2) * c)
        assert t["max_abs_error"] == pytest.approx(c)  # x(K) = +100 not scored
        assert t["cost"] == pytest.approx(n * (4 * c * c + 1))
        assert t["mean_cost"] == pytest.approx(4 * c * c + 1)
        assert t["final_rms_error"] == pytest.approx(2 * c)
        assert t["final_window"] == n  # shorter than 1000: all of it
        assert t["diverged"] is False and t["diverged_at"] is None


def test_total_metrics():
    r = const_record()
    tot = M.total_metrics(r)
    sq = (10 * 4 * 1 + 20 * 4 * 4 + 30 * 4 * 9) / 60
    assert tot["rms_error"] == pytest.approx(math.sqrt(sq))
    assert tot["cost"] == pytest.approx(10 * 5 + 20 * 17 + 30 * 37)
    assert tot["n_tasks"] == 3 and tot["n_steps"] == 60 and tot["diverged"] is False
    assert tot["final_rms_error"] == pytest.approx(math.sqrt(sq))
    rm = M.record_metrics(r)
    assert rm["tasks"] == M.task_metrics(r) and rm["total"] == tot


def test_final_rms_uses_last_window():
    r = const_record(levels=(1.0, 2.0, 3.0))
    r.x[25:30] = r.xd[25:30] + 0.5  # last 5 steps of task 1
    t1 = M.task_metrics(r, final_window=5)[1]
    assert t1["final_rms_error"] == pytest.approx(1.0) and t1["final_window"] == 5
    assert t1["final_rms_position_error"] == pytest.approx(math.sqrt(0.5))
    assert t1["rms_error"] == pytest.approx(math.sqrt((15 * 16 + 5 * 1) / 20))


def test_diverged_record_scored_before_divergence():
    r = const_record(diverged_at=15)
    tm = M.task_metrics(r)
    assert tm[0]["diverged"] is False and tm[0]["cost"] == pytest.approx(10 * 5)
    assert tm[1]["diverged"] is True and tm[1]["diverged_at"] == 15
    assert tm[1]["n_steps"] == 5
    assert tm[1]["rms_error"] == pytest.approx(4.0) and tm[1]["cost"] == pytest.approx(5 * 17)
    assert tm[2]["diverged"] is True and tm[2]["n_steps"] == 0
    assert tm[2]["rms_error"] is None and tm[2]["cost"] is None and tm[2]["final_rms_error"] is None
    tot = M.total_metrics(r)
    assert tot["diverged"] is True and tot["diverged_at"] == 15 and tot["n_steps"] == 15
    assert tot["cost"] == pytest.approx(10 * 5 + 5 * 17)
    json.dumps(M.record_metrics(r), allow_nan=False)


def test_diverged_at_end_of_run_flags_last_task_only():
    r = const_record(diverged_at=60)
    flags = [t["diverged"] for t in M.task_metrics(r)]
    assert flags == [False, False, True]
    assert M.task_metrics(r)[2]["n_steps"] == 30


def test_nan_inside_valid_steps_gives_none():
    r = const_record()
    r.x[3, 0] = np.nan
    t0 = M.task_metrics(r)[0]
    assert t0["rms_error"] is None and t0["max_abs_error"] is None
    json.dumps(t0, allow_nan=False)


# ---------------------------------------------------------------------------- convergence speed
def test_steps_to_level_exponential_window_1():
    tau, level = 200.0, 1e-3
    k = np.arange(5000)
    trace = -np.exp(-k / tau)  # sign ignored
    want = math.floor(tau * math.log(1 / level)) + 1
    assert M.steps_to_level(trace, level, window=1) == want


def test_steps_to_level_exponential_moving_rms():
    tau, level, w = 150.0, 1e-4, 40
    k = np.arange(6000)
    trace = np.exp(-k / tau)
    # s(k)^2 = e^{-2k/tau} mean_{i<w} e^{2i/tau}  for k >= w - 1
    C = math.sqrt(np.mean(np.exp(2 * np.arange(w) / tau)))
    want = math.floor(tau * math.log(C / level)) + 1
    assert want > w
    assert M.steps_to_level(trace, level, window=w) == want
    # a running median of a monotone trace is the middle of the window
    med = M.steps_to_level(trace, level, window=w, smoothing="median")
    assert abs(med - (math.floor(tau * math.log(1 / level)) + 1 + (w - 1) / 2)) <= 1


def test_steps_to_level_stays_below_and_never():
    trace = np.exp(-np.arange(3000) / 100.0)
    first = M.steps_to_level(trace, 1e-3, window=1)
    spiked = trace.copy()
    spiked[2000] = 1.0
    assert M.steps_to_level(spiked, 1e-3, window=1) == 2001
    assert M.steps_to_level(trace, 1e-30, window=1) is None
    assert M.steps_to_level(np.zeros(10), 1e-3) == 0
    assert M.steps_to_level([], 1.0) is None
    nan_tail = trace.copy()
    nan_tail[-5:] = np.nan  # a NaN-padded (stopped) trace never "stays below"
    assert M.steps_to_level(nan_tail, 1e-3, window=1) is None
    holes = trace.copy()
    holes[1500:1510] = np.nan  # NaN inside a window is skipped
    assert M.steps_to_level(holes, 1e-3, window=20) == M.steps_to_level(trace, 1e-3, window=20)
    assert first < 2000


def test_moving_rms_exact_over_decades():
    trace = np.concatenate([np.full(100, 1e6), np.full(100, 1e-9)])
    s = M.moving_rms(trace, 10)
    assert s[-1] == pytest.approx(1e-9, rel=1e-12)
    assert s[0] == pytest.approx(1e6)  # partial window at the start
    np.testing.assert_allclose(M.moving_rms([3.0, 4.0], 2), [3.0, math.sqrt(12.5)])
    with pytest.raises(ValueError):
        M.moving_rms(trace, 0)


def test_steps_to_fraction_of_floor():
    tau, f0 = 300.0, 1e-3
    k = np.arange(10000)
    trace = np.exp(-k / tau) + f0
    floor = M.trace_floor(trace, window=1)
    assert floor == pytest.approx(f0, rel=1e-6)
    want = math.ceil(tau * math.log(1 / (1.5 * floor - f0)))
    assert M.steps_to_fraction_of_floor(trace, 1.5, window=1) == want
    # the 'stay' variant differs only when the trace comes back up
    t2 = trace.copy()
    t2[5000] = 1.0
    assert M.steps_to_fraction_of_floor(t2, 1.5, window=1) == want
    assert M.steps_to_fraction_of_floor(t2, 1.5, window=1, stay=True) == 5001
    assert M.steps_to_fraction_of_floor(np.full(50, np.nan)) is None
    c = M.convergence(trace, level=2e-3, window=1)
    assert c["steps_to_floor"] == want and c["threshold"] == pytest.approx(1.5 * floor)
    assert c["steps_to_level"] == math.floor(tau * math.log(1 / 1e-3)) + 1
    json.dumps(c, allow_nan=False)


def test_faster_decay_converges_sooner():
    k = np.arange(4000)
    fast = np.exp(-k / 100.0) + 1e-4
    slow = np.exp(-k / 400.0) + 1e-4
    assert M.steps_to_fraction_of_floor(fast) < M.steps_to_fraction_of_floor(slow)
    assert M.steps_to_level(fast, 1e-3) < M.steps_to_level(slow, 1e-3)


# ---------------------------------------------------------------------------- statistics
def test_summarize():
    s = M.summarize([1.0, 2.0, 3.0, float("nan"), None])
    assert s["mean"] == 2.0 and s["sd"] == pytest.approx(1.0) and s["n"] == 3 and s["n_missing"] == 2
    assert s["values"] == [1.0, 2.0, 3.0, None, None]
    assert M.summarize([np.float32(4.0)]) == {"mean": 4.0, "sd": 0.0, "n": 1, "values": [4.0], "n_missing": 0}
    e = M.summarize([])
    assert e["mean"] is None and e["sd"] is None and e["n"] == 0
    assert type(M.summarize(np.array([1, 2]))["mean"]) is float


def test_percent_reduction_sign():
    assert M.percent_reduction(56.0, 100.0) == pytest.approx(44.0)  # method lower: positive
    assert M.percent_reduction(120.0, 100.0) == pytest.approx(-20.0)  # method higher: negative
    assert M.percent_reduction(1.0, 0.0) is None
    assert M.percent_reduction(None, 1.0) is None
    assert M.percent_reduction([1.0, 3.0, np.nan], np.array([2.0, 2.0, 1.0])) == [50.0, -50.0, None]
    with pytest.raises(ValueError):
        M.percent_reduction([1.0], [1.0, 2.0])


def test_paired_summary():
    p = M.paired_summary([50.0, 90.0, 110.0, None], [100.0, 100.0, 100.0, 100.0])
    assert p["values"] == [50.0, 10.0, -10.0, None]
    assert p["mean"] == pytest.approx(50 / 3) and p["sd"] == pytest.approx(np.std([50, 10, -10], ddof=1))
    assert p["n"] == 3 and p["n_improved"] == 2 and p["n_missing"] == 1
    assert p["reduction_of_means"] == pytest.approx(100 * (100 - 250 / 3) / 100)
    assert p["method"]["mean"] == pytest.approx(250 / 3) and p["baseline"]["n"] == 3
    json.dumps(p, allow_nan=False)


def test_seed_summary():
    recs = {"a": [const_record(seed=s, levels=(1.0 + s, 2.0, 3.0)) for s in range(3)], "b": [const_record(seed=0, diverged_at=15)]}
    s = M.seed_summary(recs)
    assert s["a"]["seeds"] == [0, 1, 2] and len(s["a"]["tasks"]) == 3
    assert s["a"]["tasks"][0]["rms_error"]["mean"] == pytest.approx(2 * 2.0)
    assert s["a"]["tasks"][0]["rms_error"]["sd"] == pytest.approx(2.0)
    assert s["b"]["tasks"][1]["n_diverged"] == 1 and s["b"]["tasks"][1]["cost"]["n"] == 0
    assert s["b"]["tasks"][0]["cost"]["mean"] == pytest.approx(50.0)
    assert s["b"]["total"]["n_diverged"] == 1
    s2 = M.seed_summary(recs, include_diverged=True)
    assert s2["b"]["tasks"][1]["cost"]["mean"] == pytest.approx(5 * 17)
    assert M.seed_summary(recs["a"] + recs["b"]).keys() == {"r"}  # a list is grouped by label
    json.dumps(s, allow_nan=False)


# ---------------------------------------------------------------------------- claims
def test_claims_table_known_reductions():
    f = 0.5  # the method halves the task-3 error, same error elsewhere; u = 0 so cost = 4 c^2
    base = [const_record(levels=(1.0, 1.0, 2.0 + s), u=(0.0, 0.0), label="no-lhl", seed=s) for s in range(3)]
    meth = [const_record(levels=(1.0, 1.0, f * (2.0 + s)), u=(0.0, 0.0), label="lhl", seed=s) for s in range(3)]
    extra = const_record(label="lhl", seed=9)
    t = M.claims_table({"lhl": meth + [extra], "no-lhl": base})
    assert t["seeds"] == [0, 1, 2] and t["unpaired_seeds"] == {"method": [9], "baseline": []}
    c = t["claims"]
    assert set(c) == {"task3_rms_reduction", "task3_cost_reduction", "total_cost_reduction"}
    assert c["task3_rms_reduction"]["paper_percent"] == 44.0
    assert c["task3_cost_reduction"]["paper_percent"] == 31.0
    assert c["total_cost_reduction"]["paper_percent"] == 68.0
    assert c["task3_rms_reduction"]["mean"] == pytest.approx(50.0) and c["task3_rms_reduction"]["sd"] == pytest.approx(0.0, abs=1e-9)
    assert c["task3_cost_reduction"]["mean"] == pytest.approx(75.0)
    assert c["task3_rms_reduction"]["n_improved"] == 3 and c["task3_rms_reduction"]["n"] == 3
    want_total = [100 * (1 - (30 * 4 + 30 * 4 * (f * (2 + s)) ** 2) / (30 * 4 + 30 * 4 * (2 + s) ** 2)) for s in range(3)]
    np.testing.assert_allclose(c["total_cost_reduction"]["values"], want_total)
    assert c["total_cost_reduction"]["mean"] == pytest.approx(np.mean(want_total))
    md = M.claims_markdown(t)
    assert "| task-3 RMS reduction | 44 % | 50.0 ± 0.0 % (n = 3) |" in md and "3/3" in md and "task3_rms_reduction" not in md
    json.dumps(t, allow_nan=False)


def test_claims_table_diverged_and_errors():
    base = [const_record(label="no-lhl", seed=0, diverged_at=40), const_record(label="no-lhl", seed=1)]
    meth = [const_record(label="lhl", seed=0, levels=(1, 1, 1)), const_record(label="lhl", seed=1, levels=(1, 1, 1))]
    t = M.claims_table({"lhl": meth, "no-lhl": base})
    c = t["claims"]["task3_rms_reduction"]
    assert c["diverged_seeds"] == {"method": [], "baseline": [0]}
    assert c["n"] == 1 and c["values"][0] is None and c["values"][1] == pytest.approx(100 * (6 - 2) / 6)
    assert c["baseline_values"][0] == pytest.approx(6.0)  # pre-divergence value kept for inspection
    t2 = M.claims_table({"lhl": meth, "no-lhl": base}, exclude_diverged=False)
    assert t2["claims"]["task3_rms_reduction"]["n"] == 2
    with pytest.raises(ValueError, match="no records"):
        M.claims_table({"lhl": meth})
    with pytest.raises(ValueError, match="two records"):
        M.claims_table({"lhl": meth + meth, "no-lhl": base})
    with pytest.raises(ValueError, match="task index 5"):
        M.claims_table({"lhl": meth, "no-lhl": base}, task_index=5)


def test_jsonable():
    obj = {"a": np.float64("nan"), "b": np.int32(3), "c": np.array([1.0, np.inf]), "d": (np.bool_(True),), 4: float("-inf")}
    out = jsonable(obj)
    assert out == {"a": None, "b": 3, "c": [1.0, None], "d": [True], "4": None}
    json.dumps(out, allow_nan=False)
