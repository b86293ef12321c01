"""Concurrent learning: the experience-replay stack of (19)-(22) and its online rank check.

:class:`ReplayBuffer` (the paper's form) keeps ``l`` past transitions.  It stores the raw
augmented states X_a(k_j - 1), X_a(k_j) and the utility L_j rather than the features
Delta phi_cj of (19): the critic's hidden weights keep changing, so features are recomputed
with the current weights when replayed (D11).  A sample is admitted when its normalised feature
difference Delta phi_bar_j = Delta phi_j / (|Delta phi_j|^2 + 1) of (22) is linearly independent
of the stack (relative residual above ``tolerance``); when full the oldest sample is replaced.
``rank`` and ``sigma_min`` of Psi = [Delta phi_bar_1 ... Delta phi_bar_l] are the online check of
Theorem 1 (full rank = number of critic output neurons).

:class:`ReplaySums` is the least-squares form used by the LSPE critic (D13): forgetting-weighted
sums S_phiphi, S_phidphi, S_phiL over every sample seen, i.e. a replay buffer of unbounded size
whose old samples fade with factor ``rho`` per step, and the Cholesky factor of the LSPE
preconditioner kept with them (:func:`lhl_mujoco.core.laws.lspe_preconditioner`).

Both hold arrays only, updated in place by the kernels below (the controller step holds
references to them); their counters live in small integer / float arrays for the same reason.
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core.kernel import kernel
from lhl_mujoco.core.linalg import matvec, rank1, rank1_sym, upper_to_symmetric
from lhl_mujoco.errors import ConfigError

RANK_RTOL = 1e-6  # singular values below RANK_RTOL * s_max count as zero in the rank of Psi (22)


@kernel
def replay_is_independent(dphi_new, stack, l, tolerance):
    """Whether the relative residual of Delta phi_bar_new after projection on the span of the
    first ``l`` normalised rows of ``stack`` (l, p) exceeds ``tolerance`` (22) (least squares,
    LAPACK gelsd with numpy's default cut-off eps * max(p, l))."""
    v = dphi_new / (dphi_new @ dphi_new + 1.0)
    nv = np.sqrt(v @ v)
    if nv == 0.0:
        return False
    if l == 0:
        return True
    p = v.shape[0]
    Psi = np.empty((p, l))
    for j in range(l):
        r = stack[j]
        Psi[:, j] = r / (r @ r + 1.0)
    coef = np.linalg.lstsq(Psi, v, np.finfo(np.float64).eps * max(p, l))[0]
    res = np.empty(p)
    matvec(Psi, coef, res)
    res[:] = v - res
    return np.sqrt(res @ res) / nv > tolerance


@kernel
def replay_admit(X_prev, X_now, Lbuf, counters, xp, xn, L):
    """Store a transition judged independent in the ring buffer: ``counters`` = [size, next slot,
    admitted so far]."""
    cap = Lbuf.shape[0]
    i = counters[1]
    X_prev[i] = xp
    X_now[i] = xn
    Lbuf[i] = L
    counters[1] = (i + 1) % cap
    counters[0] = min(counters[0] + 1, cap)
    counters[2] += 1


@kernel
def sums_add(Sff, Sfd, SfL, n_eff, rho, phi, dphi, L):
    """S_phiphi <- rho S_phiphi + phi phi^T (its upper triangle: :func:`~lhl_mujoco.core.linalg.rank1_sym`),
    S_phidphi <- rho S_phidphi + phi dphi^T, S_phiL <- rho S_phiL + phi L, n_eff <- rho n_eff + 1
    (``n_eff`` a 1-element array)."""
    rank1_sym(Sff, rho, phi)
    rank1(Sfd, rho, phi, dphi)
    SfL *= rho
    SfL += L * phi
    n_eff[0] = rho * n_eff[0] + 1.0


class ReplayBuffer:
    def __init__(self, capacity: int, dim: int, tolerance: float = 0.05):
        if int(capacity) != capacity or capacity < 1:
            raise ConfigError(f"replay capacity must be a positive integer, got {capacity!r}")
        if not tolerance >= 0:
            raise ConfigError(f"replay tolerance must be >= 0, got {tolerance!r}")
        self.capacity = int(capacity)
        self.dim = int(dim)
        self.tolerance = float(tolerance)
        self.X_prev = np.zeros((self.capacity, self.dim))
        self.X_now = np.zeros((self.capacity, self.dim))
        self.L = np.zeros(self.capacity)
        self.counters = np.zeros(3, np.int64)  # size, next slot, admitted

    size = property(lambda self: int(self.counters[0]), lambda self, v: self.counters.__setitem__(0, v))
    next_slot = property(lambda self: int(self.counters[1]), lambda self, v: self.counters.__setitem__(1, v))
    admitted = property(lambda self: int(self.counters[2]), lambda self, v: self.counters.__setitem__(2, v))

    def samples(self):
        n = self.size
        return self.X_prev[:n], self.X_now[:n], self.L[:n]

    @staticmethod
    def normalized(dphi):
        dphi = np.atleast_2d(dphi)
        return dphi / (np.sum(dphi * dphi, axis=1) + 1.0)[:, None]

    def is_independent(self, dphi_new, dphi_stack) -> bool:
        """Relative residual of Delta phi_bar_new after projection on span(Psi) > tolerance."""
        stack = np.ascontiguousarray(np.atleast_2d(dphi_stack), dtype=float)
        return bool(replay_is_independent(np.asarray(dphi_new, float), stack, len(dphi_stack), self.tolerance))

    def offer(self, X_prev, X_now, L, dphi_new, dphi_stack) -> bool:
        """Admit the transition if it is linearly independent of the stack; returns whether it was."""
        if not self.is_independent(dphi_new, dphi_stack):
            return False
        self.admit(X_prev, X_now, L)
        return True

    def admit(self, X_prev, X_now, L):
        """Store a transition already judged independent."""
        replay_admit(self.X_prev, self.X_now, self.L, self.counters, np.asarray(X_prev, float), np.asarray(X_now, float), float(L))

    @staticmethod
    def rank_check(dphi_stack, rtol: float = RANK_RTOL):
        """(rank, sigma_min) of Psi (22); sigma_min is the p-th singular value (0 if l < p)."""
        if len(dphi_stack) == 0:
            return 0, 0.0
        s = np.linalg.svd(ReplayBuffer.normalized(dphi_stack), compute_uv=False)
        p = dphi_stack.shape[1]
        rank = int(np.sum(s > rtol * max(s[0], 1e-300)))
        return rank, float(s[p - 1]) if len(s) >= p else 0.0

    def state(self) -> dict:
        return {"X_prev": self.X_prev.copy(), "X_now": self.X_now.copy(), "L": self.L.copy(),
                "size": self.size, "next_slot": self.next_slot, "admitted": self.admitted}

    def load(self, s: dict):
        """Copy a :meth:`state` in (in place; the shapes were checked by the controller)."""
        self.X_prev[...], self.X_now[...], self.L[...] = s["X_prev"], s["X_now"], s["L"]
        self.counters[:] = (int(s["size"]), int(s["next_slot"]), int(s["admitted"]))


class ReplaySums:
    """Forgetting-weighted sums for the least-squares critic: after sample k,

        S_phiphi = sum_j rho^(k-j) phi_j phi_j^T,  S_phidphi = sum_j rho^(k-j) phi_j dphi_j^T,
        S_phiL = sum_j rho^(k-j) phi_j L_j,        n_eff = sum_j rho^(k-j),

    ``rho = 0`` keeps only the current sample (replay off).  ``chol`` is the factor R of the LSPE
    preconditioner, R^T R = S_phiphi + rscale * (the regulariser per sample), and ``rscale`` the
    effective sample count its regulariser stands for (0: refactor at the next sample;
    :func:`lhl_mujoco.core.laws.lspe_preconditioner`).

    The sums run over the fitted features ``free`` of the critic's ``dim`` (all of them by default).
    With critic.ee_block 'u0' (D33) the e-e monomials' weights are pinned, so their features enter the
    sums as zeros: their rows and columns of S_phiphi and S_phidphi and their entries of S_phiL are
    zero, and their part of the preconditioner is its regulariser alone, decoupled from the rest
    (its factor's rows and columns there are zero but for the diagonal).  Those sums are kept over
    the p_free = ``len(free)`` other features (``Sff`` p_free x p_free, ...), which has the same
    LSPE fixed point at O(p_free^2) a sample.  :meth:`state` writes them over all ``dim`` features
    (the pinned rows zero, the factor's pinned diagonal sqrt(rscale x ``pinned_ridge``), the
    regulariser per sample of a zero feature, :func:`~lhl_mujoco.core.laws.lspe_zero_feature_ridge`),
    so a checkpoint reads the same whichever layout wrote it; :meth:`load` takes the free block."""

    def __init__(self, dim: int, rho: float, free=None, pinned_ridge: float = 0.0):
        if not 0.0 <= rho < 1.0:
            raise ConfigError(f"replay forgetting factor rho must be in [0, 1), got {rho!r}")
        self.full_dim = int(dim)
        if free is None:
            free = np.arange(self.full_dim)
        free = np.ascontiguousarray(free, dtype=np.int64)
        if free.ndim != 1 or (free.size and (free[0] < 0 or free[-1] >= self.full_dim or np.any(np.diff(free) <= 0))):
            raise ConfigError(f"replay sums: free features must be increasing indices in 0..{self.full_dim - 1}")
        self.free = free
        self.pinned = np.setdiff1d(np.arange(self.full_dim), free).astype(np.int64)
        self.pinned_ridge = float(pinned_ridge)
        self.dim = dim = int(free.shape[0])
        self.rho = float(rho)
        self.Sff = np.zeros((dim, dim))
        self.Sfd = np.zeros((dim, dim))
        self.SfL = np.zeros(dim)
        self.n = np.zeros(1)  # n_eff
        self.chol = np.zeros((dim, dim))
        self.rscales = np.zeros(1)

    n_eff = property(lambda self: float(self.n[0]), lambda self, v: self.n.__setitem__(0, v))
    rscale = property(lambda self: float(self.rscales[0]), lambda self, v: self.rscales.__setitem__(0, v))

    def add(self, phi, dphi, L):
        """One sample of the fitted features (``phi``, ``dphi`` of length :attr:`dim`)."""
        sums_add(self.Sff, self.Sfd, self.SfL, self.n, self.rho, np.asarray(phi, float), np.asarray(dphi, float), float(L))

    def reset(self):
        """Forget every sample (in place)."""
        for a in (self.Sff, self.Sfd, self.SfL, self.n, self.chol, self.rscales):
            a[...] = 0.0

    def rank_check(self, rtol: float = 1e-8):
        """(rank, sigma_min) of the normalised stack over all ``full_dim`` features: the eigenvalues of the fitted
        features' S_phiphi / n_eff and, for each pinned feature, a zero (its row is zero), so the rank is theirs
        and sigma_min 0 when any is pinned."""
        if self.n_eff == 0:
            return 0, 0.0
        ev = np.linalg.eigvalsh(self.S_phiphi() / self.n_eff)
        rank = int(np.sum(ev > rtol * max(ev[-1], 1e-300)))
        return rank, float(np.sqrt(max(ev[0], 0.0))) if self.pinned.size == 0 else 0.0

    def S_phiphi(self):
        """S_phiphi of the fitted features as a full symmetric matrix (a new array): ``Sff`` keeps it in its
        upper triangle (the compiled step updates only that, :func:`~lhl_mujoco.core.linalg.rank1_sym`)."""
        return upper_to_symmetric(self.Sff)

    def _full(self, A, diagonal=0.0):
        """``A`` (over the free features) laid out over all ``full_dim``, zero at the pinned ones (``diagonal`` on
        the pinned diagonal of a matrix)."""
        if self.pinned.size == 0:
            return A.copy()
        P, f = self.full_dim, self.free
        if A.ndim == 1:
            out = np.zeros(P)
            out[f] = A
            return out
        out = np.zeros((P, P))
        out[np.ix_(f, f)] = A
        out[self.pinned, self.pinned] = diagonal
        return out

    def state(self) -> dict:
        ridge = float(np.sqrt(max(self.rscale, 0.0) * self.pinned_ridge))
        return {"Sff": self._full(self.S_phiphi()), "Sfd": self._full(self.Sfd), "SfL": self._full(self.SfL),
                "n_eff": self.n_eff, "chol": self._full(self.chol, ridge), "rscale": self.rscale}

    def load(self, s: dict):
        """Copy a :meth:`state` in (in place; the shapes, and the pinned rows' zeros, were checked by the controller)."""
        f = self.free
        if self.pinned.size == 0:
            self.Sff[...], self.Sfd[...], self.SfL[...], self.chol[...] = s["Sff"], s["Sfd"], s["SfL"], s["chol"]
        else:
            ix = np.ix_(f, f)
            self.Sff[...] = np.asarray(s["Sff"], float)[ix]
            self.Sfd[...] = np.asarray(s["Sfd"], float)[ix]
            self.SfL[...] = np.asarray(s["SfL"], float)[f]
            self.chol[...] = np.asarray(s["chol"], float)[ix]
        self.n_eff, self.rscale = float(s["n_eff"]), float(s["rscale"])

    def pinned_entries(self, s: dict) -> str | None:
        """The first key of a :meth:`state` with a nonzero entry in a pinned feature's row or column (the
        factor's pinned diagonal excepted), or None: a state this layout can continue from loses nothing."""
        if self.pinned.size == 0:
            return None
        q = self.pinned
        for key in ("Sff", "Sfd", "SfL", "chol"):
            A = np.asarray(s[key], float)
            if A.ndim == 1:
                if np.any(A[q] != 0.0):
                    return key
                continue
            rows, cols = A[q, :].copy(), A[:, q].copy()
            if key == "chol":
                rows[np.arange(q.size), q] = 0.0
                cols[q, np.arange(q.size)] = 0.0
            if np.any(rows != 0.0) or np.any(cols != 0.0):
                return key
        return None
