"""The revisit suites (runs/suites.py) and their study: fresh learners, detected switches, the suite's
own forgetting evidence (issue 17 items 3-5)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from lhl_mujoco.analysis.continual import EVIDENCE_RISE, suite_metrics
from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.plants.dynamics import gravity_torque
from lhl_mujoco.runs.probes import Prober
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule
from lhl_mujoco.runs.spec import RunSpec, fresh_specs, make_controller, make_plant, run_spec
from lhl_mujoco.runs.studies import build_specs
from lhl_mujoco.runs.suites import SUITES, get_suite, suite_schedule, suite_segment

REVISIT = ("revisit", "revisit-conflict", "revisit-three")


@pytest.mark.parametrize("name", REVISIT)
def test_revisit_suites_have_five_or_more_tasks_and_revisit_every_point(name):
    s = get_suite(name)
    assert len(s.tasks) >= 5 and s.family == "lifelong-cl"
    d = s.distinct
    assert all(d.count(j) >= 2 for j in set(d))
    assert len(set(d)) == (3 if name == "revisit-three" else 2)
    assert sum(s.revisits) == len(s.tasks) - len(set(d))
    # the points need different feed-forward (same sign on joint 1 in the same-sign suites)
    g = gravity_torque(s.points[[d.index(j) for j in sorted(set(d))]])
    assert min(np.linalg.norm(a - b) for i, a in enumerate(g) for b in g[i + 1:]) > 5.0
    if name != "revisit-conflict":
        assert np.all(g[:, 0] > 5.0)


def test_a_segment_is_its_suite_task_alone():
    full = suite_schedule("revisit")
    one = suite_segment("revisit", 3)
    assert one.total_steps == 2400 and len(one.tasks) == 1
    np.testing.assert_allclose(one.xd_array()[:-1], full.xd_array()[7200:9600])
    with pytest.raises(ValueError, match="tasks 0..4"):
        suite_segment("revisit", 5)
    with pytest.raises(ValueError, match="segment needs a suite"):
        RunSpec(label="x", controller="u0", segment=1)


def test_burning_noise_draws_gives_the_stream_of_the_whole_run():
    a = np.random.default_rng([7, 1])
    whole = np.array([a.standard_normal(2) for _ in range(500)])
    b = np.random.default_rng([7, 1])
    b.standard_normal((300, 2))
    np.testing.assert_array_equal(np.array([b.standard_normal(2) for _ in range(200)]), whole[300:])


@pytest.mark.slow
def test_the_fresh_learner_of_the_first_task_is_the_suite_run():
    kw = dict(label="h", controller="lifelong-cl-hybrid-only", seed=1, suite="revisit", steps=(300,) * 5)
    full, fresh = run_spec(RunSpec(**kw)), run_spec(RunSpec(**kw, segment=0))
    np.testing.assert_array_equal(fresh.x[:301], full.x[:301])
    np.testing.assert_array_equal(fresh.u[:300], full.u[:300])
    assert fresh.meta["segment"] == 0


def test_fresh_specs_cover_the_first_visits_of_the_learning_rows():
    specs, fam = build_specs("lifelong", ["lifelong-cl"], [0, 1], suite="revisit-three", steps=(2400,) * 6)
    fr = fresh_specs(specs)
    learning = [s for s in specs if not s.controller.startswith(("u0", "computed"))]
    assert len(fr) == 2 * len(learning)  # B' and C' are first visited in tasks 2 and 3
    assert {s.segment for s in fr} == {1, 2} and all(s.suite == "revisit-three" for s in fr)
    assert fam["lifelong-cl"]["labels"][:5] == ["lifelong-cl", "lifelong-cl-no-lhl", "lifelong-cl-hybrid-only",
                                                "lifelong-cl-just-left", "lifelong-cl-rehearsal"]


def test_continual_rows_differ_from_hybrid_only_in_one_feature():
    from lhl_mujoco.core.presets import get_preset

    base = get_preset("lifelong-cl-hybrid-only").to_dict()

    def diff(name):
        c = get_preset(name).to_dict()
        out = {}
        for sec in ("critic", "actor"):
            out.update({f"{sec}.{k}": v for k, v in c[sec].items() if base[sec][k] != v})
        out.update({k: v for k, v in c.items() if k not in ("critic", "actor", "name") and base[k] != v})
        return out

    assert diff("lifelong-cl-rehearsal") == {"actor.rehearsal": 1}
    assert diff("lifelong-cl") == {"actor.consolidation": True, "critic.ewc": True}
    assert diff("lifelong-cl-just-left") == {"actor.consolidation": True, "critic.ewc": True, "actor.consolidation_decay": 0.0,
                                             "actor.fisher_in_window": True, "critic.ewc_decay": 0.0}
    assert diff("lifelong-cl-no-lhl") == {"critic.inner_iterations": 0}
    assert diff("lifelong-cl-hybrid-only-detect-td") == {"switch_detect": "td"}
    assert diff("lifelong-cl-rehearsal-detect-ref") == {"actor.rehearsal": 1, "switch_detect": "reference"}


def _three_tasks(row: str, seed: int = 0):
    """A' B' A' of the revisit suite (its first 7200 steps), probed at the switches and the end only."""
    spec = RunSpec(label=row, controller=row, seed=seed, suite="revisit", steps=get_suite("revisit").steps)
    sched = ReferenceSchedule(suite_schedule("revisit").tasks[:3])
    plant = make_plant(spec)
    ctrl = make_controller(spec, plant, sched)
    return rollout(plant, ctrl, sched, np.array(PAPER_X0), label=row, seed=seed, callback_route=True,
                   probe=Prober(sched, make_plant(spec), every=10**6))


