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
