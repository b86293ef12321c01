"""Input checks shared by every layer (numpy only)."""
from __future__ import annotations

import numpy as np

from lhl_mujoco.errors import ConfigError

__all__ = ["check_vector", "check_weight", "gain_vector", "pd_gain"]


def check_vector(v, size: int, name: str) -> np.ndarray:
    """A finite float copy of ``v`` with shape ``(size,)``.

    Parameters
    ----------
    v : array_like
        The value to check; a row or column vector of ``size`` entries is accepted.
    size : int
        The required number of entries.
    name : str
        The name the error message gives the value.

    Returns
    -------
    numpy.ndarray
        A new float array of shape ``(size,)``.

    Raises
    ------
    ConfigError
        Wrong size, a scalar, or a non-finite entry; the message names ``name``.
    """
    a = np.array(v, dtype=float)
    if a.ndim == 0:
        raise ConfigError(f"{name} must be a vector of {size} entries, got a scalar")
    if a.ndim > 1:
        if a.size != size:
            raise ConfigError(f"{name} must be a vector of {size} entries, got shape {a.shape}")
        a = a.reshape(-1)
    if a.size != size:
        raise ConfigError(f"{name} must have {size} entries, got {a.size}")
    bad = ~np.isfinite(a)
    if bad.any():
        kind = "NaN" if np.isnan(a).any() else "inf"
        raise ConfigError(f"{name} contains {kind} at index {int(np.flatnonzero(bad)[0])}: {a}")
    return a


def check_weight(A, size: int, name: str, *, definite: bool) -> np.ndarray:
    """A cost weight of eq (7): symmetric, positive semidefinite (Q) or definite (R).

    Parameters
    ----------
    A : array_like
        A (size, size) matrix, or its diagonal of ``size`` entries.
    size : int
        The required dimension.
    name : str
        The name the error message gives the weight (``Q``, ``R``).
    definite : bool
        Require positive definite (R) rather than semidefinite (Q).

    Returns
    -------
    numpy.ndarray
        The (size, size) float matrix.

    Raises
    ------
    ConfigError
        Wrong shape, non-finite, asymmetric or indefinite; the message names ``name``.
    """
    a = np.array(A, dtype=float)
    if a.ndim == 1:
        a = np.diag(check_vector(a, size, f"{name} diagonal"))
    if a.shape != (size, size):
        raise ConfigError(f"{name} must be {size}x{size} (or its diagonal), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} contains NaN or inf")
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(a).max()))):
        raise ConfigError(f"{name} must be symmetric")
    lo = float(np.linalg.eigvalsh(a).min())
    tol = 1e-12 * max(1.0, float(np.abs(a).max()))
    if (definite and lo <= tol) or (not definite and lo < -tol):
        raise ConfigError(f"{name} must be positive {'definite' if definite else 'semidefinite'}; its smallest eigenvalue is {lo:g}")
    return a


def gain_vector(k, m: int, name: str) -> np.ndarray:
    """A PD gain of u0 (Sec. IV) as one entry per joint: a scalar is the same on every joint.

    Parameters
    ----------
    k : float or sequence of float
        One gain for every joint, or one per joint.
    m : int
        The number of joints (inputs).
    name : str
        The name the error message gives the gain (``kp``, ``kd``).

    Returns
    -------
    numpy.ndarray
        Shape ``(m,)``, finite and non-negative.

    Raises
    ------
    ConfigError
        A sequence of another length than ``m``, or a negative or non-finite entry; the message
        names ``name``.
    """
    a = np.array(k, dtype=float)
    if a.ndim == 0:
        a = np.full(m, float(a))
    elif a.ndim != 1 or a.size != m:
        raise ConfigError(f"{name} must be one number or {m} numbers (one per joint), got {k!r}")
    if not (np.isfinite(a).all() and (a >= 0).all()):
        raise ConfigError(f"{name} must be finite and non-negative, got {k!r}")
    return a


def pd_gain(kp, kd, n: int, m: int) -> np.ndarray:
    """The gain K of u0 = -K e (Sec. IV): K = [diag(kp), diag(kd)] on e = [e_q; e_q_dot] (per-joint gains: D29).

    Parameters
    ----------
    kp, kd : float or sequence of float
        Position and velocity gains, one for every joint or one per joint.
    n : int
        State size (2 joints' worth: positions then velocities).
    m : int
        Input size; ``m == n // 2`` for a fully actuated arm.

    Returns
    -------
    numpy.ndarray
        Shape ``(m, n)``.
    """
    nq = n // 2
    K = np.zeros((m, n))
    k = min(m, nq)
    K[:k, :k] = np.diag(gain_vector(kp, nq, "kp")[:k])
    K[:k, nq:nq + k] = np.diag(gain_vector(kd, nq, "kd")[:k])
    return K
