"""Concurrent learning: the experience-replay stack of (19)-(22) and its online rank check.

:class:`ReplayBuffer` (the paper's form) keeps ``l`` past transitions.  It stores the raw
augmented states X_a(k_j - 1), X_a(k_j) and the utility L_j rather than the features
Delta phi_cj of (19): the critic's hidden weights keep changing, so features are recomputed
with the current weights when replayed (vectorised over the buffer; D11).  A sample is admitted
when its normalised feature difference Delta phi_bar_j = Delta phi_j / (|Delta phi_j|^2 + 1) of
(22) is linearly independent of the stack (relative residual above ``tolerance``); when full the
oldest sample is replaced.  ``rank`` and ``sigma_min`` of Psi = [Delta phi_bar_1 ... Delta phi_bar_l]
are the online check of Theorem 1 (full rank = number of critic output neurons).

:class:`ReplaySums` is the least-squares form used by the LSPE critic (D13): forgetting-weighted
sums S_phiphi, S_phidphi, S_phiL over every sample seen, i.e. a replay buffer of unbounded size
whose old samples fade with factor ``rho`` per step.
"""
from __future__ import annotations

import numpy as np

RANK_RTOL = 1e-6  # singular values below RANK_RTOL * s_max count as zero in the rank of Psi (22)


class ReplayBuffer:
    def __init__(self, capacity: int, dim: int, tolerance: float = 0.05):
        if int(capacity) != capacity or capacity < 1:
            raise ValueError(f"replay capacity must be a positive integer, got {capacity!r}")
        if not tolerance >= 0:
            raise ValueError(f"replay tolerance must be >= 0, got {tolerance!r}")
        self.capacity = int(capacity)
        self.dim = int(dim)
        self.tolerance = float(tolerance)
        self.X_prev = np.zeros((self.capacity, self.dim))
        self.X_now = np.zeros((self.capacity, self.dim))
        self.L = np.zeros(self.capacity)
        self.size = 0
        self.next_slot = 0
        self.admitted = 0

    def samples(self):
        n = self.size
        return self.X_prev[:n], self.X_now[:n], self.L[:n]

    @staticmethod
    def normalized(dphi):
        dphi = np.atleast_2d(dphi)
        return dphi / (np.einsum("ij,ij->i", dphi, dphi) + 1.0)[:, None]

    def is_independent(self, dphi_new, dphi_stack) -> bool:
        """Relative residual of Delta phi_bar_new after projection on span(Psi) > tolerance."""
        v = self.normalized(dphi_new)[0]
        nv = np.linalg.norm(v)
        if nv == 0:
            return False
        if len(dphi_stack) == 0:
            return True
        Psi = self.normalized(dphi_stack).T  # (p, l)
        coef, *_ = np.linalg.lstsq(Psi, v, rcond=None)
        return np.linalg.norm(v - Psi @ coef) / nv > self.tolerance

    def offer(self, X_prev, X_now, L, dphi_new, dphi_stack) -> bool:
        """Admit the transition if it is linearly independent of the stack; returns whether it was."""
        if not self.is_independent(dphi_new, dphi_stack):
            return False
        self.admit(X_prev, X_now, L)
        return True

    def admit(self, X_prev, X_now, L):
        """Store a transition already judged independent (the compiled backend tests it in its kernel)."""
        i = self.next_slot
        self.X_prev[i], self.X_now[i], self.L[i] = X_prev, X_now, L
        self.next_slot = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.admitted += 1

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
        self.X_prev, self.X_now, self.L = (np.array(s[k], float) for k in ("X_prev", "X_now", "L"))
        self.size, self.next_slot, self.admitted = int(s["size"]), int(s["next_slot"]), int(s["admitted"])


class ReplaySums:
    """Forgetting-weighted sums for the least-squares critic: after sample k,

        S_phiphi = sum_j rho^(k-j) phi_j phi_j^T,  S_phidphi = sum_j rho^(k-j) phi_j dphi_j^T,
        S_phiL = sum_j rho^(k-j) phi_j L_j,        n_eff = sum_j rho^(k-j).

    ``rho = 0`` keeps only the current sample (replay off)."""

    def __init__(self, dim: int, rho: float):
        if not 0.0 <= rho < 1.0:
            raise ValueError(f"replay forgetting factor rho must be in [0, 1), got {rho!r}")
        self.dim = int(dim)
        self.rho = float(rho)
        self.Sff = np.zeros((dim, dim))
        self.Sfd = np.zeros((dim, dim))
        self.SfL = np.zeros(dim)
        self.n_eff = 0.0

    def add(self, phi, dphi, L):
        r = self.rho
        self.Sff = r * self.Sff + np.outer(phi, phi)
        self.Sfd = r * self.Sfd + np.outer(phi, dphi)
        self.SfL = r * self.SfL + phi * L
        self.n_eff = r * self.n_eff + 1.0

    def rank_check(self, rtol: float = 1e-8):
        """(rank, sigma_min) of the normalised stack: eigenvalues of S_phiphi / n_eff."""
        if self.n_eff == 0:
            return 0, 0.0
        ev = np.linalg.eigvalsh(self.Sff / self.n_eff)
        rank = int(np.sum(ev > rtol * max(ev[-1], 1e-300)))
        return rank, float(np.sqrt(max(ev[0], 0.0)))

    def state(self) -> dict:
        return {"Sff": self.Sff.copy(), "Sfd": self.Sfd.copy(), "SfL": self.SfL.copy(), "n_eff": self.n_eff}

    def load(self, s: dict):
        self.Sff, self.Sfd, self.SfL = (np.array(s[k], float) for k in ("Sff", "Sfd", "SfL"))
        self.n_eff = float(s["n_eff"])
