import numpy as np
import pytest

from lhl_mujoco.core.replay import ReplayBuffer, ReplaySums


def test_admits_only_linearly_independent_samples():
    buf = ReplayBuffer(capacity=5, dim=2, tolerance=0.05)
    e = np.eye(3)
    stack = np.zeros((0, 3))
    assert buf.offer(np.zeros(2), np.ones(2), 1.0, e[0], stack)
    stack = e[:1]
    assert not buf.offer(np.zeros(2), np.ones(2), 1.0, 2 * e[0], stack)  # parallel: rejected
    assert buf.offer(np.zeros(2), np.ones(2), 1.0, e[1], stack)
    assert buf.size == 2 and buf.admitted == 2


def test_capacity_replaces_the_oldest():
    buf = ReplayBuffer(capacity=2, dim=1, tolerance=0.0)
    for i in range(3):
        buf.offer(np.array([i]), np.array([i]), float(i), np.array([1.0, float(i)]), np.zeros((0, 2)))
    Xp, _, L = buf.samples()
    assert buf.size == 2 and sorted(L.tolist()) == [1.0, 2.0]


def test_rank_check_of_psi():
    rank, smin = ReplayBuffer.rank_check(np.eye(3))
    assert rank == 3 and smin == pytest.approx(0.5)  # each column normalised by (|dphi|^2 + 1) = 2
    rank, smin = ReplayBuffer.rank_check(np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    assert rank == 2 and smin == 0.0
    assert ReplayBuffer.rank_check(np.zeros((0, 3))) == (0, 0.0)


def test_sums_forget_and_rho_zero_keeps_only_the_last_sample():
    s = ReplaySums(2, rho=0.5)
    s.add(np.array([1.0, 0.0]), np.array([0.0, 1.0]), 2.0)
    s.add(np.array([0.0, 1.0]), np.array([1.0, 0.0]), 1.0)
    assert np.allclose(s.Sff, np.diag([0.5, 1.0]))
    assert np.allclose(s.SfL, [1.0, 1.0])
    assert s.n_eff == pytest.approx(1.5)
    z = ReplaySums(2, rho=0.0)
    z.add(np.array([1.0, 0.0]), np.zeros(2), 2.0)
    z.add(np.array([0.0, 1.0]), np.zeros(2), 1.0)
    assert np.allclose(z.Sff, np.diag([0.0, 1.0]))


@pytest.mark.parametrize("kw,msg", [({"capacity": 0, "dim": 2}, "capacity"), ({"capacity": 3, "dim": 2, "tolerance": -1}, "tolerance")])
def test_bad_buffer_config(kw, msg):
    with pytest.raises(ValueError, match=msg):
        ReplayBuffer(**kw)
    with pytest.raises(ValueError, match="rho"):
        ReplaySums(2, rho=1.0)
