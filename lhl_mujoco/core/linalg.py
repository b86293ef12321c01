"""Linear-algebra primitives of the controller step, each with an output argument.

These are the reference implementations (numpy / BLAS, scipy / LAPACK).  The compiled backend
replaces each one by a hand-written loop (``lhl_mujoco.backends.numba_step``), because a BLAS or
LAPACK call from compiled code costs ~0.5 us at these sizes (m = 2, p = 45) -- more than the
arithmetic -- and numba has no triangular solve; ``lhl-mujoco bench`` measures each pair
(docs/results/bench.txt).  Everything else in the step is written once (:mod:`lhl_mujoco.core.kernel`).

Conventions: every matrix is a C-ordered float64 array; a Cholesky factor ``R`` is upper
triangular with a zero strict lower triangle, R^T R = M (so every loop of the solves and of the
rank-one update runs along rows); outputs are written in place and returned.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from lhl_mujoco.core.kernel import primitive

__all__ = ["quad", "matvec", "vecmat", "gemv", "axpy", "matmul", "matmul_tn", "rank1", "rank1_sym", "cholesky", "cho_solve",
           "chol_update", "chol_update_scaled", "upper_to_symmetric"]


@primitive
def quad(A, x):
    """x^T A x.

    Parameters
    ----------
    A : numpy.ndarray of shape (p, p)
    x : numpy.ndarray of shape (p,)

    Returns
    -------
    float
    """
    return float(x @ (A @ x))


@primitive
def matvec(A, x, out):
    """out = A x, ``A`` (r, c), ``x`` (c,), ``out`` (r,).

    Parameters
    ----------
    A : numpy.ndarray of shape (r, c)
    x : numpy.ndarray of shape (c,)
    out : numpy.ndarray
        Written in place and returned.

    Returns
    -------
    numpy.ndarray of shape (r,)
    """
    np.dot(A, x, out=out)
    return out


@primitive
def vecmat(x, A, out):
    """out = x^T A (= A^T x), ``x`` (r,), ``A`` (r, c), ``out`` (c,).

    Parameters
    ----------
    x : numpy.ndarray of shape (r,)
    A : numpy.ndarray of shape (r, c)
    out : numpy.ndarray
        Written in place and returned.

    Returns
    -------
    numpy.ndarray of shape (c,)
    """
    np.dot(x, A, out=out)
    return out


@primitive
def gemv(A, x, b, out):
    """out = b + A x.

    Parameters
    ----------
    A : numpy.ndarray of shape (r, c)
    x : numpy.ndarray of shape (c,)
    b : numpy.ndarray of shape (r,)
    out : numpy.ndarray
        Written in place and returned.

    Returns
    -------
    numpy.ndarray of shape (r,)
    """
    np.dot(A, x, out=out)
    out += b
    return out


@primitive
def axpy(a, x, y):
    """y <- y + a x in place: each product rounded, then added (no fused multiply-add, as numpy's
    ``y += a * x``), without the temporary array ``a * x``.

    Parameters
    ----------
    a : float
    x : numpy.ndarray of shape (n,)
    y : numpy.ndarray of shape (n,)
        Updated in place.

    Returns
    -------
    numpy.ndarray
        ``y``.
    """
    y += a * x
    return y


@primitive
def matmul(A, B, out):
    """out = A B.

    Parameters
    ----------
    A : numpy.ndarray of shape (r, k)
    B : numpy.ndarray of shape (k, c)
    out : numpy.ndarray
        Written in place and returned.

    Returns
    -------
    numpy.ndarray of shape (r, c)
    """
    np.dot(A, B, out=out)
    return out


@primitive
def matmul_tn(A, B, out):
    """out = A^T B.

    Parameters
    ----------
    A : numpy.ndarray of shape (k, r)
    B : numpy.ndarray of shape (k, c)
    out : numpy.ndarray
        Written in place and returned.

    Returns
    -------
    numpy.ndarray of shape (r, c)
    """
    np.dot(A.T, B, out=out)
    return out


@primitive
def rank1(A, rho, x, y):
    """A <- rho A + x y^T in place (the forgetting sums of :mod:`lhl_mujoco.core.replay`).

    Parameters
    ----------
    A : numpy.ndarray of shape (r, c)
        Updated in place.
    rho : float
        The forgetting factor.
    x : numpy.ndarray of shape (r,)
    y : numpy.ndarray of shape (c,)

    Returns
    -------
    numpy.ndarray
        ``A``.
    """
    A *= rho
    A += np.outer(x, y)
    return A


@primitive
def rank1_sym(A, rho, x):
    """A <- rho A + x x^T on the upper triangle of the symmetric ``A``, in place (S_phiphi of
    :mod:`lhl_mujoco.core.replay`).  Its upper triangle is :func:`rank1`'s ``rank1(A, rho, x, x)``; its
    strict lower triangle is not specified: the reference updates it too, the compiled form leaves it
    as it was (half the bytes).  Every reader of such a matrix reads its upper triangle
    (:func:`cholesky`), or :func:`upper_to_symmetric` of it.

    Parameters
    ----------
    A : numpy.ndarray of shape (p, p)
        Symmetric in its upper triangle, updated in place.
    rho : float
        The forgetting factor.
    x : numpy.ndarray of shape (p,)

    Returns
    -------
    numpy.ndarray
        ``A``.
    """
    return rank1(A, rho, x, x)


def upper_to_symmetric(A):
    """The symmetric matrix whose upper triangle is ``A``'s (a new array; ``A``'s strict lower triangle unread).

    Parameters
    ----------
    A : numpy.ndarray of shape (p, p)

    Returns
    -------
    numpy.ndarray of shape (p, p)
    """
    U = np.triu(A)
    return U + np.triu(A, 1).T


@primitive
def cholesky(M, shift, R):
    """R <- the upper Cholesky factor of M + shift I, R^T R = M + shift I (LAPACK dpotrf; only M's
    upper triangle is read).  Returns 0, or as dpotrf's ``info`` the 1-based index of the first
    pivot that is not positive (R is then unspecified).

    Parameters
    ----------
    M : numpy.ndarray of shape (p, p)
        Symmetric; only its upper triangle is read.
    shift : float
        Added to the diagonal.
    R : numpy.ndarray of shape (p, p)
        Written in place.

    Returns
    -------
    int
        0 on success, else dpotrf's ``info``.
    """
    A = np.triu(M)
    if shift != 0.0:
        A[np.diag_indices_from(A)] += shift
    c, info = lapack.dpotrf(A, lower=0, clean=1, overwrite_a=1)
    if info != 0:
        return int(info)
    R[...] = c
    return 0


@primitive
def cho_solve(R, r, out):
    """out = (R^T R)^-1 r (LAPACK dpotrs through scipy.linalg.cho_solve).

    Parameters
    ----------
    R : numpy.ndarray of shape (p, p)
        An upper Cholesky factor.
    r : numpy.ndarray of shape (p,)
    out : numpy.ndarray
        Written in place and returned.

    Returns
    -------
    numpy.ndarray of shape (p,)
    """
    out[...] = scipy.linalg.cho_solve((R, False), r, check_finite=False)
    return out


@primitive
def chol_update(R, x):
    """R <- the upper Cholesky factor of R^T R + x x^T, in place, in O(p^2) (one Givens-like rotation
    per row; adding a positive semidefinite term, so it cannot fail).  ``x`` is overwritten.

    Parameters
    ----------
    R : numpy.ndarray of shape (p, p)
        An upper Cholesky factor, updated in place.
    x : numpy.ndarray of shape (p,)
        Overwritten.

    Returns
    -------
    numpy.ndarray
        ``R``.
    """
    n = len(x)
    for k in range(n):
        rkk = R[k, k]
        r = np.sqrt(rkk * rkk + x[k] * x[k])
        c, s = r / rkk, x[k] / rkk
        R[k, k] = r
        if k + 1 < n:
            row = R[k, k + 1:]
            row += s * x[k + 1:]
            row /= c
            x[k + 1:] = c * x[k + 1:] - s * row
    return R


@primitive
def chol_update_scaled(R, s, x):
    """R <- the upper Cholesky factor of s^2 R^T R + x x^T, in place, in O(p^2): R scaled by ``s`` (its
    zero lower triangle stays zero), then :func:`chol_update` with ``x`` (overwritten).  The compiled
    form scales each row of the upper triangle just before that row's rotation, one sweep over R
    instead of two, with the same products.

    Parameters
    ----------
    R : numpy.ndarray of shape (p, p)
        An upper Cholesky factor with a zero strict lower triangle, updated in place.
    s : float
        The scale.
    x : numpy.ndarray of shape (p,)
        Overwritten.

    Returns
    -------
    numpy.ndarray
        ``R``.
    """
    R *= s
    return chol_update(R, x)
