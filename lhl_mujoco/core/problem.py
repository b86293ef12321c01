"""The tracking problem of Sections II and IV: sampling period, initial state, stage cost (7).

One definition each, used by the controller, the rollout, the metrics, the baselines and the
environments.
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core.kernel import kernel

__all__ = ["DT", "PAPER_X0", "paper_arm_input_matrix", "stage_cost"]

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


@kernel
def paper_arm_input_matrix(x, dt, g):
    """The paper arm's known input matrix g(x) = [dt^2 M^-1; dt M^-1] of (1) for one state, with
    M(q) of eq (39), into ``g`` (4, 2): exact for the semi-implicit Euler map.  The controller step
    evaluates it itself when the plant says its g(x) is this one (``paper_arm_input_dt``);
    :func:`lhl_mujoco.plants.dynamics.input_matrix` is the batched form (tested equal).

    Parameters
    ----------
    x : numpy.ndarray of shape (4,)
        The state [q1, q2, q1_dot, q2_dot] (rad, rad/s).
    dt : float
        Sample time, s.
    g : numpy.ndarray of shape (4, 2)
        Written in place.

    Returns
    -------
    numpy.ndarray
        ``g``.
    """
    c2 = np.cos(x[1])
    det = (3.0 + 2.0 * c2) - (1.0 + c2) * (1.0 + c2)
    m00, m01, m11 = 1.0 / det, -(1.0 + c2) / det, (3.0 + 2.0 * c2) / det
    g[0, 0], g[0, 1], g[1, 0], g[1, 1] = dt * dt * m00, dt * dt * m01, dt * dt * m01, dt * dt * m11
    g[2, 0], g[2, 1], g[3, 0], g[3, 1] = dt * m00, dt * m01, dt * m01, dt * m11
    return g
