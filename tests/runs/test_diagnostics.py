"""The issue-17 diagnostic (runs/diagnostics.py) against cases whose truth is known: a linear plant
with a linear policy (the Lyapunov value equals the Monte-Carlo return; a critic set to that value
has the true greedy gain), the arm's holding torque at the conflict suite's points A and B, and the
critic's gain at A and B of the paper's learner (wrong-signed) and of D33's (right-signed) (slow)."""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.plants import dynamics
from lhl_mujoco.runs.diagnostics import (
    OPERATING_POINT_KEYS,
    Diagnoser,
    critic_gain,
    critic_greedy,
    linear_model,
    mc_return,
    measure_quarter,
    policy_linearization,
    policy_value,
    reference_dynamics,
)
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant
from lhl_mujoco.runs.suites import BlendedSinusoid, get_suite

DT = 0.01


class LinearPlant:
    """x(k+1) = A x + B u + c: a sampled double integrator per joint with a constant 'gravity' c and
    a gravity stiffness, so the holding torque and the plant's A are known exactly."""

    def __init__(self):
        self.n, self.m, self.dt = 4, 2, DT
        Minv = np.array([[2.0, -0.5], [-0.5, 4.0]])
        Kg = np.array([[8.0, 1.0], [1.0, 3.0]])  # gravity stiffness (N m / rad)
        Ac = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ Kg, np.zeros((2, 2))]])
        self.A = np.eye(4) + DT * Ac + 0.5 * DT**2 * Ac @ Ac
        self.B = np.vstack([0.5 * DT**2 * Minv, DT * Minv])
        self.u_hold_at_0 = np.array([20.0, 7.0])
        self.c = -self.B @ self.u_hold_at_0  # holds x = 0 with u = u_hold_at_0
        self.x = np.zeros(4)

    def reset(self, x0=None):
        self.x = np.zeros(4) if x0 is None else np.array(x0, float)
        return self.x.copy()

    def step(self, u):
        self.x = self.A @ self.x + self.B @ np.asarray(u, float) + self.c
        return self.x.copy()

    def input_matrix(self, x=None):
        return self.B


def _sinusoid_schedule(steps=2000):
    ref = BlendedSinusoid(point=(0.0, 0.0), start=(0.0, 0.0), blend=0.0, amplitude=(0.1, 0.05), frequency=1.3)
    return ReferenceSchedule((Task(ref, steps, True, "sinusoid"),), DT)


def test_linear_model_recovers_the_linear_plant():
    p = LinearPlant()
    mdl = linear_model(p, np.zeros(2))
    np.testing.assert_allclose(mdl.A, p.A, atol=1e-8)
    np.testing.assert_allclose(mdl.B, p.B, atol=1e-10)
    np.testing.assert_allclose(mdl.u_hold, p.u_hold_at_0, rtol=1e-8)


def test_reference_dynamics_is_exact_for_a_sinusoid():
    sch = _sinusoid_schedule(400)
    xd = sch.xd_array()
    F = reference_dynamics(xd[:300], np.zeros(4))
    np.testing.assert_allclose(xd[1:300], xd[:299] @ F.T, atol=1e-7)  # the ridge toward I costs ~1e-9


def test_lyapunov_value_equals_the_monte_carlo_return_of_a_linear_policy():
    """The known case: linear plant, linear policy u = u_c - K e, sinusoidal reference. The value from
    the discrete Lyapunov equation must equal the discounted return summed on the plant itself."""
    p = LinearPlant()
    sch = _sinusoid_schedule(4000)
    K = np.hstack([np.diag([60.0, 40.0]), np.diag([12.0, 8.0])])
    u_c = np.array([17.0, 9.0])  # not the holding torque: the value has a linear term in e

    def policy(x, xd):
        return u_c - K @ (x - xd)

    Q, R, gamma = np.eye(4), 1e-3 * np.eye(2), 0.98
    mdl = linear_model(p, np.zeros(2))
    xd = sch.xd_array()
    F = reference_dynamics(xd[:500], np.zeros(4))
    uc, J_e, J_d = policy_linearization(policy, np.zeros(4))
    np.testing.assert_allclose(J_e, -K, atol=1e-7)
    np.testing.assert_allclose(J_d, 0.0, atol=1e-7)
    pv = policy_value(mdl, F, uc, J_e, J_d, Q, R, gamma)
    task = sch.tasks[0]
    rng = np.random.default_rng(0)
    for k in (0, 137, 611):
        x0 = xd[k] + rng.normal(scale=[0.05, 0.05, 0.2, 0.2])
        X = np.concatenate([x0 - xd[k], xd[k]])
        v_mc = mc_return(p, policy, task.reference, k * DT, x0, 2500, Q, R, gamma, DT)
        assert pv.value(X) == pytest.approx(v_mc, rel=1e-6)


