"""critic.ee_block 'u0' (D33): the LSPE sums, the preconditioner's factor and the passes run over the
p_free features that are not pinned (core/step.py ``critic_free_features``, ``lspe_critic``).

The pinned features' rows and columns are zero in the full-size sums, so the fit over the free ones
has the same iterates: the weights agree with the full-size layout (``step.COMPRESS_PINNED = False``)
to round-off on both backends, a checkpoint written in either layout continues in the other, and one
with a nonzero pinned entry is refused in one line.
"""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.core import step
from lhl_mujoco.core.continual import wrap
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import PRESETS
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.plant import AnalyticPlant
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_schedule

#: a pinned learner: stable (D40: D33's pinned block and D34's target)
PINNED = PRESETS["stable"]


def _controller(cfg, backend, compress, plant=None, seed=0):
    old = step.COMPRESS_PINNED
    step.COMPRESS_PINNED = compress
    try:
        return LHLController(cfg, plant or AnalyticPlant(), seed, backend=backend)
    finally:
        step.COMPRESS_PINNED = old


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


def test_the_pinned_preset_fits_fewer_features():
    assert PINNED.critic.ee_block == "u0" and PINNED.critic.law == "lspe"
    c = _controller(PINNED, "numpy", True)
    full = _controller(PINNED, "numpy", False)
    p, n = c.cfeat.dim, c.n
    ee = np.flatnonzero((c.cfeat.iu[0] < n) & (c.cfeat.iu[1] < n))
    assert c.state.sums.full_dim == p and c.state.sums.dim == p - ee.size > 0
    assert c.state.sums.Sff.shape == (p - ee.size,) * 2 and full.state.sums.Sff.shape == (p, p)
    assert not np.isin(c.state.sums.free, ee).any() and np.array_equal(c.state.sums.pinned, ee)
    # without the pinned block nothing changes
    plain = _controller(PRESETS["stable"].replace(**{"critic.ee_block": "learned"}), "numpy", True)
    assert plain.state.sums.dim == plain.cfeat.dim


@pytest.mark.parametrize("name", ["stable", "lifelong-cl"])
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_closed_loop_free_features_match_the_full_layout(backend, name):
    """A closed loop of a pinned preset (analytic arm, two switches, the actor learning in task 1; lifelong-cl
    with critic consolidation from the first switch on, so its Fisher enters the factor and the steps):
    the free layout and the full one give the same weights, controls and traces to round-off."""
    cfg = PRESETS[name]
    assert cfg.critic.ee_block == "u0" and cfg.critic.ewc == (name == "lifelong-cl")
    w = cfg.actor.learn_window
    if w and w[0] == 1000:  # the actor learns in task 1 (as tests/backends/test_fast.py's closed loop of every preset)
        cfg = cfg.replace(**{"actor.learn_window": (400, w[1])})
    sched = paper_schedule((600, 100, 100))
    recs, ctrls = [], []
    for compress in (False, True):
        plant = AnalyticPlant()
        ctrls.append(wrap(_controller(cfg, backend, compress, plant)))
        recs.append(rollout(plant, ctrls[-1], sched))
    a, b = recs
    assert a.diverged_at is None and b.diverged_at is None
    ca, cb = (getattr(c, "controller", c) for c in ctrls)
    assert _rel(ca.w_c, cb.w_c) <= 1e-9, _rel(ca.w_c, cb.w_c)
    assert _rel(ca.W_a, cb.W_a) <= 1e-9
    for key in ("x", "u", "td", "critic_norm", "actor_norm", "replay_rank", "replay_sigma_min"):
        assert _rel(getattr(a, key), getattr(b, key)) <= 1e-9, key
    assert np.array_equal(a.inner_iterations, b.inner_iterations)
    # the sums agree on the free block and the full layout's pinned rows are zero
    sa, sb = ca.state.sums, cb.state.sums
    f = sb.free
    assert _rel(sa.S_phiphi()[np.ix_(f, f)], sb.S_phiphi()) <= 1e-12
    assert np.all(sa.Sfd[sb.pinned] == 0.0) and np.all(sa.Sfd[:, sb.pinned] == 0.0)


def _feed(ctrl, data):
    for x, xd, x1, xd1, u in data:
        ctrl.act(x, xd)
        ctrl.learn(x, xd, u, x1, xd1)


