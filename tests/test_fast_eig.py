"""lhl_mujoco/backends/fast_eig.py (eigvalsh_inplace) against np.linalg.eigvalsh (LAPACK dsyevd).

No timing assertions here: ``python -m lhl_mujoco.backends.fast_eig`` prints the timings."""
import numpy as np
import pytest

from lhl_mujoco.backends.fast_eig import _sweep_fast, _sweep_pwk, eig_work_size, eigvalsh_inplace

RTOL = 1e-13       # |lambda - lambda_lapack| <= RTOL * max |lambda| (absolute accuracy ~ eps ||A||)


def ours(A):
    """(info, eigenvalues) of eigvalsh_inplace on a copy of A, through fresh output / scratch."""
    p = A.shape[0]
    w = np.full(p, np.nan)
    work = np.full(eig_work_size(p), np.nan)      # the scratch content must not matter
    info = eigvalsh_inplace(np.ascontiguousarray(A, dtype=np.float64), w, work)
    return info, w


def check(A, rtol=RTOL):
    info, w = ours(A)
    assert info == 0
    ref = np.linalg.eigvalsh(A)
    scale = max(np.max(np.abs(ref)), np.finfo(float).tiny)
    err = np.max(np.abs(w - ref)) / scale if A.shape[0] else 0.0
    assert np.all(np.diff(w) >= 0)
    assert err <= rtol, err
    return w, ref, err


def rank(ev, rtol=1e-8):
    return int(np.sum(ev > rtol * max(ev[-1], 1e-300)))


@pytest.mark.parametrize("p", [1, 2, 3, 5, 17, 45, 60])
def test_random_symmetric_indefinite(p):
    rng = np.random.default_rng(100 + p)
    for _ in range(5):
        X = rng.standard_normal((p, p))
        check(X + X.T)


@pytest.mark.parametrize("r", [10, 28])
def test_rank_deficient_psd(r):
    rng = np.random.default_rng(r)
    for _ in range(5):
        Y = rng.standard_normal((45, r))
        w, ref, err = check(Y @ Y.T, rtol=1e-12)
        assert rank(w) == rank(ref) == r


def test_only_lower_triangle_is_read_and_A_is_kept():
    rng = np.random.default_rng(7)
    X = rng.standard_normal((45, 45))
    A = X + X.T
    B = np.tril(A) + np.triu(np.full_like(A, np.nan), 1)   # garbage (NaN) above the diagonal
    keep = B.copy()
    p = 45
    w = np.empty(p)
    work = np.empty(eig_work_size(p))
    assert eigvalsh_inplace(B, w, work) == 0
    assert np.array_equal(B, keep, equal_nan=True)
    assert np.max(np.abs(w - np.linalg.eigvalsh(A))) <= RTOL * np.max(np.abs(w))


def test_diagonal_zero_identity_and_tiny_sizes():
    rng = np.random.default_rng(3)
    d = rng.standard_normal(45)
    info, w = ours(np.diag(d))
    assert info == 0 and np.array_equal(w, np.sort(d))     # already diagonal: exact
    info, w = ours(np.zeros((45, 45)))
    assert info == 0 and np.array_equal(w, np.zeros(45))
    check(np.eye(17))
    info, w = ours(np.array([[-3.5]]))
    assert info == 0 and w[0] == -3.5
    check(np.array([[2.0, 1.0], [1.0, 2.0]]))
    check(np.array([[0.0, 1.0], [1.0, 0.0]]))
    assert eigvalsh_inplace(np.zeros((0, 0)), np.empty(0), np.empty(eig_work_size(0))) == 0


def test_repeated_eigenvalues():
    rng = np.random.default_rng(11)
    Q, _ = np.linalg.qr(rng.standard_normal((45, 45)))
    lam = np.repeat([-2.0, 0.0, 1.0, 3.0, 3.0 + 1e-12], [10, 12, 11, 6, 6])
    w, _, _ = check((Q * lam) @ Q.T)
    assert np.max(np.abs(w - np.sort(lam))) <= 1e-13 * 3