def _exact_critic_controller(p, sch, K0=(60.0, 12.0)):
    """A residual LHLController with an affine actor at 0 (its policy is u0 = -K0 e, linear) whose
    quadratic critic holds the exact value of that policy, and the PolicyValue it was set from
    (`stable-critic`: the e-e block learned and the actor's target the critic's greedy control)."""
    cfg = get_preset("stable-critic").replace(**{"Q": (1.0, 1.0, 1.0, 1.0), "R": (1e-3, 1e-3), "gamma": 0.98,
                                         "kp": K0[0], "kd": K0[1], "actor.kind": "affine", "actor.consolidation": False})
    ctrl = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=0)
    mdl = linear_model(p, np.zeros(2))
    F = reference_dynamics(sch.xd_array()[:500], np.zeros(4))
    u_c, J_e, J_d = policy_linearization(lambda x, xd: ctrl.policy(x, xd)[0], np.zeros(4))
    pv = policy_value(mdl, F, u_c, J_e, J_d, np.diag(cfg.Q), np.diag(cfg.R), cfg.gamma)
    # z = [e; x_d - x_p; 1] with x_p = 0 is [X_a; 1]: the critic's P is the value's P
    ctrl.w_c = ctrl.cfeat.from_matrix(pv.P)
    return ctrl, pv, mdl


