"""The tracking problem of Sections II and IV: sampling period, initial state, stage cost (7).

One definition each, used by the controller, the rollout, the metrics, the baselines and the
environments.
"""
from __future__ import annotations

import numpy as np

__all__ = ["DT", "PAPER_X0", "stage_cost"]

#: Sampling period of the paper's arm (Section IV): 10 ms.
DT = 0.01

#: Section IV's initial state x0 = [0 1 1 0]^T (q1, q2, q1_dot, q2_dot).
PAPER_X0 = (0.0, 1.0, 1.0, 0.0)


def stage_cost(e, u, Q, R):
    """The stage cost L(X_a, u) = X_a' Qbar X_a + u' R u = e' Q e + u' R u of eq (7).

    Qbar is zero on the x_d block, so only the tracking error e = x - x_d is weighted.

    Parameters
    ----------
    e : array_like, shape (..., n)
        Tracking error, one sample or any batch.
    u : array_like, shape (..., m)
        Control input.
    Q, R : array_like, shape (n, n) and (m, m), or their diagonals (n,) and (m,)
        Weights.

    Returns
    -------
    float or numpy.ndarray of shape (...)
        The cost of each sample (a float for single vectors).
    """
    e = np.asarray(e, dtype=float)
    u = np.asarray(u, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.asarray(R, dtype=float)
    qe = np.sum(e * e * Q, axis=-1) if Q.ndim == 1 else np.einsum("...i,ij,...j->...", e, Q, e)
    ru = np.sum(u * u * R, axis=-1) if R.ndim == 1 else np.einsum("...i,ij,...j->...", u, R, u)
    out = qe + ru
    return float(out) if np.ndim(out) == 0 else out
