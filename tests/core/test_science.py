"""Pins of the science (issue 5) on short, exactly checkable cases."""
import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from lhl_mujoco.core import laws
from lhl_mujoco.core.consolidation import OnlineEWC
from lhl_mujoco.core.networks import QuadraticFeatures
from lhl_mujoco.core.replay import ReplaySums
from lhl_mujoco.runs.baselines import arm_linearization, augmented_linear_model, discounted_lq
from lhl_mujoco.runs.schedule import paper_reference

GAMMA = 0.99
Q = np.eye(4)
R = 1e-4 * np.eye(2)


@pytest.fixture(scope="module")
def linear_arm():
    A, B, c = arm_linearization()
    Phi, phi0 = paper_reference(1.0).transition(0.01)
    Az, Bz = augmented_linear_model(A, B, c, Phi, phi0)
    Qz = np.zeros((9, 9))
    Qz[:4, :4] = Q
    return Az, Bz, Qz


def test_lq_tracker_matches_the_issue_numbers(linear_arm):
    """Context row: discounted LQ at gamma 0.99, R 1e-4 has Kp ~ 48 and gravity feed-forward ~ 28.5 / 9.4."""
    Az, Bz, Qz = linear_arm
    P, K = discounted_lq(Az, Bz, Qz, R, GAMMA)
    assert K[0, 0] == pytest.approx(48.3, abs=0.5)
    assert -K[:, -1] == pytest.approx([28.5, 9.4], abs=0.2)


def test_lspe_critic_recovers_the_exact_value_of_a_fixed_linear_policy(linear_arm):
    """On the linearised arm, the quadratic critic with the LSPE law converges to the discounted
    value of u = -K Z (Lyapunov equation, scipy) -- the value is exactly representable."""
    Az, Bz, Qz = linear_arm
    K = np.zeros((2, 9))
    K[:, :4] = [[100, 0, 20, 0], [0, 100, 0, 20]]  # u0 ...
    K[:, -1] = [-29.4, -9.8]  # ... plus the gravity feed-forward at rest
    Acl = Az - Bz @ K
    P_true = solve_discrete_lyapunov(np.sqrt(GAMMA) * Acl.T, Qz + K.T @ R @ K)
    rng = np.random.default_rng(0)
    feat = QuadraticFeatures(8)
    sums = ReplaySums(feat.dim, rho=0.9999)
    for _ in range(3000):
        Z = np.r_[rng.normal(scale=0.3, size=4), rng.normal(size=4), 1.0]
        Z1 = Acl @ Z
        u = -K @ Z
        L = Z[:4] @ Q @ Z[:4] + u @ R @ u
        phi, phi1 = feat(Z[:8]), feat(Z1[:8])
        sums.add(phi, GAMMA * phi1 - phi, L)
    chol = np.linalg.cholesky(sums.Sff).T  # the upper factor R, R^T R = S_phiphi
    w = np.zeros(feat.dim)
    for _ in range(3000):
        w, step = laws.lspe_step(w, chol, sums.SfL, sums.Sfd, 1.0)
        if step @ step < 1e-24:
            break
    P = feat.to_matrix(w)
    assert np.abs(P - P_true).max() < 1e-6 * np.abs(P_true).max()


def test_implicit_u_star_equals_the_lq_greedy_action(linear_arm):
    """With the optimal quadratic value, the implicit stationarity solution at the measured
    next state equals the LQ action -K Z, whatever control was applied."""
    Az, Bz, Qz = linear_arm
    P, K = discounted_lq(Az, Bz, Qz, R, GAMMA)
    rng = np.random.default_rng(1)
    for _ in range(10):
        Z = np.r_[rng.normal(scale=0.3, size=4), rng.normal(size=4), 1.0]
        u_app = rng.normal(scale=20.0, size=2)
        X_next = (Az @ Z + Bz @ u_app)[:8]
        u, ok = laws.greedy_control_implicit_quadratic(P, X_next, Bz[:8], u_app, R, GAMMA)
        assert ok
        assert np.allclose(u, -K @ Z, rtol=1e-8, atol=1e-8)
    # the literal eq (10) at the measured next state is not that action (it ignores the
    # dependence of X_a(k+1) on u): this is why the implicit form exists (D15)
    u10 = laws.greedy_control(Bz[:8], 2.0 * (P[:8, :8] @ X_next + P[:8, 8]), np.linalg.inv(R), GAMMA)
    assert not np.allclose(u10, -K @ Z, rtol=0.1)