def _data(k):
    rng = np.random.default_rng(1)
    return [tuple(rng.uniform(-1, 1, 4) for _ in range(4)) + (rng.uniform(-2, 2, 2),) for _ in range(k)]


@pytest.mark.parametrize("write, read", [(False, True), (True, False), (True, True)])
def test_checkpoints_cross_the_layouts(tmp_path, write, read):
    """A state written by the full layout (as every checkpoint before the free layout was) continues in
    the free one as the full one would continue it, and the other way round."""
    cfg = PINNED.replace(**{"critic.lspe_delta": 1e-3, "critic.replay_rho": 0.995, "critic.lspe_eta": 0.5})
    data = _data(40)
    plant = AnalyticPlant()
    a = _controller(cfg, "numpy", write, plant, seed=2)
    _feed(a, data[:20])
    path = a.save(tmp_path / "a.npz")
    old = step.COMPRESS_PINNED
    step.COMPRESS_PINNED = read
    try:
        b = LHLController.load(path, plant, backend="numpy")
    finally:
        step.COMPRESS_PINNED = old
    assert b.state.sums.dim == (b.cfeat.dim - b.state.sums.pinned.size)
    _feed(a, data[20:])
    _feed(b, data[20:])
    assert _rel(a.w_c, b.w_c) <= 1e-9
    sa, sb = a.state_dict(), b.state_dict()
    for k in ("sums/Sff", "sums/Sfd", "sums/SfL", "sums/chol"):
        assert sa[k].shape == sb[k].shape == ((a.cfeat.dim,) * (1 if k == "sums/SfL" else 2))
        assert _rel(sa[k], sb[k]) <= 1e-9, k


def test_a_checkpoint_with_a_nonzero_pinned_entry_is_refused(tmp_path):
    plant = AnalyticPlant()
    a = _controller(PINNED, "numpy", True, plant)
    _feed(a, _data(5))
    s = a.state_dict()
    f = a.state.sums.pinned[0]
    s["sums/Sfd"] = s["sums/Sfd"].copy()
    s["sums/Sfd"][f, 0] = 1.0
    b = _controller(PINNED, "numpy", True, plant)
    with pytest.raises(ConfigError, match=r"sums/Sfd is nonzero in a pinned e-e feature's row") as e:
        b.load_state_dict(s)
    assert "\n" not in str(e.value)


def test_free_features_of_the_quadratic_block():
    iu0 = np.array([0, 0, 1, 0, 1, 2, 4])
    iu1 = np.array([0, 1, 1, 2, 2, 2, 4])
    ee, free = step.critic_free_features(iu0, iu1, 2, 7, True, compress=True)
    assert ee.tolist() == [0, 1, 2] and free.tolist() == [3, 4, 5, 6]
    ee, free = step.critic_free_features(iu0, iu1, 2, 7, True, compress=False)
    assert ee.tolist() == [0, 1, 2] and free.tolist() == list(range(7))
    ee, free = step.critic_free_features(iu0, iu1, 2, 7, False)
    assert ee.size == 0 and free.tolist() == list(range(7))
    # features after the quadratic block (RBF / trigonometric) are fitted
    ee, free = step.critic_free_features(iu0, iu1, 2, 10, True)
    assert ee.tolist() == [0, 1, 2] and free.tolist() == [3, 4, 5, 6, 7, 8, 9]


@pytest.mark.parametrize("features", sorted({c.critic.features for c in PRESETS.values() if c.critic.ee_block == "u0"}))
def test_every_pinned_critic_fits_every_unpinned_feature(features):
    """Each critic feature map a pinned preset uses: the free features are all p but the e-e monomials."""
    cfg = next(c for c in PRESETS.values() if c.critic.ee_block == "u0" and c.critic.features == features)
    c = _controller(cfg, "numpy", True)
    p, n, s = c.cfeat.dim, c.n, c.state.sums
    ee = np.flatnonzero((c.cfeat.iu[0] < n) & (c.cfeat.iu[1] < n))
    assert s.full_dim == p and np.array_equal(s.pinned, ee) and s.dim == p - ee.size
    assert np.array_equal(np.union1d(s.free, s.pinned), np.arange(p))
