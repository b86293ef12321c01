"""The closed loop on a MuJoCo plant, compiled: the learning controller's samples with no Python between them.

On the callback route (:mod:`lhl_mujoco.plants.callback`) each sample is: u(k) computed once from the
state at the sample's start, written to ``data.ctrl`` and held over the sample's ``mj_step`` calls,
then learn() on the transition.  Through Python that costs the callback's call from C, the
dispatcher's unboxing of the step's arrays twice, the plant's checks and conversions and the
record's writes: more than the controller's arithmetic on the paper arm.  :func:`closed_window`
runs a stretch of those samples as one compiled loop -- the act kernel of
:mod:`lhl_mujoco.core.step` (with the controller's probing-noise draws), the actuator clip,
MuJoCo's pre-step state saved, ``substeps`` ``mj_step`` calls through their C address, MuJoCo's
bad-state warnings and the state's range checked, g(x) (the paper arm's, or MuJoCo's
``mj_fwdPosition`` + ``mj_solveM`` on the plant's scratch data, as
:func:`~lhl_mujoco.plants.model.mujoco_input_matrix`), the learn kernel, and every trace into the
record's arrays -- the Python loop's arithmetic in its order.  The act and learn kernels are called
as the compiled entries ``numba_step.act_entry`` / ``learn_entry`` themselves, not inlined into this
loop: they are compiled once for both routes (a cold compile of the loop no longer compiles them a
second time), and the same machine code runs on both, so the paper arm's record (stable, lifelong-rbf
across a switch) is the Python callback route's to the bit.  What the loop computes itself (the clip,
g(x) from MuJoCo) follows the Python route's order; tests/backends/test_native_loop.py judges the
records up to rounding (1e-8 relative to each trace's largest value).

The control is computed where the callback would compute it: at the sample's start, before the
first ``mj_step`` reads ``ctrl`` (MuJoCo calls ``mjcb_control`` after the position and velocity
stages, which do not change qpos, qvel or time).  No callback is installed while the window runs
(:func:`lhl_mujoco.plants.native.native_ready`), so ``mj_step`` runs no Python.

The window stops *before* any sample that needs Python: a task switch, a probe checkpoint, a
diagnostics step, a rank check of the replay stack, the end of the pre-drawn noise block; and at a
sample where anything is unusual (the act kernel's status, a non-finite control, MuJoCo's warnings,
a state beyond MuJoCo's range or the rollout's divergence bound): the plant is put back to the
sample's start and the Python loop runs that sample, which then words (or raises) exactly what it
always did.  A failed learn kernel (it changed the state before it failed) is handed back with its
status for the controller to word.
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import math
import sys
import warnings

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.errors import NumbaPerformanceWarning
from numba.extending import intrinsic, register_jitable

from lhl_mujoco.backends import numba_rollout, numba_step
from lhl_mujoco.core import step
from lhl_mujoco.core.controller import NOISE_BLOCK, LHLController
from lhl_mujoco.errors import ControllerDiverged

#: MuJoCo's mjMAXVAL: a state beyond it is a diverged plant (lhl_mujoco.plants.model.MAX_VALUE)
MAX_VALUE = float(mujoco.mjMAXVAL)

__all__ = ["DONE", "REPLAY", "LEARN_FAILED", "NativeLoop", "closed_window", "window_entry"]

#: the window reached its stop
DONE = 0
#: the sample at the returned step needs the Python loop (the plant is at that sample's start)
REPLAY = 1
#: the learn kernel failed at the returned step (its status in ``res[1]``)
LEARN_FAILED = 2


@intrinsic
def _call_state(typingctx, fn, model, data, state, spec):
    """``((void (*)(void*, void*, double*, int)) fn)(model, data, state, spec)``: mj_getState / mj_setState."""
    sig = types.void(types.uint64, types.uint64, types.uint64, types.uint64, types.int64)

    def codegen(context, builder, signature, args):
        f, mp, dp, sp, spec_ = args
        vp = ir.IntType(8).as_pointer()
        dbl = ir.DoubleType().as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp, dbl, i32])
        builder.call(builder.inttoptr(f, fnty.as_pointer()),
                     [builder.inttoptr(mp, vp), builder.inttoptr(dp, vp), builder.inttoptr(sp, dbl), builder.trunc(spec_, i32)])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _call_solve(typingctx, fn, model, data, x, y, n):
    """``((void (*)(void*, void*, double*, const double*, int)) fn)(model, data, x, y, n)``: mj_solveM."""
    sig = types.void(types.uint64, types.uint64, types.uint64, types.uint64, types.uint64, types.int64)

    def codegen(context, builder, signature, args):
        f, mp, dp, xp, yp, n_ = args
        vp = ir.IntType(8).as_pointer()
        dbl = ir.DoubleType().as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp, dbl, dbl, i32])
        builder.call(builder.inttoptr(f, fnty.as_pointer()),
                     [builder.inttoptr(mp, vp), builder.inttoptr(dp, vp), builder.inttoptr(xp, dbl), builder.inttoptr(yp, dbl),
                      builder.trunc(n_, i32)])
        return context.get_dummy_value()

    return sig, codegen


@register_jitable
def _sample(u, clip, lo, hi, qpos, qvel, ctrl, warn, bad, before, maxval, lim, substeps, fns, model, data, s_ptr, spec, x1):
    """One sample of the plant with the control ``u`` (clipped in place to [lo, hi] when ``clip``), as
    MujocoPlant.step and the callback route run it: the pre-step state saved, ``substeps`` mj_step calls, the
    new state into ``x1``.  Returns 1 if ``u`` was clipped, else 0; or -1 (the plant put back, ``x1`` NaN)
    for a non-finite ``u``, a bad-state warning of MuJoCo, or a state beyond mjMAXVAL or ``lim``."""
    m = u.shape[0]
    nq = qpos.shape[0]
    nv = qvel.shape[0]
    nb = bad.shape[0]
    for j in range(m):
        if not math.isfinite(u[j]):
            return -1
    was_clipped = 0
    if clip:
        for j in range(m):
            v = min(max(u[j], lo[j]), hi[j])
            if v != u[j]:
                was_clipped = 1
            u[j] = v
    _call_state(fns[1], model, data, s_ptr, spec)
    for j in range(m):
        ctrl[j] = u[j]
    for j in range(nb):
        before[j] = warn[bad[j]]
    for _ in range(substeps):
        numba_rollout._call_step(fns[0], model, data)
    flagged = False
    for j in range(nb):
        if warn[bad[j]] > before[j]:
            flagged = True
    for j in range(nq):
        x1[j] = qpos[j]
    for j in range(nv):
        x1[nq + j] = qvel[j]
    ok = True
    for j in range(nq + nv):
        if not (x1[j] <= maxval and x1[j] >= -maxval and x1[j] <= lim and x1[j] >= -lim):  # False for NaN
            ok = False
    if flagged or not ok:
        _call_state(fns[2], model, data, s_ptr, spec)
        for j in range(nq + nv):
            x1[j] = np.nan
        return -1
    return was_clipped


def _pd_window(K, r, stop, xd, qpos, qvel, ctrl, warn, bad, clip, lo, hi, maxval, lim, substeps, fns, model, data, saved,
               spec, X, U, u, e, res):
    """The record's rows r, ... < ``stop`` under u0 = -K (x - x_d) (runs/baselines.PDController, which learns
    nothing); ``res`` gets [samples run, 0, samples clipped, the row reached]; returns DONE or REPLAY."""
    n = e.shape[0]
    m = u.shape[0]
    before = np.zeros(bad.shape[0], np.int64)
    s_ptr = saved.ctypes.data
    done = 0
    clipped = 0
    status = DONE
    while r < stop:
        x = X[r]
        xr = xd[r]
        for j in range(n):
            e[j] = x[j] - xr[j]
        for i in range(m):
            t = 0.0
            for j in range(n):
                t += -K[i, j] * e[j]
            u[i] = t
        got = _sample(u, clip, lo, hi, qpos, qvel, ctrl, warn, bad, before, maxval, lim, substeps, fns, model, data, s_ptr, spec,
                      X[r + 1])
        if got < 0:
            status = REPLAY
            break
        clipped += got
        uk = U[r]
        for j in range(m):
            uk[j] = u[j]
        r += 1
        done += 1
    res[0] = done
    res[2] = clipped
    res[3] = r
    return status


def _closed_window(c, r, k, task_k, stop, noise, i_noise, xd, xdn, g, rank,
                   qpos, qvel, ctrl, warn, bad, clip, lo, hi, maxval, lim, substeps, fns, model, data, saved, spec,
                   g_mujoco, scratch, s_qpos, s_qvel, moment, rownnz, rowadr, colind, gain, Bt, MinvBt, dt,
                   X, U, FF, TD, UT, CN, AN, IT, u, u_hat, out, ut, res):
    """The record's rows r, r+1, ... < ``stop`` of the closed loop (the controller's global step k and
    task-local step task_k at row r); ``X[r]`` holds the state and the plant is at it.  ``res`` gets
    [samples run, the failed learn status, samples clipped, the row reached]; returns DONE, REPLAY or
    LEARN_FAILED."""
    nv = qvel.shape[0]
    m = u.shape[0]
    before = np.zeros(bad.shape[0], np.int64)
    f_pos, f_solve = fns[3], fns[4]
    s_ptr = saved.ctypes.data
    done = 0
    clipped = 0
    status = DONE
    i_n = i_noise
    while r < stop:
        x = X[r]
        if numba_step.act_entry(c, x, xd[r], k, task_k, noise, i_n, True, u, u_hat) != step.OK:
            status = REPLAY
            break
        got = _sample(u, clip, lo, hi, qpos, qvel, ctrl, warn, bad, before, maxval, lim, substeps, fns, model, data, s_ptr, spec,
                      X[r + 1])
        if got < 0:
            status = REPLAY
            break
        clipped += got
        x1 = X[r + 1]
        uk = U[r]
        for j in range(m):
            uk[j] = u[j]
            FF[r, j] = u_hat[j]
        if g_mujoco:  # mujoco_input_matrix(model, scratch, x, dt)
            for j in range(nv):
                s_qpos[j] = x[j]
                s_qvel[j] = x[nv + j]
            numba_rollout._call_step(f_pos, model, scratch)
            for i in range(m):
                for j in range(nv):
                    Bt[i, j] = 0.0
                a = rowadr[i]
                for t in range(rownnz[i]):
                    Bt[i, colind[a + t]] = moment[a + t]
                for j in range(nv):
                    Bt[i, j] = Bt[i, j] * gain[i]
            _call_solve(f_solve, model, scratch, MinvBt.ctypes.data, Bt.ctypes.data, m)
            dt2 = dt * dt
            for j in range(nv):
                for i in range(m):
                    g[j, i] = dt2 * MinvBt[i, j]
                    g[nv + j, i] = dt * MinvBt[i, j]
        s = numba_step.learn_entry(c, x, xd[r], uk, x1, xdn[r], g, k, task_k, rank, out, ut)
        if s != step.OK:
            res[1] = s
            status = LEARN_FAILED
            break
        TD[r] = out[0]
        IT[r] = out[1]
        CN[r] = out[2]
        AN[r] = out[3]
        for j in range(m):
            UT[r, j] = ut[j]
        r += 1
        k += 1
        task_k += 1
        i_n += 1
        done += 1
    res[0] = done
    res[2] = clipped
    res[3] = r
    return status


# ----------------------------------------------------------------------------- the cache
@functools.cache
def _stamp() -> str:
    h = hashlib.sha256(numba_rollout._stamp().encode())
    h.update(inspect.getsource(sys.modules[__name__]).encode())
    return h.hexdigest()


_entry = numba_step._cached(njit(**numba_step._JIT)(_closed_window), _stamp)
_pd_entry = numba_step._cached(njit(**numba_step._JIT)(_pd_window), _stamp)
_direct: dict = {}


def window_entry(args, entry=_entry):
    """The compiled :func:`_closed_window` (or ``entry``, the compiled :func:`_pd_window`) for the types of
    ``args`` (its arguments in order), compiled on first use (under the step's compile lock, cached on
    disk).  Resolving the types costs ~10 us per array argument (numba's ``typeof``), ~0.5 ms for a
    window's arguments, so :class:`NativeLoop` resolves them once and calls the entry it gets.

    Parameters
    ----------
    args : tuple
        The arguments of the window.
    entry : numba Dispatcher
        The window.

    Returns
    -------
    callable
        The compiled window for arguments typed as ``args``.
    """
    sig = tuple(numba_step.numba_typeof(a) for a in args)
    f = _direct.get((entry, sig))
    if f is None:
        with numba_step._compile_lock(entry):
            if entry is _entry and not numba_step._ANNOUNCED and not numba_step._in_cache(entry, sig):
                numba_step._ANNOUNCED.append(sig)
                print("lhl-mujoco: compiling the closed loop, once for these network shapes (1-3 min; then cached on disk)",
                      file=sys.stderr, flush=True)
            with warnings.catch_warnings():  # numba's advice on its own codegen is not the user's (as numba_step._direct)
                warnings.simplefilter("ignore", NumbaPerformanceWarning)
                f = _direct[(entry, sig)] = entry.compile(sig)
            numba_step.prune_cache(entry)
    return f


def closed_window(args, entry=_entry) -> int:
    """Run :func:`_closed_window` (or ``entry``, the compiled :func:`_pd_window`) on ``args`` (its arguments
    in order) through :func:`window_entry`.

    Parameters
    ----------
    args : tuple
        The arguments of the window.
    entry : numba Dispatcher
        The window.

    Returns
    -------
    int
        DONE, REPLAY or LEARN_FAILED.
    """
    return window_entry(args, entry)(*args)


class NativeLoop:
    """Runs stretches of a rollout's samples through :func:`closed_window` (see the module's text).

    Build it with :meth:`prepare`; :meth:`run` then runs the samples from k up to a stop.

    Parameters
    ----------
    controller : LHLController
        The controller, on the compiled backend.
    handles : dict
        The plant's handles (:func:`lhl_mujoco.plants.native.loop_handles`).
    traces : dict
        The record's arrays the samples are written into: X, U, feedforward, td, u_tilde, critic_norm,
        actor_norm, inner_iterations, replay_rank, replay_sigma_min.
    xd, xd_next : numpy.ndarray of shape (K, n)
        The reference per sample and the one each transition continues.
    divergence_state : float
        The rollout's bound on |x|.
    pd_gain : numpy.ndarray of shape (m, n), optional
        The controller is the fixed policy u = -K (x - x_d) with this K (runs/baselines.PDController).
    """

    def __init__(self, controller, handles: dict, traces: dict, xd, xd_next, divergence_state: float, pd_gain=None):
        self.controller = controller
        self.K = None if pd_gain is None else np.ascontiguousarray(pd_gain, float)
        self.h = handles
        self.t = traces
        self.xd = np.ascontiguousarray(xd, float)
        self.xdn = np.ascontiguousarray(xd_next, float)
        self.lim = float(divergence_state)
        m, n = (controller.m, controller.n) if pd_gain is None else self.K.shape
        self._u, self._uh, self._ut = np.zeros(m), np.zeros(m), np.zeros(m)
        self._out, self._res = np.zeros(4), np.zeros(4, np.int64)
        self._g = np.zeros((n, m))
        # the compiled window for this loop's argument types, and the context it was resolved for: every
        # other argument keeps its type for the loop's life (the same arrays, or the noise block redrawn)
        self._fn, self._fn_ctx = None, None

    @classmethod
    def prepare(cls, controller, handles: dict | None, reason: str, traces: dict, xd, xd_next, divergence_state: float,
                pd_gain=None):
        """A NativeLoop for ``controller`` on the plant of ``handles``, or (None, why not in one line).

        Parameters
        ----------
        controller : object
            The rollout's controller.
        handles : dict or None
            :func:`lhl_mujoco.plants.native.loop_handles`'s handles (None: ``reason`` says why not).
        reason : str
            Why there are no handles.
        traces : dict
            The record's arrays (see the class).
        xd, xd_next : numpy.ndarray
            The references.
        divergence_state : float
            The rollout's bound on |x|.
        pd_gain : numpy.ndarray of shape (m, n), optional
            ``controller`` is the fixed policy u = -K (x - x_d) with this K (runs/baselines.PDController).

        Returns
        -------
        tuple of (NativeLoop or None, str)
        """
        if pd_gain is not None:
            if handles is None:
                return None, reason
            return cls(controller, handles, traces, xd, xd_next, divergence_state, pd_gain), ""
        if type(controller) is not LHLController:
            return None, f"the controller is a {type(controller).__name__}, not an LHLController"
        if controller.backend != "numba":
            return None, f"backend {controller.backend!r} runs the step in Python"
        if controller.config.actor.pi_block > 0:
            return None, "actor.pi_block: the policy-improvement batch runs in Python"
        if handles is None:
            return None, reason
        return cls(controller, handles, traces, xd, xd_next, divergence_state), ""

    def run(self, k: int, stop: int):
        """Run samples k, k+1, ... before ``stop`` (fewer: see the module's text).

        Parameters
        ----------
        k : int
            The first sample (a row of the record); X[k] holds x(k) and the plant is at it.
        stop : int
            The first sample not to run.

        Returns
        -------
        tuple of (int, callable or None, bool)
            The sample reached; where the learn kernel failed there, a thunk raising the controller's
            error (else None); whether that sample is to run in Python (the compiled loop handed it back).
        """
        c, h, t = self.controller, self.h, self.t
        if self.K is not None:
            return self._run_pd(k, stop)
        st = c.state
        if c.broken is not None:
            return k, None, True
        if st.epoch != c._bound:
            c._bind()
        if c._nz_i == NOISE_BLOCK:
            c._draw_noise()
        every = c.rank_every
        kc = st.k  # the controller's global step at row k of the record
        # up to the next rank check (learn() runs it after the steps kc % every == 0), within the noise block
        stop = min(stop, k + (-(-kc // every) * every - kc) + 1, k + NOISE_BLOCK - c._nz_i)
        if stop <= k:
            return k, None, False
        i0, k_task = c._nz_i, st.task_k
        g = c._g_scratch if c._g_dt > 0.0 else self._g
        res = self._res
        args = (c._ctx, int(k), int(kc), int(k_task), int(stop), c._nz, int(i0), self.xd, self.xdn, g, int(st.rank[0]),
                h["qpos"], h["qvel"], h["ctrl"], h["warn"], h["bad"], h["clip"], h["lo"], h["hi"], MAX_VALUE, self.lim,
                h["substeps"], h["fns"], h["model"], h["data"], h["saved"], h["spec"],
                h["g_mujoco"], h["scratch"], h["s_qpos"], h["s_qvel"], h["moment"], h["rownnz"], h["rowadr"], h["colind"],
                h["gain"], h["Bt"], h["MinvBt"], h["dt"],
                t["X"], t["U"], t["feedforward"], t["td"], t["u_tilde"], t["critic_norm"], t["actor_norm"],
                t["inner_iterations"], self._u, self._uh, self._out, self._ut, res)
        if self._fn is None or self._fn_ctx is not c._ctx:
            self._fn, self._fn_ctx = window_entry(args), c._ctx
        status = self._fn(*args)
        n, k1 = int(res[0]), int(res[3])
        h["plant"].clipped += int(res[2])
        c._nz_i = i0 + n
        st.k += n
        st.task_k += n
        if n:
            t["replay_rank"][k:k1] = st.rank[0]
            t["replay_sigma_min"][k:k1] = st.rank[1]
            st.feedforward = t["feedforward"][k1 - 1].copy()
            if (st.k - 1) % every == 0:  # learn()'s rank check after that step; its trace holds the new rank
                st.rank = c.rank_check()
                t["replay_rank"][k1 - 1] = st.rank[0]
                t["replay_sigma_min"][k1 - 1] = st.rank[1]
        if status != LEARN_FAILED:
            return k1, None, status == REPLAY
        # act ran at k1 (its draw used, its u_hat the feedforward) and learn failed having changed the state
        c._nz_i += 1
        st.feedforward = t["feedforward"][k1].copy()
        code = int(res[1])
        args = (t["X"][k1], self.xd[k1], t["U"][k1], t["X"][k1 + 1], self.xdn[k1])

        def fail():
            try:
                c._learn_failed(code, args)
            except (ControllerDiverged, FloatingPointError, np.linalg.LinAlgError) as exc:
                c.broken = getattr(exc, "what", None) or f"{type(exc).__name__}: {exc}"
                raise

        return k1, fail, False

    def _run_pd(self, k: int, stop: int):
        h, t = self.h, self.t
        res = self._res
        args = (self.K, int(k), int(stop), self.xd, h["qpos"], h["qvel"], h["ctrl"], h["warn"], h["bad"], h["clip"], h["lo"],
                h["hi"], MAX_VALUE, self.lim, h["substeps"], h["fns"], h["model"], h["data"], h["saved"], h["spec"],
                t["X"], t["U"], self._u, np.zeros(self.K.shape[1]), res)
        if self._fn is None:
            self._fn = window_entry(args, _pd_entry)
        status = self._fn(*args)
        h["plant"].clipped += int(res[2])
        return int(res[3]), None, status == REPLAY