def test_consolidation_keeps_the_actor_feed_forward_through_a_switch():
    """Task 1 teaches a feed-forward; after the switch transient targets pull it away.  With the
    actor consolidation (D18) it stays near the task-1 value; without it, it is lost."""
    rng = np.random.default_rng(2)
    phi = lambda: np.r_[0.5 + 0.02 * rng.normal(size=19), 1.0]
    ff_true = np.array([29.4, 9.8])

    def run(lam):
        W = np.zeros((20, 2))
        ewc = OnlineEWC([W.shape], True, lam)
        for _ in range(3000):  # task 1: targets around the true feed-forward
            p = phi()
            ewc.observe([p])
            ut = laws.actor_error(p @ W, ff_true + rng.normal(size=2), clip=3.0)
            W = laws.actor_output_step(W, p, ut, 0.05)
        ewc.consolidate([W])
        before = phi() @ W
        for _ in range(1000):  # task 2: transients ask for far less torque
            p = phi()
            ut = laws.actor_error(p @ W, ff_true - 25.0 + rng.normal(size=2), clip=3.0)
            W = laws.actor_output_step(W, p, ut, 0.05)
            if lam > 0:
                W = laws.actor_consolidation_proximal(W, ewc.fisher[0], ewc.anchors[0], 0.05 * lam)
        return before, phi() @ W

    b0, a0 = run(0.0)
    b1, a1 = run(10.0)
    assert np.allclose(b0, ff_true, atol=1.0) and np.allclose(b1, ff_true, atol=1.0)
    assert np.all(np.abs(a0 - ff_true) > 15.0)  # forgotten
    assert np.all(np.abs(a1 - ff_true) < 0.5 * np.abs(a0 - ff_true))  # kept


def test_stable_critic_norm_clip_learns_gravity_on_the_mujoco_arm():
    """Issue 13 (D16, docs/science-notes.md rounds 5 and 7): on the MuJoCo arm, task 1 of the
    paper's schedule, the critic-driven `stable-critic` (`stable` before D40: norm clip of u~, delta
    1e-5, rho 0.98, eta 0.75, the actor trained toward the critic's greedy control) reaches a mean
    noise-free tail over seeds 0-2 within twice the LQ tracker's 0.018, every seed under 0.06 (the
    worst of 20 seeds measured: 0.058), and a feed-forward whose mean over the seeds is within 15 %
    of gravity at rest on both joints (seeds 0-2 measured: tails 0.027, 0.010, 0.042; ff (26.9,
    10.4), (28.6, 10.1), (26.2, 7.1) N m; over 20 seeds the mean is -5.8 % / +10.0 %).  The same
    preset with the elementwise clip has over twice the tail and a worse joint-2 feed-forward."""
    from lhl_mujoco.plants.dynamics import gravity_torque
    from lhl_mujoco.runs.spec import RunSpec, run_spec

    g = gravity_torque(np.zeros(2))
    tails, ffs, ffs_elementwise = [], [], []
    for seed in (0, 1, 2):
        res = {}
        for mode in ("norm", "elementwise"):
            r = run_spec(RunSpec(label=mode, controller="stable-critic", seed=seed, steps=(3000,),
                                 overrides=(("actor.error_clip_mode", mode),)))
            assert r.diverged_at is None
            tail = float(np.sqrt(np.mean(np.sum(r.e[:-1][-1000:] ** 2, 1))))
            res[mode] = tail, np.asarray(r.meta["final_feedforward"])
        tail, ff = res["norm"]
        tails.append(tail)
        ffs.append(ff)
        ffs_elementwise.append(res["elementwise"][1])
        assert tail < 0.06, (seed, tail)
        assert res["elementwise"][0] > 2 * tail
    assert np.mean(tails) < 0.036, tails
    ff, ff_el = np.mean(ffs, axis=0), np.mean(ffs_elementwise, axis=0)
    assert np.all(np.abs(ff - g) < 0.15 * g), ff
    assert abs(ff_el[1] - g[1]) > abs(ff[1] - g[1]), (ff_el, ff)
