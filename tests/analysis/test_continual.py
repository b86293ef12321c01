"""The continual-learning measures of a suite with revisits (analysis/continual.py: suite_metrics,
suite_summary, suite_markdown) on synthetic records whose answers are known."""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.analysis.continual import aim_reason, suite_markdown, suite_metrics, suite_summary
from lhl_mujoco.runs.record import Probes, Record

SEG = 100  # steps per segment


def _record(label, seed, seg_err, probe_rows, tasks=(0, 1, 0, 1, 0), meta=None):
    """Segments of constant error ``seg_err[i]`` on joint 1, probes ``probe_rows`` at every 50 steps."""
    n = len(tasks)
    K = n * SEG
    e = np.repeat(np.asarray(seg_err, float), SEG)
    x = np.zeros((K + 1, 4))
    x[:K, 0] = e
    task = np.repeat(np.arange(n), SEG)
    steps = np.arange(0, K + 1, 50)
    P = len(set(tasks))
    rms = np.asarray(probe_rows, float)
    assert rms.shape == (steps.size, P)
    probes = Probes(steps=steps, tasks=[tasks.index(j) for j in range(P)], names=[f"t{j}" for j in range(P)],
                    same_as=list(tasks), window=[0, 50], rms=rms, ff_steps=[], ff_s=[0.0], ff_q=[[0.0, 0.0]],
                    ff_points=[[0.0, 0.0], [1.0, 1.0]], ff=np.zeros((0, 1, 2)), gravity=[[0.0, 0.0]])
    return Record(label=label, seed=seed, dt=0.01, x=x, xd=np.zeros((K + 1, 4)), u=np.zeros((K, 2)), cost=np.ones(K),
                  task=task, probes=probes, meta=meta or {})


# probes at steps 0, 50, ..., 500 (A = column 0, B = column 1); segment i ends at 100 (i + 1)
FORGETS = [[0.4, 0.5], [0.3, 0.5], [0.2, 0.5],  # A learns in segment 1: 0.2 when left at 100
           [0.25, 0.4], [0.3, 0.2],  # while B trains A rises to 0.3 (+50 %); B ends at 0.2
           [0.25, 0.22], [0.2, 0.24],  # A again: back to 0.2; B rises to 0.24 (+20 %)
           [0.22, 0.2], [0.24, 0.2],  # B again; A 0.24 at 400
           [0.2, 0.21], [0.18, 0.21]]  # A: ends 0.18; B ends 0.21


def test_suite_metrics_on_a_record_with_known_answers():
    fresh = _record("r", 0, [0.5], [[0.5], [0.45], [0.4]], tasks=(0,))
    m = suite_metrics(_record("r", 0, [0.3, 0.4, 0.2, 0.25, 0.15], FORGETS), {1: fresh})
    assert [s["revisit"] for s in m["segments"]] == [False, False, True, True, True]
    assert m["acc"] == pytest.approx((0.18 + 0.21) / 2)
    d = m["departures"]
    assert [x["returns_at"] for x in d] == [200, 300, 400, 500]
    assert d[0]["rise_rel"] == pytest.approx(0.5) and d[1]["rise_rel"] == pytest.approx(0.2)
    assert d[2]["rise"] == pytest.approx(0.04) and d[2]["peak_rel"] == pytest.approx(0.2)
    assert d[3]["rise_rel"] == pytest.approx(0.05)  # B left at 400, the run ends at 500
    assert m["max_rise"] == pytest.approx(0.5)
    assert m["forgetting_rel"]["0"] == pytest.approx((0.5 + 0.2) / 2)
    # BWT: segments 1-4 as left (0.2, 0.2, 0.2, 0.2) against the final (0.18, 0.21, 0.18, 0.21)
    assert m["bwt"] == pytest.approx(np.mean([0.02, -0.01, 0.02, -0.01]))
    # forward transfer of B's first visit: (0.5 - 0.4) / 0.5
    assert m["segments"][1]["forward_transfer"] == pytest.approx(0.2) and m["fwt"] == pytest.approx(0.2)
    assert m["revisit_rms"] == pytest.approx(np.mean([0.2, 0.25, 0.15]))
    assert m["new_rms"] == pytest.approx(0.4)
    assert m["segments"][2]["recall"] == pytest.approx(0.3) and m["segments"][2]["end_probe"] == pytest.approx(0.2)
    assert m["switches"] is None


