"""A frozen policy's rollout on a MuJoCo plant, compiled: the compiled step's act kernel and
MuJoCo's C ``mj_step`` in one loop, with no Python between the samples.

The continual-learning probes (:mod:`lhl_mujoco.runs.probes`) run a frozen, noise-free copy of the
controller over a short window of each task, tens of thousands of samples per run.  Through the
Python plant wrapper each sample costs the policy call, the plant's checks and the state's
conversions around ``mj_step``; :func:`frozen_window` runs the same sample -- the act kernel of
:mod:`lhl_mujoco.core.step` (as :meth:`LHLController.policy` runs it), the actuator clip, ``substeps``
``mj_step`` calls through their C address, MuJoCo's bad-state warnings, the bound on |x| and the
squared tracking error -- as one compiled loop.  It is the Python loop's arithmetic, in its order
(tests/runs/test_probes.py checks it against that loop).

This module is compiled on first use and cached on disk beside the step
(:mod:`lhl_mujoco.backends.numba_step`), keyed on both modules' sources.
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import math
import sys

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from lhl_mujoco.backends import numba_step
from lhl_mujoco.core import step

__all__ = ["OK", "ACT_FAILED", "CONTROL_NOT_FINITE", "PLANT_DIVERGED", "OUT_OF_BOUND", "frozen_window"]

OK = 0
#: the act kernel returned a status (a bad state or reference): the caller's Python loop words it
ACT_FAILED = 1
#: the policy's control has a NaN/inf entry: the plant would refuse it (the Python loop words it)
CONTROL_NOT_FINITE = 2
#: MuJoCo flagged a bad qpos / qvel / qacc / ctrl, or the state left MuJoCo's range (PlantDiverged)
PLANT_DIVERGED = 3
#: the state left |x| <= the probe's bound
OUT_OF_BOUND = 4


@intrinsic
def _call_step(typingctx, fn, model, data):
    """``((void (*)(void*, void*)) fn)(model, data)``: a C function called through its address
    (the addresses are arguments, so the compiled loop can be cached)."""
    sig = types.void(types.uint64, types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        f, mp, dp = args
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
        builder.call(builder.inttoptr(f, fnty.as_pointer()), [builder.inttoptr(mp, vp), builder.inttoptr(dp, vp)])
        return context.get_dummy_value()

    return sig, codegen


def _frozen_window(c, k, task_k, noise, rows, qpos, qvel, ctrl, warn, bad, clip, lo, hi, bound, substeps,
                   fn, model, data, x, u, u_hat, out):
    """The window's samples j = 0 .. W-1 (W = rows - 1) from the plant's current state: u = policy(x, rows[j])
    (no noise), clipped to [lo, hi] when ``clip``, held over ``substeps`` mj_step calls; the sum of
    ||x(j+1) - rows[j+1]||^2.  ``out`` gets [sum, steps stepped, samples clipped]; returns a status."""
    nq = qpos.shape[0]
    nv = qvel.shape[0]
    m = u.shape[0]
    nb = bad.shape[0]
    before = np.zeros(nb, np.int64)
    for i in range(nq):
        x[i] = qpos[i]
    for i in range(nv):
        x[nq + i] = qvel[i]
    W = rows.shape[0] - 1
    sq = 0.0
    stepped = 0
    clipped = 0
    status = OK
    for j in range(W):
        if step.act_step(c, x, rows[j], k, task_k, noise, 0, False, u, u_hat) != step.OK:
            status = ACT_FAILED
            break
        finite = True
        for i in range(m):
            if not math.isfinite(u[i]):
                finite = False
        if not finite:
            status = CONTROL_NOT_FINITE
            break
        if clip:
            changed = False
            for i in range(m):
                v = min(max(u[i], lo[i]), hi[i])
                if v != u[i]:
                    changed = True
                u[i] = v
            if changed:
                clipped += 1
        for i in range(m):
            ctrl[i] = u[i]
        for i in range(nb):
            before[i] = warn[bad[i]]
        for _ in range(substeps):
            _call_step(fn, model, data)
        flagged = False
        for i in range(nb):
            if warn[bad[i]] > before[i]:
                flagged = True
        ok = True
        for i in range(nq):
            x[i] = qpos[i]
        for i in range(nv):
            x[nq + i] = qvel[i]
        for i in range(nq + nv):
            if not (x[i] <= bound and x[i] >= -bound):  # False for NaN
                ok = False
        if flagged:
            status = PLANT_DIVERGED
            break
        stepped += 1
        if not ok:
            status = OUT_OF_BOUND
            break
        xr = rows[j + 1]
        for i in range(nq + nv):
            e = x[i] - xr[i]
            sq += e * e
    out[0] = sq
    out[1] = stepped
    out[2] = clipped
    return status


# ----------------------------------------------------------------------------- the cache
@functools.cache
def _stamp() -> str:
    h = hashlib.sha256(numba_step.source_stamp().encode())
    h.update(inspect.getsource(sys.modules[__name__]).encode())
    return h.hexdigest()


_entry = numba_step._cached(njit(**numba_step._JIT)(_frozen_window), _stamp)
_direct: dict = {}


def frozen_window(ctx, k, task_k, noise, rows, native, bound, x, u, u_hat, out) -> int:
    """Run one window of the frozen policy on a MuJoCo plant (see :func:`_frozen_window`).

    Parameters
    ----------
    ctx : Context
        The compiled step's context of the frozen controller (:meth:`LHLController.compiled_policy`).
    k, task_k : int
        Its global and task-local step (fixed: it does not learn).
    noise : numpy.ndarray of shape (B, m)
        Any block of draws (the policy adds no noise).
    rows : numpy.ndarray of shape (W + 1, n)
        The reference over the window, C-contiguous.
    native : tuple
        The plant's :meth:`~lhl_mujoco.plants.plant.MujocoPlant.native` handles.
    bound : float
        The bound on |x|.
    x, u, u_hat : numpy.ndarray
        Scratch of shapes (n,), (m,), (m,).
    out : numpy.ndarray of shape (3,)
        Receives [sum of squared errors, samples stepped, samples clipped].

    Returns
    -------
    int
        A status of this module.
    """
    qpos, qvel, ctrl, warn, bad, clip, lo, hi, substeps, fn, model, data = native
    args = (ctx, int(k), int(task_k), noise, rows, qpos, qvel, ctrl, warn, bad, bool(clip), lo, hi, float(bound), int(substeps),
            fn, model, data, x, u, u_hat, out)
    sig = tuple(numba_step.numba_typeof(a) for a in args)
    f = _direct.get(sig)
    if f is None:
        with numba_step._compile_lock(_entry):
            f = _direct[sig] = _entry.compile(sig)
            numba_step.prune_cache(_entry)
    return f(*args)
