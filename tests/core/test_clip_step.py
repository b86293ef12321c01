"""Science-notes round 15: the clip of D16 on the actor's whole step (``actor.error_clip_on = 'step'``), by hand and
across the two backends."""
import numpy as np
import pytest

from lhl_mujoco.core import laws
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import PRESETS
from lhl_mujoco.plants.plant import AnalyticPlant


def _old_law(W, phi, u_hat, u_star, alpha, clip, mode, grad):
    """D16 as it is: u~ clipped, then the explicit penalty added uncapped."""
    ut = laws.actor_error(u_hat, u_star, clip, mode)
    return laws.actor_output_step(W, phi, ut, alpha, grad)


def test_by_hand_the_penalty_cannot_out_pull_a_clipped_data_term():
    # phi = e1: phi'phi = 1, so (29) moves W[0] by -alpha u~ / 2; the cap is alpha clip |phi| / 2 = 0.15
    W = np.zeros((2, 2))
    phi = np.array([1.0, 0.0])
    u_hat, u_star = np.zeros(2), np.array([-10.0, 0.0])  # u~ = (10, 0): beyond the clip 3
    alpha, clip = 0.1, 3.0
    pull_back = np.zeros((2, 2))
    pull_back[0, 0] = -4.0  # lambda F (W - W*) with W* = 4 e1 e1': the penalty pulls W[0, 0] up by alpha 4 = 0.4
    # D16: the data step is capped at -0.15, the penalty's +0.4 is not: the step goes the penalty's way
    old = _old_law(W, phi, u_hat, u_star, alpha, clip, "norm", pull_back)
    assert old[0, 0] == pytest.approx(-0.15 + 0.4)
    # the capped sum: (29) with the unclipped u~ (-0.5) plus the penalty (+0.4) = -0.1, inside the cap: the data wins
    new = laws.actor_step_capped(W, phi, u_hat, u_star, alpha, clip, "norm", pull_back)
    assert new[0, 0] == pytest.approx(-0.1)
    assert np.count_nonzero(new) == 1
    # the penalty with the data: -0.5 - 0.4 = -0.9, capped to the bound 0.15 (D16 would move -0.55)
    new = laws.actor_step_capped(W, phi, u_hat, u_star, alpha, clip, "norm", -pull_back)
    assert new[0, 0] == pytest.approx(-0.15)
    assert _old_law(W, phi, u_hat, u_star, alpha, clip, "norm", -pull_back)[0, 0] == pytest.approx(-0.55)


@pytest.mark.parametrize("mode", ["norm", "elementwise"])
def test_without_a_consolidation_step_it_is_the_clip_of_d16(mode):
    rng = np.random.default_rng(1)
    for _ in range(20):
        W = rng.normal(size=(5, 2))
        phi = rng.normal(size=5)
        u_hat, u_star = rng.normal(size=2) * 5, rng.normal(size=2) * 5
        old = _old_law(W, phi, u_hat, u_star, 0.1, 2.0, mode, None)
        new = laws.actor_step_capped(W, phi, u_hat, u_star, 0.1, 2.0, mode)
        np.testing.assert_allclose(new, old, rtol=1e-12, atol=1e-14)


def test_elementwise_caps_each_motors_column():
    W = np.zeros((1, 2))
    phi = np.array([1.0])  # bound = 0.1 * 3 * 1 / 2 = 0.15 per column
    grad = np.array([[-2.0, 1.0]])  # penalty steps +0.2 on motor 1, -0.1 on motor 2
    new = laws.actor_step_capped(W, phi, np.zeros(2), np.array([-10.0, -1.0]), 0.1, 3.0, "elementwise", grad)
    # motor 1: -0.5 + 0.2 = -0.3, capped to -0.15; motor 2: -0.05 - 0.1 = -0.15, at the cap
    np.testing.assert_allclose(new, [[-0.15, -0.15]])