def test_suite_summary_pairs_rows_and_judges_the_aim():
    base = [_record("hyb", s, [0.3, 0.4, 0.2, 0.25, 0.15], FORGETS) for s in range(5)]
    good = [_record("cons", s, [0.3, 0.41, 0.15, 0.18, 0.1], FORGETS) for s in range(5)]  # -28 % revisits, +2.5 % new
    costly = [_record("costly", s, [0.3, 0.5, 0.1, 0.1, 0.1], FORGETS) for s in range(5)]  # new task +25 %
    det = [_record("cons-detect-td", s, [0.3, 0.41, 0.15, 0.18, 0.1], FORGETS,
                   meta={"switches": {"mode": "td", "given": [100, 200, 300, 400], "detected": [30, 112, 205, 330, 420]}})
           for s in range(5)]
    s = suite_summary(base + good + costly + det, baseline="hyb", given_of={"cons-detect-td": "cons"})
    p = s["paired"]["cons"]
    assert p["revisit_seeds_20"] == 5 and p["aim_met"]
    assert p["new_rms"]["mean"] == pytest.approx(-2.5)
    assert not s["paired"]["costly"]["aim_met"]
    assert s["evidence"]["holds"] and s["evidence"]["seeds"] == [0, 1, 2, 3, 4]
    d = s["per_row"]["cons-detect-td"]["detection"]
    assert d["switches"] == 20 and d["missed"] == 0 and d["false_alarms"] == 5  # the one at step 30, in each run
    assert d["delay"]["mean"] == pytest.approx((12 + 5 + 30 + 20) / 4) and d["max_delay"] == 30
    assert s["vs_given"]["cons-detect-td"]["revisit_rms"]["mean"] == pytest.approx(0.0)
    md = suite_markdown(s, "revisit")
    assert "Forgetting evidence" in md and "| cons | 5 |" in md and "| met |" in md and "td" in md


def _p(mean, n=10, improved=10):
    return {"mean": mean, "sd": 0.1, "n": n, "n_improved": improved}


def test_the_aim_reason_states_the_measured_cause():
    """A row that starts each revisit lower but ends it higher is told so, with its numbers; a met aim
    has no reason; a mean over 20 % on too few seeds says how many."""
    anchor = {"aim_met": False, "revisit_rms": _p(-12.7, improved=0), "revisit_recall": _p(18.4), "revisit_tail": _p(-46.9, improved=0),
              "new_rms": _p(-4.8, improved=0), "revisit_seeds_20": 0}
    text = aim_reason(anchor)
    assert "18 % lower (recall)" in text and "47 % higher (tail)" in text and "-12.7 %" in text and "new tasks" not in text
    assert "costs the new tasks 9.0 %" in aim_reason({**anchor, "new_rms": _p(-9.0)})
    assert aim_reason({**anchor, "aim_met": True}) is None
    zero = {k: (_p(0.0) if isinstance(v, dict) else v) for k, v in anchor.items()}
    assert aim_reason(zero) is None  # a row equal to the baseline
    small = aim_reason({**anchor, "revisit_recall": _p(3.0), "revisit_tail": _p(-1.0)})
    assert "recall" not in small and "-12.7 %" in small  # too small to call it starting better and ending worse
    few = {**anchor, "revisit_rms": _p(21.0), "revisit_recall": _p(30.0), "revisit_tail": _p(5.0), "new_rms": _p(0.0), "revisit_seeds_20": 6}
    assert aim_reason(few) == "+21.0 % on the mean, but only 6/10 seeds reach 20 %"
    row = {**anchor, "n_pairs": 10, "acc": _p(0.0), "new_tail": _p(0.0), "total_cost": _p(0.0)}
    md_rows = suite_markdown({"per_row": {}, "baseline": "hyb", "paired": {"cl": row, "u0 [cl]": row}})
    assert "Why the aim is missed" in md_rows and "- cl: it starts each revisit 18 % lower" in md_rows
    assert "- u0 [cl]:" not in md_rows  # a context row is no learner
    met = {**row, "aim_met": True}
    md_met = suite_markdown({"per_row": {}, "baseline": "hyb", "paired": {"cl": met, "computed-torque [cl]": met}})
    lines = {ln.split(" | ")[0]: ln for ln in md_met.splitlines() if ln.startswith("| cl ") or ln.startswith("| computed")}
    assert lines["| cl"].endswith("| met |")
    assert lines["| computed-torque [cl]"].endswith("| — (context) |")  # a context row is not judged by the aim


def test_no_evidence_when_nothing_is_forgotten():
    flat = [[0.2, 0.2]] * 11
    s = suite_summary([_record("hyb", 0, [0.2] * 5, flat)], baseline="hyb")
    assert not s["evidence"]["holds"] and s["per_row"]["hyb"]["max_rise"]["mean"] == pytest.approx(0.0)


def test_suite_metrics_needs_probes():
    r = _record("r", 0, [0.1] * 5, FORGETS)
    r.probes = None
    with pytest.raises(ValueError, match="probe"):
        suite_metrics(r)