def test_a_critic_holding_the_true_value_has_the_true_greedy_gain():
    p = LinearPlant()
    sch = _sinusoid_schedule(600)
    ctrl, pv, mdl = _exact_critic_controller(p, sch)
    xd = sch.xd_array()
    x = xd[50] + np.array([0.02, -0.01, 0.1, 0.05])
    u = ctrl.policy(x, xd[50])[0] + np.array([0.3, -0.2])
    x1 = p.A @ x + p.B @ u + p.c
    X = np.concatenate([x - xd[50], xd[50]])
    X1 = np.concatenate([x1 - xd[51], xd[51]])
    assert ctrl.value(X) == pytest.approx(pv.value(X), rel=1e-9)
    np.testing.assert_allclose(critic_gain(ctrl, x, u, X1, mdl.A), pv.gain(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(critic_greedy(ctrl, x, u, X1), pv.greedy(X1, u), rtol=1e-6, atol=1e-6)
    # the true greedy gain of a stable PD's value is a feedback: negative on each joint's own position error
    assert np.all(np.diag(pv.gain()[:, :2]) < 0)


def test_a_critic_with_a_wrong_e_block_is_reported_with_the_wrong_sign():
    """Flip and triple the position-velocity cross terms of the critic's e-e block: the diagnostic's
    critic gain on the position errors turns positive while the true gain stays negative -- and the
    corrupted e-e block is still positive definite, so P_ee > 0 alone does not fix the sign."""
    p = LinearPlant()
    sch = _sinusoid_schedule(600)
    ctrl, pv, mdl = _exact_critic_controller(p, sch)
    P = pv.P.copy()
    P[:2, 2:4] *= -3.0
    P[2:4, :2] *= -3.0
    assert np.all(np.linalg.eigvalsh(P[:4, :4]) > 0)
    ctrl.w_c = ctrl.cfeat.from_matrix(P)
    xd = sch.xd_array()
    x = xd[10].copy()
    u = ctrl.policy(x, xd[10])[0]
    X1 = np.concatenate([p.A @ x + p.B @ u + p.c - xd[11], xd[11]])
    Kc = critic_gain(ctrl, x, u, X1, mdl.A)
    assert np.all(np.diag(Kc[:, :2]) > 0) and np.all(np.diag(pv.gain()[:, :2]) < 0)


def test_diagnoser_on_the_linear_plant_reports_the_true_gain_for_an_exact_critic():
    """The whole Diagnoser in a rollout whose controller does not learn (alpha_u 0, critic learning off:
    no probing noise and learn_only_with_noise): every sample's critic gain equals the true one."""
    p = LinearPlant()
    sch = _sinusoid_schedule(400)
    ctrl, pv, _ = _exact_critic_controller(p, sch)
    cfg = ctrl.config.replace(**{"noise_std": 0.0, "critic.learn_only_with_noise": True, "actor.alpha_u": 0.0,
                                 "actor.learn_window": (0, 400)})
    c2 = LHLController(cfg, n=4, m=2, input_matrix=p.input_matrix, seed=0)
    c2.w_c = ctrl.w_c.copy()
    diag = Diagnoser(sch, LinearPlant(), cfg, points=[(0.0, 0.0)], every=50, every_quarter=20)
    rec = rollout(p, c2, sch, np.array([0.0, 0.0, 0.1, 0.05]), diagnose=diag)
    d = rec.meta["diagnostics"]
    S = d["samples"]
    assert len(S["k"]) >= 8
    np.testing.assert_allclose(S["gain_critic"], S["gain_true"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(S["value_critic"], S["value_true"], rtol=1e-7)
    (op,) = d["operating_points"]
    (detail,) = d["details"]
    assert detail["quarter"] == [300, 400] and detail["n_samples"] >= 5
    assert tuple(op) == OPERATING_POINT_KEYS
    np.testing.assert_allclose(op["holding_torque"], p.u_hold_at_0, rtol=1e-7)
    np.testing.assert_allclose(op["feedforward"], 0.0, atol=1e-12)
    np.testing.assert_allclose(op["greedy_gain_critic"], op["greedy_gain_true"], rtol=1e-5)
    assert op["clipped_fraction"] == 0.0


def test_measure_quarter():
    assert measure_quarter((1000, 2000), 3000) == (1750, 2000)
    assert measure_quarter((), 400) == (300, 400)
    assert measure_quarter((1000, 2000), 300) == (225, 300)  # a task shorter than the window's start


def test_holding_torque_at_the_conflict_points_is_the_arms_gravity():
    """At the suite's A and B the linearisation's holding torque is the model's gravity torque, and
    (A, B) of MuJoCo's sample agree with the analytic arm's linearisation."""
    spec = RunSpec("x", "lifelong-rbf", suite="conflict")
    plant = make_plant(spec)
    A_pt, B_pt = get_suite("conflict").points[:2]
    for q in (A_pt, B_pt):
        mdl = linear_model(plant, q)
        np.testing.assert_allclose(mdl.u_hold, dynamics.gravity_torque(q), rtol=1e-6, atol=1e-6)
        A, B = dynamics.linearize(np.concatenate([q, [0, 0]]), mdl.u_hold)
        np.testing.assert_allclose(mdl.A, A, atol=1e-5)
    np.testing.assert_allclose(linear_model(plant, A_pt).u_hold, [28.5, 9.8], atol=0.05)
    np.testing.assert_allclose(linear_model(plant, B_pt).u_hold, [-9.8, -9.2], atol=0.05)


def test_diagnostic_in_a_short_suite_run_has_every_operating_point_key():
    spec = RunSpec("x", "lifelong-rbf", seed=0, suite="conflict", steps=(300, 300, 300), backend="numpy")
    sch = spec.schedule()
    plant = make_plant(spec)
    ctrl = make_controller(spec, plant, sch)
    diag = Diagnoser(sch, make_plant(spec), ctrl.config, points=get_suite("conflict").points, every=100, every_quarter=25)
    rec = rollout(plant, ctrl, sch, np.array(spec.x0), callback_route=True, diagnose=diag)
    ops = rec.meta["diagnostics"]["operating_points"]
    assert [op["task"] for op in ops] == [0, 1, 2]
    for op in ops:
        for key in ("task", "q", "feedforward", "holding_torque", "greedy_gain_critic", "greedy_gain_true", "clipped_fraction"):
            assert key in op
        assert np.asarray(op["greedy_gain_critic"]).shape == (2, 2)
        assert np.all(np.isfinite(op["greedy_gain_true"]))


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["lifelong-rbf", "lifelong-rbf-d33", "lifelong-rbf-paper-learner"])
def test_the_critic_gain_sign_and_the_feedforward_at_A_and_B(preset):
    """Issue 17's finding, D33's and D34's answers, pinned (the feed-forward test at A and B), on the
    conflict suite, seed 0, tasks 1 and 2 of its protocol (3000 steps each; a short task 3).  The true
    value's greedy gain on the position error is negative at both points.  The paper's learner
    (``-paper-learner``: learned e-e block, greedy target) has a positive critic gain there (a runaway
    target) and a feed-forward more than 10 % beyond the holding torque at both points.  D33's learner
    (``-d33``: the e-e block pinned to u0's value, the target at zero error) has the true sign, its
    feed-forward ends within 10 % of the holding torque at A on each joint, and at B within 50 % (its
    target spreads by the critic's refit; within 10 % on few seeds, docs/deviations.md D33).  D34's
    (``lifelong-rbf``: the target from the observed drift, iterates averaged over the window's last
    quarter) ends within 10 % at both points and clips under 10 % of its last-quarter steps."""
    spec = RunSpec("x", preset, seed=0, suite="conflict", steps=(3000, 3000, 100))
    sch = spec.schedule()
    plant = make_plant(spec)
    ctrl = make_controller(spec, plant, sch)
    diag = Diagnoser(sch, make_plant(spec), ctrl.config, points=get_suite("conflict").points)
    rec = rollout(plant, ctrl, sch, np.array(spec.x0), callback_route=True, diagnose=diag)
    pinned = preset != "lifelong-rbf-paper-learner"
    for op in rec.meta["diagnostics"]["operating_points"][:2]:
        kc, kt = np.diag(np.asarray(op["greedy_gain_critic"])), np.diag(np.asarray(op["greedy_gain_true"]))
        assert np.all(kt < 0)
        assert np.all(kc < 0) if pinned else np.all(kc > 0)
        ff, g = np.asarray(op["feedforward"]), np.asarray(op["holding_torque"])
        if preset == "lifelong-rbf":
            assert np.all(np.abs(ff / g - 1) <= 0.1) and op["clipped_fraction"] < 0.1
        elif pinned:
            assert np.all(np.abs(ff / g - 1) <= (0.1 if op["task"] == 0 else 0.5))
        else:
            assert np.all(ff / g > 1.1)  # beyond the holding torque, whatever its sign


@pytest.mark.parametrize("preset", ["stable", "lifelong-rbf", "paper-hybrid"])
def test_batched_policy_is_the_controllers_policy(preset):
    from lhl_mujoco.runs.diagnostics import _policy_batch, _policy_rows

    ctrl = LHLController(get_preset(preset), n=4, m=2, input_matrix=LinearPlant().input_matrix, seed=3)
    ctrl.W_a = np.random.default_rng(0).normal(size=ctrl.W_a.shape)
    rng = np.random.default_rng(1)
    x, xd = rng.normal(size=(5, 4)), rng.normal(size=(5, 4))
    for k in (0, 10**6):  # paper-hybrid: u0 before u0_steps, the actor after
        ctrl.state.k = k
        rows = [ctrl.policy(a, b)[0] for a, b in zip(x, xd)]
        np.testing.assert_array_equal(_policy_batch(ctrl, x, xd), rows)  # a compiled controller: row by row
        np.testing.assert_allclose(_policy_rows(ctrl, x, xd), rows, rtol=1e-12, atol=1e-12)  # the numpy features' batch


def test_closed_form_critic_gain_equals_central_differences():
    p = LinearPlant()
    sch = _sinusoid_schedule(600)
    ctrl, pv, mdl = _exact_critic_controller(p, sch)
    ctrl.w_c = ctrl.w_c + np.random.default_rng(2).normal(scale=0.05, size=ctrl.w_c.shape)  # any quadratic critic
    xd = sch.xd_array()
    x, u = xd[7] + 0.01, np.array([1.0, -2.0])
    X1 = np.concatenate([p.A @ x + p.B @ u + p.c - xd[8], xd[8]])
    h = 1e-4
    fd = np.column_stack([(critic_greedy(ctrl, x, u, X1 + np.r_[h * mdl.A[:, i], np.zeros(4)])
                           - critic_greedy(ctrl, x, u, X1 - np.r_[h * mdl.A[:, i], np.zeros(4)])) / (2 * h) for i in range(4)])
    np.testing.assert_allclose(critic_gain(ctrl, x, u, X1, mdl.A), fd, rtol=1e-6, atol=1e-6)


def test_window_climb_is_the_end_above_the_lowest_inside_each_tasks_window():
    """Two tasks of 1000 steps, window (200, 800): checkpoints outside it do not count; task 2 shares
    the probe column of task 1 (same_as) and has its own."""
    from types import SimpleNamespace

    from lhl_mujoco.runs.diagnostics import window_climb

    steps = np.arange(0, 2001, 100)
    rms = np.full((steps.size, 2), 0.5)
    rms[steps == 100, 0] = 0.01  # before task 1's window: not its lowest
    rms[(steps >= 200) & (steps <= 800), 0] = [0.30, 0.20, 0.10, 0.12, 0.15, 0.18, 0.25]  # lowest at 400, end 0.25
    rms[(steps >= 1200) & (steps <= 1800), 1] = [0.4, 0.3, 0.2, 0.2, 0.2, 0.2, 0.2]  # no climb
    pr = SimpleNamespace(steps=steps, same_as=np.array([0, 1]), rms=rms)
    c1, c2 = window_climb(pr, [(0, 1000), (1000, 2000)], (200, 800))
    assert c1["climb"] == pytest.approx(0.15) and c1["lowest"] == pytest.approx(0.10) and c1["lowest_at"] == 400
    assert c1["relative"] == pytest.approx(1.5) and c1["checkpoints"] == 7
    assert c2["climb"] == pytest.approx(0.0) and c2["end"] == pytest.approx(0.2)
    assert window_climb(None, [(0, 1000)], (200, 800)) == [None]
    rms[steps == 500, 0] = np.nan  # a diverged probe inside the window: no climb is stated
    assert window_climb(pr, [(0, 1000)], (200, 800)) == [None]


def test_the_climbs_end_is_the_first_checkpoint_after_the_windows_stop():
    """A window whose stop falls between checkpoints (a task of 2400 steps starting at 4800 on a grid of
    250: checkpoints at task-local 1200, 1450, 1700, 1950, then 2200 and the switch at 2400): the end is
    the probe at 2200, the window's own W_a after its iterate average, not the raw iterate at 1950."""
    from types import SimpleNamespace

    from lhl_mujoco.runs.diagnostics import window_climb

    steps = np.array(sorted(set(range(0, 7201, 250)) | {2400, 4800, 7200}))
    rms = np.full((steps.size, 1), 0.5)
    loc = steps - 4800
    for k, v in {1200: 0.043, 1450: 0.058, 1700: 0.055, 1950: 0.061, 2200: 0.041, 2400: 0.041}.items():
        rms[loc == k, 0] = v
    pr = SimpleNamespace(steps=steps, same_as=np.array([0, 0, 0]), rms=rms)
    c = window_climb(pr, [(0, 2400), (2400, 4800), (4800, 7200)], (1000, 2000))[2]
    assert c["end_at"] == 2200 and c["end"] == pytest.approx(0.041) and c["checkpoints"] == 5
    assert c["climb"] == 0.0 and c["lowest"] == pytest.approx(0.041)  # the raw 1950 (0.061) no longer reads as a climb
    rms[loc == 2200, 0] = 0.070  # a window that does leave the error higher still climbs
    c = window_climb(pr, [(0, 2400), (2400, 4800), (4800, 7200)], (1000, 2000))[2]
    assert c["climb"] == pytest.approx(0.070 - 0.043) and c["lowest_at"] == 1200


def test_every_checkpoint_after_the_window_probes_the_windows_own_policy():
    """What the climb's end relies on (D17): after the actor's window no step moves W_a, so every
    checkpoint from the window's stop to the task's end scores the same; the last checkpoint inside the
    window (a raw iterate before the iterate average replaced W_a at the stop) scores otherwise."""
    from lhl_mujoco.runs.diagnostics import window_climb
    from lhl_mujoco.runs.spec import run_spec

    spec = RunSpec("x", "lifelong-rbf", seed=0, suite="conflict", steps=(600, 600, 600), probe_every=100,
                   probe_window=(0, 200), overrides=(("actor.learn_window", (100, 450)),))  # average from 362
    rec = run_spec(spec)
    pr = rec.probes
    for i, ((a, b), c) in enumerate(zip(rec.task_bounds, window_climb(pr, rec.task_bounds, (100, 450)))):
        e = pr.rms[:, int(pr.same_as[i])]
        after = e[(pr.steps >= a + 450) & (pr.steps <= b)]
        assert c["end_at"] == 500 and c["checkpoints"] == 5 and c["end"] == after[0]
        np.testing.assert_array_equal(after, after[0])
        assert e[pr.steps == a + 400][0] != after[0]


def test_the_climb_is_in_a_runs_operating_points():
    """A short suite run with probes and the diagnostic (the actor's window (100, 600) of 600-step
    tasks): each task's entry in operating_points states its climb from the probes inside that window."""
    from lhl_mujoco.runs.spec import run_spec

    spec = RunSpec("x", "lifelong-rbf", seed=0, suite="conflict", steps=(600, 600, 600), probe_every=100,
                   probe_window=(0, 200), diagnose_every=100,
                   overrides=(("actor.learn_window", (100, 600)),))  # average_last 0.25: from step 475
    rec = run_spec(spec)
    assert "climb" in OPERATING_POINT_KEYS
    for op, (a, _b) in zip(rec.meta["diagnostics"]["operating_points"], rec.task_bounds):
        c = op["climb"]
        assert c["checkpoints"] == 6  # task-local 100, 200, ..., 600
        pr = rec.probes
        sel = (pr.steps >= a + 100) & (pr.steps <= a + 600)
        e = pr.rms[sel, int(pr.same_as[op["task"]])]
        assert c["end"] == pytest.approx(e[-1]) and c["lowest"] == pytest.approx(e.min()) and c["climb"] >= 0


def test_the_net_clipped_fraction_tells_a_ramp_from_tracking():
    """A ramp clips one way (net = the clipped fraction); a target swept both ways past the clip, as an
    actor tracking a fast reference sees it, clips as often but nets zero; the norm clip counts directions."""
    from lhl_mujoco.runs.diagnostics import _clipped, clipped_net

    clip = 3.0
    ramp = np.column_stack([np.r_[np.full(78, 3.0), np.full(22, 0.5)], np.full(100, 0.2)])
    sweep = np.column_stack([np.r_[np.tile([3.0, -3.0], 39), np.full(22, 0.5)], np.full(100, -3.0 * 0.5)])
    for ut in (ramp, sweep):
        assert np.mean(_clipped(ut, clip, "elementwise")) == pytest.approx(0.78)
    assert clipped_net(ramp, clip, "elementwise") == pytest.approx(0.78)
    assert clipped_net(sweep, clip, "elementwise") == pytest.approx(0.0)
    down = -ramp[:, ::-1]  # a ramp downward on the other motor
    assert clipped_net(down, clip, "elementwise") == pytest.approx(0.78)
    v = np.tile([[1.8, 2.4]], (10, 1))  # |u~| = 3, direction (0.6, 0.8)
    assert clipped_net(v, clip, "norm") == pytest.approx(0.8)
    assert clipped_net(np.r_[v, -v], clip, "norm") == pytest.approx(0.0)
    assert clipped_net(ramp, np.inf, "elementwise") == 0.0 and clipped_net(np.zeros((0, 2)), clip, "elementwise") is None
    assert clipped_net(sweep, clip, "elementwise") <= np.mean(_clipped(sweep, clip, "elementwise"))


def test_the_net_clips_of_a_run_are_its_recorded_u_tilde_over_the_quarter_and_the_windows_last_three_quarters():
    """Each task's clipped_net_fraction nets the recorded u~ of its measurement quarter, and
    clipped_net_fraction_window that of the window's last three quarters (actor window (100, 500) of 600-step
    tasks: quarter [400, 500), window span [200, 500))."""
    from lhl_mujoco.runs.diagnostics import clipped_net
    from lhl_mujoco.runs.spec import run_spec

    spec = RunSpec("x", "lifelong-rbf", seed=0, suite="conflict", steps=(600, 600, 600), diagnose_every=100,
                   overrides=(("actor.learn_window", (100, 500)),))
    rec = run_spec(spec)
    ac = spec.config().actor
    for op, (a, _b) in zip(rec.meta["diagnostics"]["operating_points"], rec.task_bounds):
        q = rec.u_tilde[a + 400:a + 500]
        w = rec.u_tilde[a + 200:a + 500]
        assert op["clipped_net_fraction"] == pytest.approx(clipped_net(q, ac.error_clip, ac.error_clip_mode))
        assert op["clipped_net_fraction_window"] == pytest.approx(clipped_net(w, ac.error_clip, ac.error_clip_mode))
        assert 0.0 <= op["clipped_net_fraction"] <= op["clipped_fraction"] + 1e-12
    assert any(op["clipped_net_fraction_window"] != op["clipped_net_fraction"] for op in rec.meta["diagnostics"]["operating_points"])