def test_proximal_form_caps_the_step_after_the_proximal_solve():
    W = np.zeros((1, 1))
    phi = np.array([1.0])
    F, W_star = np.array([[1.0]]), np.array([[5.0]])
    # (29) unclipped: -0.1 * 10 / 2 = -0.5; proximal with alpha_lambda 1: (W' + 5) / 2 = 2.25; step +2.25, capped to 0.15
    new = laws.actor_step_capped(W, phi, np.zeros(1), np.array([-10.0]), 0.1, 3.0, "norm", F=F, W_star=W_star,
                                 alpha_lambda=1.0)
    np.testing.assert_allclose(new, [[0.15]])


def test_the_anchored_fixed_point_is_the_unclipped_one():
    """One feature, target t = 30, anchor W* = 0, lambda F = 0.1: the anchored law's fixed point is
    (t / 2 + lambda F W*) / (1 / 2 + lambda F) = 25 (|W - t| = 5 > clip 3).  D16's clipped data term
    balances the penalty at 15 instead (clip / 2 = lambda F W); the capped sum reaches 25."""
    phi = np.array([1.0])
    t = np.array([30.0])

    def run(step):
        W = np.zeros((1, 1))
        for _ in range(4000):
            W = step(W)
        return W[0, 0]

    old = run(lambda W: _old_law(W, phi, W[0], t, 0.05, 3.0, "norm", 0.1 * W))
    new = run(lambda W: laws.actor_step_capped(W, phi, W[0], t, 0.05, 3.0, "norm", 0.1 * W))
    assert old == pytest.approx(15.0, rel=1e-6)
    assert new == pytest.approx(25.0, rel=1e-6)


def test_config_default_and_the_research_families():
    assert PRESETS["lifelong-cl"].actor.error_clip_on == "error"
    for name in ("lifelong-cl-clip-step", "lifelong-cl-clip-step-just-left", "lifelong-rbf-clip-step"):
        assert PRESETS[name].actor.error_clip_on == "step"
    # each research row differs from its family's row only in the option
    for row in ("", "-no-lhl", "-hybrid-only", "-just-left", "-rehearsal"):
        a = PRESETS[f"lifelong-cl{row}"]
        b = PRESETS[f"lifelong-cl-clip-step{row}"].replace(name=a.name, **{"actor.error_clip_on": "error"})
        assert a == b, row


