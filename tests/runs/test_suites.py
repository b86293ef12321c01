"""Lifelong suites (runs/suites.py), the quadratic+trig critic features, and the continual metrics."""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.analysis.continual import continual_metrics, continual_summary
from lhl_mujoco.core.networks import QuadraticTrigFeatures
from lhl_mujoco.plants.dynamics import gravity_torque
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.suites import SUITES, BlendedSinusoid, suite_schedule


def _task_gravity(schedule):
    """Mean gravity torque (the feed-forward a tracker needs, from the model) over each task after its blend."""
    xd = schedule.xd_array()
    out = []
    for (a, b), task in zip(schedule.bounds, schedule.tasks):
        skip = int(round(task.reference.blend / schedule.dt))
        out.append(gravity_torque(xd[a + skip:b, :2]).mean(axis=0))
    return np.array(out)


def test_conflict_tasks_demand_opposite_feedforward():
    g = _task_gravity(suite_schedule("conflict"))
    # task 1 and task 3 need the same feed-forward, task 2 one of the opposite sign on both joints
    np.testing.assert_allclose(g[0], g[2], atol=0.5)
    assert np.all(g[0] > 5) and np.all(g[1] < -5), g
    assert np.linalg.norm(g[0] - g[1]) > 30.0


def test_similar_suite_demands_similar_feedforward():
    g = _task_gravity(suite_schedule("similar"))
    assert np.linalg.norm(g[0] - g[1]) < 0.3 * np.linalg.norm(_task_gravity(suite_schedule("conflict"))[0] - _task_gravity(suite_schedule("conflict"))[1])
    assert np.all(np.sign(g[0]) == np.sign(g[1]))


@pytest.mark.parametrize("name", sorted(SUITES))
def test_suite_reference_is_continuous_and_returns(name):
    s = suite_schedule(name)
    suite = SUITES[name]
    xd = s.xd_array()
    assert s.n_state == 4 and s.total_steps == sum(suite.steps)
    # no jump anywhere, switches included (the blend): per-sample change well below 0.02 rad, 0.02 rad/s
    assert np.max(np.abs(np.diff(xd[:, :2], axis=0))) < 0.02
    assert np.max(np.abs(np.diff(xd[:, 2:], axis=0))) < 0.02
    # some task revisits an earlier task's operating point
    assert any(suite.revisits)
    for i, j in enumerate(suite.distinct):
        np.testing.assert_allclose(suite.points[i], suite.points[j])
    # xd_next at the last step of a task is that task's continuation, and here equals the next task's start
    for b in s.switch_steps:
        np.testing.assert_allclose(s.xd_next_array()[b - 1], xd[b], atol=1e-9)


def test_blended_sinusoid_velocity_is_the_derivative():
    ref = BlendedSinusoid(point=(1.0, -0.5), start=(0.0, 1.0), blend=2.0, amplitude=(0.2, 0.1), frequency=1.3)
    t = np.linspace(0.0, 6.0, 601)
    x = ref(t)
    h = 1e-6
    num = (ref(t + h)[:, :2] - ref(t - h)[:, :2]) / (2 * h)
    np.testing.assert_allclose(x[:, 2:], num, atol=1e-6)
    np.testing.assert_allclose(ref(0.0)[:2], (0.0, 1.0))
    np.testing.assert_allclose(ref(2.0)[:2], (1.0, -0.5) + np.array((0.2, 0.1)) * np.sin(2.6))


def test_trig_features_jacobian_and_local_matrix():
    f = QuadraticTrigFeatures(8)
    rng = np.random.default_rng(0)
    X = rng.normal(size=8)
    assert f.dim == 45 + 16 + 4
    eps = 1e-6
    num = np.stack([(f(X + eps * np.eye(8)[i]) - f(X - eps * np.eye(8)[i])) / (2 * eps) for i in range(8)], axis=1)
    np.testing.assert_allclose(f.jacobian(X), num, atol=1e-7)
    B = rng.normal(size=(3, 8))
    np.testing.assert_allclose(f(B)[2], f(B[2]))
    # at a fixed x_d the value is a quadratic in e, and local_matrix is it
    w = rng.normal(size=f.dim)
    P = f.local_matrix(w, X)
    for _ in range(5):
        Y = X.copy()
        Y[:4] = rng.normal(size=4)
        z = np.r_[Y, 1.0]
        assert abs(z @ P @ z - w @ f(Y)) < 1e-10
    # the coefficient of e follows gravity: a weight on e_1 cos(a_1) gives a cos q_d1 linear term
    w = np.zeros(f.dim)
    w[45 + 0 * 4 + 1] = 1.0  # e_1 * cos a_1
    for q1 in (0.3, 1.6):
        X = np.r_[np.zeros(4), q1, 0.2, 0.0, 0.0]
        assert f.local_matrix(w, X)[0, 8] == pytest.approx(0.5 * np.cos(q1))