@pytest.mark.parametrize("s", [1e-200, 1e200, 1e-300, 1e300, 1e-305])
def test_extreme_scaling(s):
    rng = np.random.default_rng(5)
    X = rng.standard_normal((45, 45))
    A = X + X.T
    info, w = ours(A * s)
    assert info == 0
    ref = np.linalg.eigvalsh(A)
    assert np.max(np.abs(w / s - ref)) <= RTOL * np.max(np.abs(ref))


def test_subnormal_input_is_handled():
    """Entries below the normal range (already quantised to a few bits): exact power-of-two
    scaling keeps them usable; the answer is as good as the quantised input allows."""
    rng = np.random.default_rng(5)
    X = rng.standard_normal((45, 45))
    B = np.ldexp(X + X.T, -1060)                       # what the routine actually receives
    info, w = ours(B)
    assert info == 0 and np.all(np.isfinite(w))
    ref = np.linalg.eigvalsh(np.ldexp(B, 1060))        # exact rescaling of the quantised input
    quantum = np.ldexp(1.0, -14)                       # the subnormal spacing 2^-1074, rescaled
    assert np.max(np.abs(np.ldexp(w, 1060) - ref)) <= quantum + RTOL * np.max(np.abs(ref))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_reported(bad):
    rng = np.random.default_rng(9)
    X = rng.standard_normal((45, 45))
    for (i, j) in [(0, 0), (44, 3), (20, 20)]:
        A = X + X.T
        A[i, j] = bad
        info, _ = ours(A)
        assert info != 0


def test_wrong_shapes_are_reported():
    A = np.eye(5)
    assert eigvalsh_inplace(A, np.empty(5), np.empty(eig_work_size(5) - 1)) != 0
    assert eigvalsh_inplace(A, np.empty(4), np.empty(eig_work_size(5))) != 0
    assert eigvalsh_inplace(np.zeros((5, 4)), np.empty(5), np.empty(eig_work_size(5))) != 0


def replay_sums(seed):
    """The realistic replay sums of fast_eig's timing demo, one trajectory per seed."""
    from lhl_mujoco.backends.fast_eig import replay_matrix

    return replay_matrix(seed=seed)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_realistic_replay_sums(seed):
    S = replay_sums(seed)
    w, ref, err = check(S, rtol=1e-12)
    assert np.linalg.cond(S) > 1e12                      # the case is ill-conditioned
    # no eigenvalue within rounding distance of the rank threshold (else agreement is luck)
    thr = 1e-8 * ref[-1]
    assert np.min(np.abs(ref - thr)) > 1e-3 * thr
    assert rank(w) == rank(ref)
    assert 0 < rank(w) < 45
    assert np.sqrt(max(w[0], 0.0)) <= np.sqrt(max(ref[0], 0.0)) + 1e-6 * np.sqrt(ref[-1])


def test_fast_sweep_matches_pwk_sweep():
    """The (num, den, Omega) QL sweep and dsterf's PWK sweep agree (the latter is the fallback)."""
    rng = np.random.default_rng(13)
    n = 40
    for trial in range(50):
        d0 = rng.uniform(-1, 1, n)
        e0 = rng.uniform(0, 1, n) ** (2 + 6 * (trial % 3))     # squared off-diagonals, some tiny
        sigma = d0[0] if trial % 5 == 0 else rng.uniform(-1, 1)
        l, m = 3, n - 2
        d1, e1 = d0.copy(), e0.copy()
        d2, e2 = d0.copy(), e0.copy()
        save = np.zeros(2 * n)
        mnew = _sweep_fast(d1, e1, save, n, l, m, sigma, 1e-30)
        _sweep_pwk(d2, e2, l, m, sigma)
        assert l <= mnew <= m
        assert np.array_equal(save[l:m + 1], d0[l:m + 1]) and np.array_equal(save[n + l:n + m], e0[l:m])
        assert np.max(np.abs(d1 - d2)) <= 1e-13
        assert np.max(np.abs(e1 - e2) / np.maximum(np.abs(e2), 1e-300)) <= 1e-10 or np.max(np.abs(e1 - e2)) <= 1e-28
        assert np.array_equal(d1[:l], d0[:l]) and np.array_equal(d1[m + 1:], d0[m + 1:])
        assert np.array_equal(e1[:l], e0[:l]) and np.array_equal(e1[m:], e0[m:])
