"""Input checks shared by every layer (numpy only)."""
from __future__ import annotations

import numpy as np

__all__ = ["check_vector"]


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
    ValueError
        Wrong size, a scalar, or a non-finite entry; the message names ``name``.
    """
    a = np.array(v, dtype=float)
    if a.ndim == 0:
        raise ValueError(f"{name} must be a vector of {size} entries, got a scalar")
    if a.ndim > 1:
        if a.size != size:
            raise ValueError(f"{name} must be a vector of {size} entries, got shape {a.shape}")
        a = a.reshape(-1)
    if a.size != size:
        raise ValueError(f"{name} must have {size} entries, got {a.size}")
    bad = ~np.isfinite(a)
    if bad.any():
        kind = "NaN" if np.isnan(a).any() else "inf"
        raise ValueError(f"{name} contains {kind} at index {int(np.flatnonzero(bad)[0])}: {a}")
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
    ValueError
        Wrong shape, non-finite, asymmetric or indefinite; the message names ``name``.
    """
    a = np.array(A, dtype=float)
    if a.ndim == 1:
        a = np.diag(check_vector(a, size, f"{name} diagonal"))
    if a.shape != (size, size):
        raise ValueError(f"{name} must be {size}x{size} (or its diagonal), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(a).max()))):
        raise ValueError(f"{name} must be symmetric")
    lo = float(np.linalg.eigvalsh(a).min())
    tol = 1e-12 * max(1.0, float(np.abs(a).max()))
    if (definite and lo <= tol) or (not definite and lo < -tol):
        raise ValueError(f"{name} must be positive {'definite' if definite else 'semidefinite'}; its smallest eigenvalue is {lo:g}")
    return a