def _record(e_task, ff_task, steps=(1000, 1000, 1000)):
    """A synthetic record whose error norm (first state) and feed-forward are constant per task."""
    K = sum(steps)
    task = np.concatenate([np.full(s, i) for i, s in enumerate(steps)])
    x = np.zeros((K + 1, 4))
    x[:K, 0] = np.asarray(e_task, float)[task]
    ff = np.asarray(ff_task, float)[task]
    return Record(label="r", seed=0, dt=0.01, x=x, xd=np.zeros((K + 1, 4)), u=np.zeros((K, 2)), cost=np.ones(K),
                  task=task, feedforward=ff)


def test_continual_metrics_on_a_synthetic_record():
    r = _record([0.1, 0.5, 0.3], [[20.0, 5.0], [-10.0, -5.0], [-4.0, 3.0]])
    m = continual_metrics(r, window=200, skip=100)
    assert m["end_rms"] == pytest.approx(0.1)
    assert m["return_rms"] == pytest.approx(0.3)
    assert m["forgetting"] == pytest.approx(0.2)
    assert m["backward_transfer"] == pytest.approx(-0.2)
    assert m["ff_drift"] == pytest.approx(np.hypot(24.0, 2.0))
    assert m["total_cost"] == pytest.approx(3000.0)
    better = _record([0.1, 0.5, 0.15], [[20.0, 5.0], [-10.0, -5.0], [19.0, 5.0]])
    better.label = "lhl"
    s = continual_summary([better, r], method="lhl", baselines=("r",), window=200, skip=100)
    assert s["paired"]["r"]["rms_t3"]["mean"] == pytest.approx(50.0)
    assert s["paired"]["r"]["rms_t3"]["n_improved"] == 1
    assert s["per_controller"]["lhl"]["ff_drift"]["mean"] == pytest.approx(1.0)


def test_build_specs_with_a_suite():
    from lhl_mujoco.core.presets_lifelong import LIFELONG_CONFLICT_ROWS
    from lhl_mujoco.runs.studies import build_specs

    specs, fam = build_specs("lifelong", ["lifelong-conflict"], [0, 1], suite="conflict")
    labels = fam["lifelong-conflict"]["labels"]
    assert labels[: len(LIFELONG_CONFLICT_ROWS)] == list(LIFELONG_CONFLICT_ROWS)
    assert fam["lifelong-conflict"]["method"] == "lifelong-conflict"
    assert fam["lifelong-conflict"]["baseline"] == "lifelong-conflict-no-lhl"
    assert not any(s.controller == "lq" for s in specs)  # posed at q = 0 for eq (41): left out
    assert all(s.suite == "conflict" for s in specs) and len(specs) == 2 * len(labels)
    np.testing.assert_allclose(specs[0].schedule().xd_array(), suite_schedule("conflict").xd_array())
    with pytest.raises(ValueError, match="lifelong"):
        build_specs("hybrid", ["stable"], [0], suite="conflict")