@pytest.mark.parametrize("name", ["lifelong-cl-clip-step", "lifelong-rbf-clip-step"])
def test_compiled_step_matches_the_reference_with_consolidation_active(name):
    """Random transitions through both backends across two task switches (the anchor active after the
    first, the actor in its window): per step, from the reference's state, the same weights (on random
    data the critic passes divergence_weights after 50-65 steps, so the run is kept short)."""
    cfg = PRESETS[name].replace(**{"critic.lspe_delta": 1e-3, "critic.replay_rho": 0.995})
    c0 = LHLController(cfg, AnalyticPlant(), 3, backend="numpy")
    c1 = LHLController(cfg, AnalyticPlant(), 3, backend="numba")
    assert c1.backend == "numba"
    rng = np.random.default_rng(7)
    capped = 0
    for k in range(36):
        if k in (12, 24):
            for c in (c0, c1):
                c.task_switch()
                c.task_k = cfg.actor.learn_window[0]
        c1.load_state_dict(c0.state_dict())
        x, xd, x1, xd1 = (rng.uniform(-1, 1, 4) for _ in range(4))
        u = rng.uniform(-3, 3, 2)
        W_before = np.array(c0.W_a)
        c0.act(x, xd)
        d0 = c0.learn(x, xd, u, x1, xd1)
        c1.act(x, xd)
        d1 = c1.learn(x, xd, u, x1, xd1)
        np.testing.assert_allclose(d1["u_tilde"], d0["u_tilde"], rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(c1.W_a, c0.W_a, rtol=1e-9, atol=1e-12)
        if k > 12:
            phi = c0.afeat(c0.augmented(x, xd))
            bound = cfg.actor.alpha_u * cfg.actor.error_clip * np.linalg.norm(phi) / (phi @ phi + 1)
            step = np.linalg.norm(np.asarray(c0.W_a) - W_before)
            assert step <= bound * (1 + 1e-9)
            capped += step >= bound * (1 - 1e-9)
    assert capped > 0  # the cap did act on these random targets


def test_anchored_window_solve_by_hand():
    """One feature (phi = 1, weight 1/2), targets 30 on every sample, anchor W* = 0, lambda F = 0.1: the
    fixed point of (29) + D18 is (1/2 30) / (1/2 + 0.1) = 25, the same as iterating the unclipped law."""
    Phi = np.ones((50, 1))
    T = np.full((50, 1), 30.0)
    W = laws.anchored_window_solve(Phi, T, np.array([[1.0]]), np.zeros((1, 1)), 0.1)
    assert W[0, 0] == pytest.approx(25.0)
    # two features, two motors, against numpy's solve of the weighted normal equations
    rng = np.random.default_rng(2)
    Phi = rng.normal(size=(40, 3))
    T = rng.normal(size=(40, 2))
    F = np.diag([1.0, 0.0, 2.0])
    Ws = rng.normal(size=(3, 2))
    w = 1.0 / (np.sum(Phi * Phi, axis=1) + 1.0)
    A = (Phi * w[:, None]).T @ Phi / 40 + 0.5 * F
    b = (Phi * w[:, None]).T @ T / 40 + 0.5 * F @ Ws
    np.testing.assert_allclose(laws.anchored_window_solve(Phi, T, F, Ws, 0.5), np.linalg.solve(A, b), rtol=1e-10)
    with pytest.raises(np.linalg.LinAlgError):  # a direction neither the window nor the anchor sees
        laws.anchored_window_solve(np.c_[Phi[:, :2], np.zeros(40)], T, np.diag([1.0, 1.0, 0.0]), Ws, 0.5)
    # with the ridge that direction keeps the iterate's value, the others are (nearly) the unridged solve
    W_it = rng.normal(size=(3, 2))
    Wr = laws.anchored_window_solve(np.c_[Phi[:, :2], np.zeros(40)], T, np.diag([1.0, 1.0, 0.0]), Ws, 0.5, 1e-6, W_it)
    np.testing.assert_allclose(Wr[2], W_it[2], rtol=1e-12)
    P2 = Phi[:, :2]
    w2 = 1.0 / (np.sum(P2 * P2, axis=1) + 1.0)
    A2 = (P2 * w2[:, None]).T @ P2 / 40 + 0.5 * np.eye(2)
    b2 = (P2 * w2[:, None]).T @ T / 40 + 0.5 * Ws[:2]
    np.testing.assert_allclose(Wr[:2], np.linalg.solve(A2, b2), rtol=1e-5)


def _window_run(cfg, backend, steps=(60, 60)):
    """Two tasks of random transitions with a 40-step window from task step 10: the anchor active in the second."""
    cfg = cfg.replace(**{"critic.lspe_delta": 1e-3, "critic.replay_rho": 0.995, "actor.learn_window": (10, 50),
                         "actor.average_last": 0.25})
    c = LHLController(cfg, AnalyticPlant(), 3, backend=backend)
    rng = np.random.default_rng(5)
    out = []
    for t, n in enumerate(steps):
        if t:
            c.task_switch()
        for _ in range(n):
            x, xd, x1, xd1 = (rng.uniform(-0.3, 0.3, 4) for _ in range(4))
            c.act(x, xd)
            c.learn(x, xd, rng.uniform(-3, 3, 2), x1, xd1)
            out.append(np.array(c.W_a))
    return c, out


def test_window_solve_sets_the_anchored_fixed_point_and_matches_across_backends():
    cfg = PRESETS["lifelong-cl-window-solve"]
    c0, W0 = _window_run(cfg, "numpy")
    c1, W1 = _window_run(cfg, "numba")
    for a, b in zip(W0, W1):
        np.testing.assert_allclose(b, a, rtol=1e-7, atol=1e-9)
    plain, Wp = _window_run(PRESETS["lifelong-cl"], "numpy")
    # task 1 (no anchor yet): the same weights as without the option; task 2's window end: a different W_a
    np.testing.assert_array_equal(W0[59], Wp[59])
    assert not np.allclose(W0[60 + 49], Wp[60 + 49])
    np.testing.assert_array_equal(W0[60 + 48], Wp[60 + 48])  # inside the window: the same iterates