@pytest.mark.slow
def test_the_revisit_suite_shows_its_own_forgetting_evidence():
    """Hybrid-only forgets B' while A' trains again (its frozen error rises by more than 30 %); the
    consolidation of the task just left keeps it (seed 0, the suite's own windows and presets)."""
    rise = {}
    for row in ("lifelong-cl-hybrid-only", "lifelong-cl-just-left"):
        m = suite_metrics(_three_tasks(row))
        b = m["departures"][1]  # B' left at 4800; the run ends at 7200, A' having trained in between
        assert b["task"] == 1 and b["returns_at"] == 7200
        rise[row] = b["rise_rel"]
    assert rise["lifelong-cl-hybrid-only"] >= EVIDENCE_RISE, rise
    assert rise["lifelong-cl-just-left"] < 0.1, rise


def test_cli_reproduce_a_revisit_suite(tmp_path):
    from lhl_mujoco.cli import main

    out = tmp_path / "cl"
    assert main(["reproduce", "lifelong", "--suite", "revisit", "--steps", "150,150,150,150,150", "--preset",
                 "lifelong-cl-hybrid-only,lifelong-cl-rehearsal-detect-ref", "--no-context", "--seeds", "1", "--workers", "1",
                 "--no-video", "--no-figures", "--quiet", "--plant", "analytic", "--out", str(out)]) == 0
    text = (out / "continual.md").read_text()
    assert "Forgetting evidence" in text and "| lifelong-cl-hybrid-only | 1 | 0 |" in text
    assert "Switch detection" in text and "| reference |" in text
    data = json.loads((out / "continual.json").read_text())
    fam = data["families"]["lifelong-cl-hybrid-only"]
    assert fam["per_row"]["lifelong-cl-hybrid-only"]["fwt"]["n"] == 1  # the fresh learner of B' ran
    assert set(SUITES["revisit"].distinct) == {0, 1}
    verdict = (out / "report.md").read_text().split("## Verdict", 1)[1].split("Reproduce with", 1)[0]
    assert "Forgetting evidence does NOT hold" in verdict  # the suite's measures in words (150-step tasks: nothing learned)


@pytest.mark.parametrize("average_last, within", [(0.6, True), (0.25, False)])
def test_the_feedforward_at_a_prime_needs_an_average_over_a_whole_period(average_last, within):
    """D35: task 1 of ``revisit`` (A', holding torque (9.58, 0.69) N m), the actor's window (1000, 2000):
    averaged over its last 600 steps (one period of the reference) the feed-forward at A' ends within 10 %
    of the holding torque on each joint; over the last quarter (D34) it ends short (about (7.96, -0.07))."""
    from lhl_mujoco.plants.linear import holding_control

    spec = RunSpec("t", "lifelong-cl-hybrid-only", seed=0, suite="revisit", steps=(2000, 1, 1, 1, 1),
                   overrides=(("actor.average_last", average_last),))
    sched = spec.schedule()
    plant = make_plant(spec)
    ctrl = make_controller(spec, plant, sched)
    k1 = sched.bounds[0][1]
    rollout(plant, ctrl, sched, np.array(spec.x0))  # tasks 2-5 are one step each: the actor does not learn there
    a = np.asarray(get_suite("revisit").points[0])
    ff = ctrl.policy(np.r_[a, 0 * a], np.r_[a, 0 * a])[1]
    hold = holding_control(make_plant(spec).model, a)
    err = np.abs(ff - hold) / np.abs(hold)
    assert k1 == 2000 and bool(np.all(err < 0.10)) is within, (ff, hold)