def test_suite_presets_differ_from_their_method_in_one_feature():
    from lhl_mujoco.core.presets import get_preset

    m = get_preset("lifelong-conflict")
    assert m.critic.features == "quadratic+trig" and m.actor.activation == ("tanh", "tanh") and m.actor.input_bias
    assert m.critic.inner_iterations == 10 and m.actor.consolidation
    nl = get_preset("lifelong-conflict-no-lhl")
    assert nl.critic.inner_iterations == 0 and not nl.actor.consolidation
    assert nl.replace(name=m.name, **{"critic.inner_iterations": 10, "actor.consolidation": True}) == m
    assert get_preset("lifelong-conflict-hybrid-only").replace(name=m.name, **{"actor.consolidation": True}) == m


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.slow
def test_consolidation_keeps_task_1_actor_on_the_return(seed):
    """Deliverable 5 of issue 13: on the conflict suite, with actor features shared by both operating points
    (stable's sigmoid units, here on the fast quadratic critic), the actor without consolidation leaves
    task 2 holding task 2's feed-forward, which is of the opposite sign at task 1's point; with actor
    consolidation (everything else equal, hybrid L = 10 in both) the feed-forward on the return is task 1's.
    Measured as the drift of the mean feed-forward between task 1's last period and task 3's first period
    after the blend (analysis.continual, window 600 = one period)."""
    from lhl_mujoco.runs.spec import RunSpec, run_spec

    ov = (("critic.features", "quadratic"),)
    out = {}
    for label, cons in (("lhl", True), ("hybrid-only", False)):
        spec = RunSpec(label=label, controller="lifelong-conflict-sigmoid", seed=seed, suite="conflict", steps=(3000, 3000, 900),
                       overrides=ov + (("actor.consolidation", cons),))
        out[label] = continual_metrics(run_spec(spec), window=600, skip=300)
    kept, lost = out["lhl"], out["hybrid-only"]
    assert kept["diverged_at"] is None and lost["diverged_at"] is None
    g1 = gravity_torque(np.array(SUITES["conflict"].points[0]))
    assert kept["ff_end"][0] > 0.5 * g1[0] and lost["ff_end"][0] > 0.5 * g1[0]  # both learned task 1's sign
    assert kept["ff_drift"] < 2.0  # N m: kept
    assert lost["ff_drift"] > 20.0  # N m: lost ...
    assert lost["ff_recall"][0] < 0.5 * lost["ff_end"][0]  # ... toward task 2's (negative) feed-forward


def test_reference_actor_features_ignore_e():
    from lhl_mujoco.core.networks import ReferenceMLPFeatures

    f = ReferenceMLPFeatures(8, (20, 20), "tanh", np.random.default_rng(0), (-1.0, 1.0), True)
    rng = np.random.default_rng(1)
    X = rng.normal(size=8)
    Y = X.copy()
    Y[:4] = rng.normal(size=4)
    np.testing.assert_allclose(f(X), f(Y))
    eps = 1e-6
    num = np.stack([(f(X + eps * np.eye(8)[i]) - f(X - eps * np.eye(8)[i])) / (2 * eps) for i in range(8)], axis=1)
    np.testing.assert_allclose(f.jacobian(X), num, atol=1e-7)
    assert [V.shape for V in f.weights] == [(5, 20), (20, 20)]
    with pytest.raises(ValueError, match="8 entries"):
        f(np.zeros(4))


def test_continual_windows_stay_inside_short_tasks():
    r = _record([0.1, 0.5, 0.3], [[20.0, 5.0], [-10.0, -5.0], [-4.0, 3.0]], steps=(150, 150, 150))
    m = continual_metrics(r)  # window 500, skip 300: longer than the tasks
    assert m["end_rms"] == pytest.approx(0.1) and m["return_rms"] == pytest.approx(0.3)
    assert m["recall_rms"] is None and m["forgetting"] is None  # the recall window is past the task
    assert m["backward_transfer"] == pytest.approx(-0.2)


@pytest.mark.slow
def test_cli_reproduce_lifelong_suite(tmp_path, capsys):
    from lhl_mujoco.cli import main

    out = tmp_path / "suite"
    assert main(["reproduce", "lifelong", "--suite", "conflict", "--preset", "lifelong-conflict", "--steps", "150,150,150",
                 "--seeds", "1", "--workers", "1", "--no-video", "--no-figures", "--quiet", "--plant", "analytic", "--out", str(out)]) == 0
    text = (out / "continual.md").read_text()
    assert "suite conflict" in text and "| lifelong-conflict-no-lhl |" in text and "| lifelong-conflict-hybrid-only |" in text
    assert (out / "report.md").is_file()


# ------------------------------------------------------------------ round 3: features local in q_d
def _xa(q, e=(0.0, 0.0, 0.0, 0.0)):
    return np.r_[np.asarray(e, float), np.asarray(q, float), 0.0, 0.0]


