"""The ``numba`` backend: the kernels of :mod:`lhl_mujoco.core`, compiled.

Nothing here re-implements the controller's maths.  On import this module

* hands every kernel of ``lhl_mujoco.core.kernel.KERNELS`` (the laws, feature maps, replay sums,
  consolidation steps and the step of :mod:`lhl_mujoco.core.step`) to
  ``numba.extending.register_jitable``, so compiled code that calls one runs it compiled;
* gives each linear-algebra primitive of :mod:`lhl_mujoco.core.linalg` (numpy / scipy there) its
  compiled form, a hand-written loop: at these sizes a BLAS / LAPACK call from compiled code costs
  more than the arithmetic, and numba has no triangular solve (``lhl-mujoco bench`` measures each
  against numba's own numpy functions, docs/results/bench.txt);
* declares a numba structref with the fields of :data:`lhl_mujoco.core.step.FIELDS` (the step's
  context: references to the controller's arrays, so the kernels update the controller's own state)
  and compiles :func:`~lhl_mujoco.core.step.act_step` and :func:`~lhl_mujoco.core.step.learn_step`, each on the
  first call from Python (:func:`_lazy`): a rollout on the callback route runs its samples through the compiled
  closed loop of :mod:`lhl_mujoco.backends.numba_loop` and may never call them, and each costs 20-100 CPU-s to
  compile cold.

The compiled code is cached on disk, keyed on the sources of every module it is made from
(:func:`_source_keyed_cache`): numba's own cache looks only at the file of the function it compiles
and would not see a change in a kernel it calls.  Where, as numba decides: ``NUMBA_CACHE_DIR`` when
set, else ``__pycache__`` beside the sources, else the user-wide cache directory.

What the compiled path does not cover: nothing (:func:`unsupported` is empty for every
configuration; tests/backends/test_fast.py asserts it over every preset).
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import math
import os
import sys
import warnings

import numpy as np
from numba import njit, types
from numba import typeof as numba_typeof
from numba.core import caching
from numba.core.errors import NumbaPerformanceWarning
from numba.experimental import structref
from numba.extending import overload, register_jitable
from numba.np.linalg import _LAPACK

from lhl_mujoco.core import kernel, linalg, step

__all__ = ["Compiled", "unsupported", "compiled", "source_stamp"]

_JIT = dict(cache=False, fastmath=False, error_model="numpy", nogil=True)
# linear algebra: dot products in any order, fused multiply-adds (the reference's BLAS does the same)
_LA = dict(fastmath={"contract", "reassoc"}, error_model="numpy")
# Loops over a range that does not start at 0 vectorise only with unsigned indices (a signed
# index may be negative, and numba's wraparound of negative indices blocks LLVM's vectoriser).
_U = np.uint64


def unsupported(config) -> list[str]:
    """The options of ``config`` the compiled step does not cover: none (every kernel compiles).

    Parameters
    ----------
    config : ControllerConfig

    Returns
    -------
    list of str
        Empty.
    """
    return []


# ----------------------------------------------------------------------------- the kernels
for _fn in kernel.KERNELS:
    register_jitable(_fn)


# ----------------------------------------------------------------------------- the primitives, compiled
@overload(linalg.quad, jit_options=_LA)
def _quad(A, x):
    def impl(A, x):
        n = x.shape[0]
        s = 0.0
        for i in range(n):
            t = 0.0
            for j in range(n):
                t += A[i, j] * x[j]
            s += x[i] * t
        return s
    return impl


@overload(linalg.matvec, jit_options=_LA)
def _matvec(A, x, out):
    def impl(A, x, out):
        r, c = A.shape
        i = 0
        while i + 4 <= r:  # four rows per pass share each load of x
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            s3 = 0.0
            for j in range(c):
                xj = x[j]
                s0 += A[i, j] * xj
                s1 += A[i + 1, j] * xj
                s2 += A[i + 2, j] * xj
                s3 += A[i + 3, j] * xj
            out[i] = s0
            out[i + 1] = s1
            out[i + 2] = s2
            out[i + 3] = s3
            i += 4
        while i < r:
            s = 0.0
            for j in range(c):
                s += A[i, j] * x[j]
            out[i] = s
            i += 1
        return out
    return impl


@overload(linalg.gemv, jit_options=_LA)
def _gemv(A, x, b, out):
    def impl(A, x, b, out):
        r, c = A.shape
        i = 0
        while i + 4 <= r:
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            s3 = 0.0
            for j in range(c):
                xj = x[j]
                s0 += A[i, j] * xj
                s1 += A[i + 1, j] * xj
                s2 += A[i + 2, j] * xj
                s3 += A[i + 3, j] * xj
            out[i] = b[i] + s0
            out[i + 1] = b[i + 1] + s1
            out[i + 2] = b[i + 2] + s2
            out[i + 3] = b[i + 3] + s3
            i += 4
        while i < r:
            s = 0.0
            for j in range(c):
                s += A[i, j] * x[j]
            out[i] = b[i] + s
            i += 1
        return out
    return impl


@overload(linalg.axpy, jit_options=_JIT)  # no contraction: the product rounded, then added, as the reference
def _axpy(a, x, y):
    def impl(a, x, y):
        for i in range(y.shape[0]):
            y[i] += a * x[i]
        return y
    return impl


@overload(linalg.vecmat, jit_options=_LA)
def _vecmat(x, A, out):
    def impl(x, A, out):
        r, c = A.shape
        for j in range(c):
            out[j] = 0.0
        for i in range(r):  # axpys along A's contiguous rows
            xi = x[i]
            for j in range(c):
                out[j] += xi * A[i, j]
        return out
    return impl


@overload(linalg.matmul, jit_options=_LA)
def _matmul(A, B, out):
    def impl(A, B, out):
        r, k = A.shape
        c = B.shape[1]
        for i in range(r):
            for j in range(c):
                out[i, j] = 0.0
            for t in range(k):
                a = A[i, t]
                for j in range(c):
                    out[i, j] += a * B[t, j]
        return out
    return impl


@overload(linalg.matmul_tn, jit_options=_LA)
def _matmul_tn(A, B, out):
    def impl(A, B, out):
        k, r = A.shape
        c = B.shape[1]
        for i in range(r):
            for j in range(c):
                out[i, j] = 0.0
        for t in range(k):
            for i in range(r):
                a = A[t, i]
                for j in range(c):
                    out[i, j] += a * B[t, j]
        return out
    return impl


@overload(linalg.rank1, jit_options=_LA)
def _rank1(A, rho, x, y):
    def impl(A, rho, x, y):
        r, c = A.shape
        if rho == 1.0:
            for i in range(r):
                xi = x[i]
                for j in range(c):
                    A[i, j] += xi * y[j]
        else:
            for i in range(r):
                xi = x[i]
                for j in range(c):
                    A[i, j] = rho * A[i, j] + xi * y[j]
        return A
    return impl


@overload(linalg.rank1_sym, jit_options=_LA)
def _rank1_sym(A, rho, x):
    def impl(A, rho, x):
        # the upper triangle only, each entry by the expression of _rank1 (the same rounding)
        p = A.shape[0]
        if rho == 1.0:
            for i in range(p):
                xi = x[i]
                for j in range(_U(i), _U(p)):
                    A[i, j] += xi * x[j]
        else:
            for i in range(p):
                xi = x[i]
                for j in range(_U(i), _U(p)):
                    A[i, j] = rho * A[i, j] + xi * x[j]
        return A
    return impl


@register_jitable(**_LA)
def cholesky_loop(M, shift, R):
    """The hand-written Cholesky factor: right-looking, by rows: row k of R from the updated row k of
    the trailing matrix, then the trailing upper triangle minus the outer product of that row (all
    loops along rows).  Returns 0, or k + 1 where the pivot of row k is not positive."""
    n = M.shape[0]
    for i in range(n):
        for j in range(i):
            R[i, j] = 0.0
        for j in range(i, n):
            R[i, j] = M[i, j]
        R[i, i] += shift
    for k in range(n):
        d = R[k, k]
        if not d > 0.0:
            return k + 1
        d = math.sqrt(d)
        R[k, k] = d
        inv = 1.0 / d
        for j in range(_U(k + 1), _U(n)):
            R[k, j] *= inv
        for i in range(_U(k + 1), _U(n)):
            a = R[k, i]
            for j in range(_U(i), _U(n)):
                R[i, j] -= a * R[k, j]
    return 0


#: from this size on the refresh's factor is LAPACK's (dpotrf): ``lhl-mujoco bench --linalg`` measures the
#: hand loop faster below it (no call and copy overhead) and LAPACK's blocked factor faster above
LAPACK_CHOLESKY_FROM = 64
_potrf = _LAPACK().numba_xxpotrf(types.float64)
_D, _LOWER = ord("d"), ord("L")


@register_jitable(**_LA)
def cholesky_lapack(M, shift, R):
    """LAPACK's factor (dpotrf) of M + shift I into the upper triangle of the C-order R (the lower
    triangle of its Fortran view), the rest zeroed.  Returns 0, or the order of the leading minor
    that is not positive definite."""
    n = M.shape[0]
    for i in range(n):
        for j in range(n):
            R[i, j] = M[i, j]
        R[i, i] += shift
    info = _potrf(_D, _LOWER, n, R.ctypes, n)
    for i in range(n):
        for j in range(i):
            R[i, j] = 0.0
    return info


@overload(linalg.cholesky, jit_options=_LA)
def _cholesky(M, shift, R):
    def impl(M, shift, R):
        if M.shape[0] >= LAPACK_CHOLESKY_FROM:
            return cholesky_lapack(M, shift, R)
        return cholesky_loop(M, shift, R)
    return impl


@overload(linalg.cho_solve, jit_options=_LA)
def _cho_solve(R, r, out):
    def impl(R, r, out):
        # R^T y = r, then R x = y, four rows of R per pass: the forward substitution as axpys along
        # four rows of R sharing each load of y's tail, the backward one as four dot products along
        # rows sharing each load of x; halves the dependency chain of the plain row-by-row loops
        n = r.shape[0]
        for i in range(n):
            out[i] = r[i]
        k = 0
        while k + 4 <= n:
            y0 = out[k] / R[k, k]
            y1 = (out[k + 1] - R[k, k + 1] * y0) / R[k + 1, k + 1]
            y2 = (out[k + 2] - R[k, k + 2] * y0 - R[k + 1, k + 2] * y1) / R[k + 2, k + 2]
            y3 = (out[k + 3] - R[k, k + 3] * y0 - R[k + 1, k + 3] * y1 - R[k + 2, k + 3] * y2) / R[k + 3, k + 3]
            out[k] = y0
            out[k + 1] = y1
            out[k + 2] = y2
            out[k + 3] = y3
            for j in range(_U(k + 4), _U(n)):
                out[j] -= y0 * R[k, j] + y1 * R[k + 1, j] + y2 * R[k + 2, j] + y3 * R[k + 3, j]
            k += 4
        while k < n:
            yk = out[k] / R[k, k]
            out[k] = yk
            for j in range(_U(k + 1), _U(n)):
                out[j] -= yk * R[k, j]
            k += 1
        i = n - 1
        while i >= 3:
            s0 = out[i - 3]
            s1 = out[i - 2]
            s2 = out[i - 1]
            s3 = out[i]
            for j in range(_U(i + 1), _U(n)):
                xj = out[j]
                s0 -= R[i - 3, j] * xj
                s1 -= R[i - 2, j] * xj
                s2 -= R[i - 1, j] * xj
                s3 -= R[i, j] * xj
            x3 = s3 / R[i, i]
            x2 = (s2 - R[i - 1, i] * x3) / R[i - 1, i - 1]
            x1 = (s1 - R[i - 2, i - 1] * x2 - R[i - 2, i] * x3) / R[i - 2, i - 2]
            x0 = (s0 - R[i - 3, i - 2] * x1 - R[i - 3, i - 1] * x2 - R[i - 3, i] * x3) / R[i - 3, i - 3]
            out[i] = x3
            out[i - 1] = x2
            out[i - 2] = x1
            out[i - 3] = x0
            i -= 4
        while i >= 0:
            s = out[i]
            for j in range(_U(i + 1), _U(n)):
                s -= R[i, j] * out[j]
            out[i] = s / R[i, i]
            i -= 1
        return out
    return impl


@register_jitable(inline="always", **_LA)
def _rotate_row(R, x, k, n):
    """Row k of the rank-one update of the upper factor R by x (both in place): the rotation that
    zeroes x[k] against R[k, k], applied along the rest of row k and x."""
    rkk = R[k, k]
    xk = x[k]
    r = math.sqrt(rkk * rkk + xk * xk)
    c = r / rkk
    s = xk / rkk
    ic = 1.0 / c
    R[k, k] = r
    for j in range(_U(k + 1), _U(n)):
        v = (R[k, j] + s * x[j]) * ic
        R[k, j] = v
        x[j] = c * x[j] - s * v


@overload(linalg.chol_update, jit_options=_LA)
def _chol_update(R, x):
    def impl(R, x):
        n = x.shape[0]
        for k in range(n):
            _rotate_row(R, x, k, n)
        return R
    return impl


@overload(linalg.chol_update_scaled, jit_options=_LA)
def _chol_update_scaled(R, s, x):
    def impl(R, s, x):
        # row k of the upper triangle scaled (stored), then its rotation as in chol_update: the same
        # products and the same update as the two calls, in one sweep over R
        n = x.shape[0]
        for k in range(n):
            for j in range(_U(k), _U(n)):
                R[k, j] = R[k, j] * s
            _rotate_row(R, x, k, n)
        return R
    return impl


_COMPILED_PRIMITIVES = {"quad", "matvec", "gemv", "axpy", "vecmat", "matmul", "matmul_tn", "rank1", "rank1_sym", "cholesky",
                        "cho_solve", "chol_update", "chol_update_scaled"}
assert _COMPILED_PRIMITIVES == set(kernel.PRIMITIVES), "every primitive of core.linalg needs its compiled form here"


# ----------------------------------------------------------------------------- the cache
def _sources() -> list[str]:
    """The modules the compiled step is made of: every module with a kernel or a primitive, and this one."""
    mods = {fn.__module__ for fn in kernel.KERNELS} | {fn.__module__ for fn in kernel.PRIMITIVES.values()}
    return sorted(mods | {"lhl_mujoco.core.kernel", __name__})


@functools.cache
def source_stamp() -> str:
    """SHA-256 of the sources of the compiled step (and of numba's version): the on-disk cache's key."""
    import numba  # noqa: PLC0415 - the version only

    h = hashlib.sha256(numba.__version__.encode())
    for name in _sources():
        h.update(name.encode())
        h.update(inspect.getsource(sys.modules[name]).encode())
    return h.hexdigest()


@functools.cache
def _source_keyed_cache(stamp):
    """numba's ``FunctionCache`` with every locator's source stamp replaced by ``stamp()``: numba's
    ``NUMBA_CACHE_DIR`` when set (first, as in numba), the in-tree ``__pycache__`` beside the source,
    and the user-wide directory (an installed, read-only package), each invalidated by any change in
    the sources that ``stamp`` hashes."""

    class DirLocator(caching.UserProvidedCacheLocator):
        def get_source_stamp(self):
            return stamp()

    class TreeLocator(caching.InTreeCacheLocator):
        def get_source_stamp(self):
            return stamp()

    class UserLocator(caching.UserWideCacheLocator):
        def get_source_stamp(self):
            return stamp()

    class Impl(caching.CompileResultCacheImpl):
        _locator_classes = [DirLocator, TreeLocator, UserLocator]

    class Cache(caching.FunctionCache):
        _impl_class = Impl

    return Cache


def _cached(dispatcher, stamp=source_stamp):
    """``dispatcher`` with the source-keyed on-disk cache (numba's ``cache=True``, keyed on ``stamp()``,
    by default the compiled step's sources, instead of one file)."""
    dispatcher._cache = _source_keyed_cache(stamp)(dispatcher.py_func)
    return dispatcher


# ----------------------------------------------------------------------------- the context
@structref.register
class _ContextType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class Context(structref.StructRefProxy):
    """The step's context (:data:`lhl_mujoco.core.step.FIELDS`) as a numba structref: it holds the
    same array objects as the controller's state, so the compiled kernels update them in place."""


structref.define_proxy(Context, _ContextType, list(step.FIELDS))

_args = ", ".join(f"a{i}" for i in range(len(step.FIELDS)))
_namespace = {"Context": Context, "__name__": __name__}
# one positional argument per field; compiled with this file's name, so numba can cache it here
exec(compile(f"def new_context({_args}):\n    return Context({_args})\n", __file__, "exec"), _namespace)  # noqa: S102
# built through a cached kernel: the proxy's own constructor compiles anew in every process (~1 s)
new_context = _cached(njit(**_JIT)(_namespace["new_context"]))

act_entry = _cached(njit(**_JIT)(step.act_step))
learn_entry = _cached(njit(**_JIT)(step.learn_step))


def _in_cache(dispatcher, sig) -> bool:
    """Whether the on-disk cache holds ``dispatcher`` compiled for ``sig`` (True when unknown)."""
    try:
        return any(key[0] == sig for key in dispatcher._cache._cache_file._load_index())
    except Exception:  # pragma: no cover - numba's cache internals changed: no announcement
        return True


@contextlib.contextmanager
def _compile_lock(dispatcher):
    """An exclusive lock beside the cache (fcntl), so that worker processes started together compile
    the step once and the others load it from the cache; a no-op where there is no fcntl."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = os.path.join(dispatcher._cache.cache_path, ".lhl-compile.lock")
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def prune_cache(dispatcher) -> list[str]:
    """Remove the on-disk cache files of ``dispatcher``'s function left by earlier versions of its
    source (its index and data files under another line number: numba names them
    ``<module>.<function>-<line>.pyXY[.N].nbi/.nbc`` and never removes the old ones).  Only files
    of that function, in its own cache directory, are touched.

    Parameters
    ----------
    dispatcher : numba Dispatcher
        A compiled entry with the source-keyed cache.

    Returns
    -------
    list of str
        The files removed.
    """
    removed = []
    try:
        folder = dispatcher._cache.cache_path
        index = dispatcher._cache._cache_file._index_name  # <module>.<function>-<line>.pyXY.nbi
        base = index[: -len(".nbi")]
        stem = base.rsplit("-", 1)[0] + "-"
        suffix = base[len(stem):].split(".", 1)[1]  # pyXY: another Python's files are left alone
        for name in os.listdir(folder):
            if not name.startswith(stem) or not name.endswith((".nbi", ".nbc")) or name.startswith(base + "."):
                continue
            line, _, rest = name[len(stem):].partition(".")
            if line.isdigit() and rest.startswith(suffix + "."):
                os.remove(os.path.join(folder, name))
                removed.append(name)
    except (AttributeError, OSError, IndexError):  # pragma: no cover - numba's cache internals changed, or a read-only tree
        pass
    return removed


def _direct(dispatcher, args):
    """The compiled overload of ``dispatcher`` for arguments typed like ``args``: a callable that
    skips the dispatcher's per-call type resolution (~1 us for a structref argument, more than
    the actor's arithmetic).  It trusts its arguments' types: the controller passes only arrays it
    made or converted (float64, C-contiguous, 1-D where a vector is expected).  The first call in
    a process compiles or loads it under :func:`_compile_lock`, and says so when it compiles."""
    sig = tuple(numba_typeof(a) for a in args)
    if sig in dispatcher.overloads:
        return dispatcher.overloads[sig].entry_point
    with _compile_lock(dispatcher):
        if not _ANNOUNCED and not _in_cache(dispatcher, sig):
            _ANNOUNCED.append(sig)
            print("lhl-mujoco: compiling the controller step, once for these network shapes (1-3 min; then cached on disk)",
                  file=sys.stderr, flush=True)
        with warnings.catch_warnings():  # numba's advice on its own codegen ('@' on strided slices) is not the user's
            warnings.simplefilter("ignore", NumbaPerformanceWarning)
            entry = dispatcher.compile(sig)
        prune_cache(dispatcher)
        return entry


_ANNOUNCED: list = []  # the first compile of this process was announced


class Compiled:
    """``bind(context)`` -> (compiled context, act, learn) for :meth:`LHLController._bind`."""

    name = "numba"

    def bind(self, bag):
        """The compiled context of a step context, and the compiled act / learn bound to it.

        Parameters
        ----------
        bag : StepContext
            The reference context (:class:`lhl_mujoco.core.step.StepContext`).

        Returns
        -------
        tuple
            (compiled context, act, learn).
        """
        ctx = new_context(*bag.values())
        n, m = bag.n, bag.m
        v, f, g = np.zeros(n), np.zeros(m), np.zeros((n, m))
        act = _lazy(act_entry, (ctx, v, v, 0, 0, np.zeros((2, m)), 0, True, f, f))
        learn = _lazy(learn_entry, (ctx, v, v, f, v, v, g, 0, 0, 0, np.zeros(4), f))
        return ctx, act, learn


def _lazy(dispatcher, args):
    """:func:`_direct` of ``dispatcher`` for ``args``' types: the compiled entry where this process has it,
    else a callable that compiles (or loads) it on its first call.  A closed loop on the compiled route
    (:mod:`lhl_mujoco.backends.numba_loop`) may never call act() or learn() from Python: then neither
    is compiled (each costs 20-100 CPU-s cold)."""
    sig = tuple(numba_typeof(a) for a in args)
    if sig in dispatcher.overloads:
        return dispatcher.overloads[sig].entry_point
    entry = None

    def first(*a):
        nonlocal entry
        if entry is None:
            entry = _direct(dispatcher, args)
        return entry(*a)

    return first


compiled = Compiled()