def test_rbf_actor_features_are_local_in_q_d_with_tunable_overlap():
    from lhl_mujoco.core.networks import RBFReferenceFeatures

    A, B = SUITES["conflict"].points[0], SUITES["conflict"].points[1]

    def cosine(width):
        f = RBFReferenceFeatures(8, 5, -1.0, 2.0, width)
        a, b = f(_xa(A)), f(_xa(B))
        return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))

    assert cosine(0.5) < 0.05  # the two operating points share (almost) nothing
    assert cosine(1.0) > 0.3  # a wider basis makes them overlap: the width is the knob
    f = RBFReferenceFeatures(8, 5, -1.0, 2.0, 0.5)
    assert f.dim == 25 and f.weights == [] and f.centres.shape == (25, 2)
    rng = np.random.default_rng(0)
    X = rng.normal(size=8)
    assert f(X).sum() == pytest.approx(1.0)  # normalized: a partition of unity
    Y = X.copy()
    Y[:4] = rng.normal(size=4)
    Y[6:] = rng.normal(size=2)
    np.testing.assert_allclose(f(X), f(Y))  # q_d alone
    eps = 1e-6
    num = np.stack([(f(X + eps * np.eye(8)[i]) - f(X - eps * np.eye(8)[i])) / (2 * eps) for i in range(8)], axis=1)
    np.testing.assert_allclose(f.jacobian(X), num, atol=1e-8)
    np.testing.assert_allclose(f(np.stack([X, Y, X]))[2], f(X))


def test_quadratic_rbf_critic_is_quadratic_in_e_and_local_in_q_d():
    from lhl_mujoco.core.networks import QuadraticRBFFeatures

    f = QuadraticRBFFeatures(8, True, 3, -1.0, 2.0, 0.75)
    assert f.dim == 45 + 4 * 9 + 9
    rng = np.random.default_rng(2)
    X = rng.normal(size=8)
    eps = 1e-6
    num = np.stack([(f(X + eps * np.eye(8)[i]) - f(X - eps * np.eye(8)[i])) / (2 * eps) for i in range(8)], axis=1)
    np.testing.assert_allclose(f.jacobian(X), num, atol=1e-7)
    w = rng.normal(size=f.dim)
    P = f.local_matrix(w, X)
    for _ in range(5):  # D15 stays exact: at fixed x_d the value is z^T P z
        Y = X.copy()
        Y[:4] = rng.normal(size=4)
        z = np.r_[Y, 1.0]
        assert abs(z @ P @ z - w @ f(Y)) < 1e-10
    # the e_1 coefficient can take opposite signs at the conflict suite's two points (the 45 monomials
    # give an affine coefficient; here one weight per centre)
    A, B = SUITES["conflict"].points[0], SUITES["conflict"].points[1]
    w = np.zeros(f.dim)
    ia, ib = (int(np.argmin(np.sum((f.centres - p) ** 2, axis=1))) for p in (A, B))
    w[45 + ia], w[45 + ib] = 1.0, -1.0  # e_1 r_k, k the centres nearest A and B
    assert f.local_matrix(w, _xa(A))[0, 8] > 0.1 > -0.1 > f.local_matrix(w, _xa(B))[0, 8]


def test_rbf_fields_are_checked_and_run_compiled():
    from lhl_mujoco.backends.numba_step import unsupported
    from lhl_mujoco.core.config import ActorConfig, CriticConfig
    from lhl_mujoco.core.presets import get_preset

    with pytest.raises(ValueError, match="rbf_width"):
        ActorConfig(inputs="rbf", rbf_width=0.0)
    with pytest.raises(ValueError, match="rbf_range"):
        CriticConfig(kind="quadratic", features="quadratic+rbf", rbf_range=(1.0, -1.0))
    with pytest.raises(ValueError, match="needs kind='mlp'"):
        ActorConfig(kind="affine", inputs="rbf")
    assert unsupported(get_preset("lifelong-rbf-qrbf")) == []  # the compiled step runs the RBF features too


def test_rbf_presets_differ_from_their_method_in_one_feature():
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.core.presets_lifelong import LIFELONG_RBF_ROWS

    m = get_preset("lifelong-rbf")
    assert m.actor.inputs == "rbf" and m.critic.inner_iterations == 10 and m.actor.consolidation
    assert m.replace(name="lifelong-conflict", **{"actor.inputs": "reference", "actor.alpha_u": 0.02}) != m
    assert LIFELONG_RBF_ROWS[:3] == ("lifelong-rbf", "lifelong-rbf-no-lhl", "lifelong-rbf-hybrid-only")
    nl = get_preset("lifelong-rbf-no-lhl")
    assert nl.replace(name=m.name, **{"critic.inner_iterations": 10, "actor.consolidation": True}) == m
    assert get_preset("lifelong-rbf-hybrid-only").replace(name=m.name, **{"actor.consolidation": True}) == m
    assert get_preset("lifelong-rbf-qrbf").replace(name=m.name, **{"critic.features": "quadratic+trig"}) == m


@pytest.mark.slow
def test_rbf_actor_output_at_task_2_starts_at_u0():
    """Trained on task 1 only (its learning window [1000, 2000)), the actor's feed-forward on task 2's point,
    before it learns there, is ~0 with the local RBF features (u = u0, which tracks B better than task 1's
    gravity compensation of the wrong sign) and large with the tanh MLP of x_d (round 2's actor)."""
    from lhl_mujoco.runs.spec import RunSpec, run_spec

    ff = {}
    for ctrl in ("lifelong-rbf-no-lhl", "lifelong-conflict-xd-no-lhl"):
        r = run_spec(RunSpec(label=ctrl, controller=ctrl, seed=0, suite="conflict", steps=(2000, 450, 50)))
        assert r.diverged_at is None
        a, b = r.task_bounds[1]
        ff[ctrl] = (np.abs(r.feedforward[a - 100:a]).mean(axis=0), np.abs(r.feedforward[a + 350:b]).mean(axis=0))
    at_a, at_b = ff["lifelong-rbf-no-lhl"]
    assert at_a[0] > 15.0  # it learned task 1's gravity at A ...
    assert at_b.max() < 0.1 * at_a[0]  # ... and carries (almost) none of it to B
    xd_a, xd_b = ff["lifelong-conflict-xd-no-lhl"]
    assert xd_a[0] > 15.0 and xd_b.max() > 2.0 * at_b.max()  # the tanh MLP of x_d carries more of it to B


def test_build_specs_with_the_rbf_family():
    from lhl_mujoco.core.presets_lifelong import LIFELONG_RBF_ROWS
    from lhl_mujoco.runs.studies import build_specs

    specs, fam = build_specs("lifelong", ["lifelong-rbf"], [0], suite="conflict")
    info = fam["lifelong-rbf"]
    assert info["labels"][: len(LIFELONG_RBF_ROWS)] == list(LIFELONG_RBF_ROWS)
    assert (info["method"], info["baseline"]) == ("lifelong-rbf", "lifelong-rbf-no-lhl")
    assert {s.config().actor.inputs for s in specs if s.controller.startswith("lifelong-rbf")} == {"rbf"}


@pytest.mark.parametrize("in_window", [True, False])
def test_actor_fisher_in_window_counts_only_the_learning_steps(in_window):
    from lhl_mujoco.core.controller import LHLController
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.plants.plant import AnalyticPlant
    from lhl_mujoco.runs.rollout import rollout

    plant = AnalyticPlant()
    cfg = get_preset("lifelong-rbf").replace(**{"actor.learn_window": (20, 30), "actor.average_last": 0.0,
                                               "actor.fisher_in_window": in_window})
    ctrl = LHLController(cfg, plant, 0)
    rollout(plant, ctrl, suite_schedule("conflict", steps=(40, 40, 40)))
    assert ctrl.actor_ewc.tasks_consolidated == 2
    count = ctrl.actor_ewc.acc[0].count  # task 3's samples so far
    assert count == 10 if in_window else count >= 39


@pytest.mark.slow
def test_cli_reproduce_lifelong_suite_with_the_rbf_family(tmp_path):
    from lhl_mujoco.cli import main

    out = tmp_path / "rbf"  # the suite's default family
    assert main(["reproduce", "lifelong", "--suite", "conflict", "--steps", "120,120,120",
                 "--seeds", "1", "--workers", "1", "--no-video", "--no-figures", "--quiet", "--plant", "analytic", "--out", str(out)]) == 0
    text = (out / "continual.md").read_text()
    assert "lifelong-rbf against each baseline" in text and "| lifelong-rbf-hybrid-only |" in text
    assert "| lifelong-rbf-qrbf-no-lhl |" in text
