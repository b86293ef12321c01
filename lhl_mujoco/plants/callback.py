"""The one owner of MuJoCo's process-global control callback (``mujoco.set_mjcb_control``).

A controller ``policy(time, x) -> u`` (the paper's u(k) = u(X_a(k)), eq (6)) can run inside
MuJoCo as its control callback::

    with control_callback(model, data, policy) as cb:
        for _ in range(K):
            cb.step()            # one sample: mj_step with u computed once and held

Facts about MuJoCo 4.0.1 this module is built around:

* Compiling any model while a Python callback is installed fails ("engine error: Python
  exception raised"), even a no-op one.  So the callback is installed on entry -- after
  the caller compiled its model -- and removed on exit; compile nothing inside the block.
* Under RK4 the callback fires 4 times per ``mj_step`` (stages t, t+h/2, t+h/2, t+h), and once
  per ``mj_step`` for each of several substeps.  The control is therefore *latched*: the
  policy runs on the first firing of each :meth:`ControlCallback.step` (a flag set by that
  call, not a comparison of float times), sees the state at the start of the sample, and
  its ``u`` is written to ``data.ctrl``, which then holds it (zero-order hold): MuJoCo reads
  ctrl but does not write it between the stages or the substeps of a sample.  The callback
  therefore unsets itself once it has latched (the 3 later RK4 firings would cost ~1.5 us each
  and write the same bits) and :meth:`ControlCallback.step` sets it again when the sample is
  done, so between samples, and for anything run by the policy, it is installed.
* An exception raised in a callback comes out of ``mj_step`` (4.0.1 re-raises the Python
  exception itself) and aborts the step where it was: raised at the third RK4 stage it
  leaves ``time`` at t + h/2 and qpos/qvel at an intermediate stage.  Here the policy's
  exception is caught inside the callback, the step finishes with the old control, then
  the pre-step integration state (qpos, qvel, act, time, ctrl, warmstart, ...) is
  restored, the callback removed and the ORIGINAL exception re-raised.

On this route the rollout runs the learning controller's samples between its Python events as one
compiled loop where it can (:mod:`lhl_mujoco.backends.numba_loop`): inside :meth:`ControlCallback.suspended`,
so no Python callback is installed while compiled code calls ``mj_step``; it computes u where the
callback's first firing would (the state at the sample's start, held over its substeps), and hands
any unusual sample back to :meth:`ControlCallback.step`, the reference.

The callback ignores every firing outside :meth:`ControlCallback.step` and for any other
MjData (e.g. ``mj_forward`` in a reset, or a scratch MjData), so those leave ``ctrl`` alone.
Nesting is refused: installing while any control callback is set raises StateError (a RuntimeError).
"""
from __future__ import annotations

import contextlib
import math
from typing import Callable

import mujoco
import numpy as np

from lhl_mujoco.core.checks import check_vector
from lhl_mujoco.errors import ConfigError, ConfigTypeError, StateError

__all__ = ["ControlCallback", "checked_vector", "control_callback", "installed", "is_finite_vector"]

Policy = Callable[[float, np.ndarray], np.ndarray]
_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
_SPEC_INT = int(_SPEC)  # mj_getState takes ~0.35 us less with an int than with the enum
_F64 = np.dtype(np.float64)
_isfinite = math.isfinite


def is_finite_vector(v, shape: tuple) -> bool:
    """True when ``v`` is a float64 ndarray of ``shape`` = (size,) with finite entries: what
    :func:`~lhl_mujoco.core.checks.check_vector` accepts as is.  A sufficient test, in ~0.3 us
    (against ~3 us): a finite sum of plain floats has no NaN/inf term; False sends the caller
    to check_vector, which decides and words the error.

    Parameters
    ----------
    v : object
        The candidate vector.
    shape : tuple of int
        ``(size,)``.

    Returns
    -------
    bool
    """
    return type(v) is np.ndarray and v.dtype is _F64 and v.shape == shape and _isfinite(sum(v.tolist()))


def checked_vector(v, shape: tuple, name: str) -> np.ndarray:
    """``check_vector(v, shape[0], name)`` (a finite float copy of shape ``shape`` = (size,)), with
    :func:`is_finite_vector` as its fast path: the same results and the same errors.

    Parameters
    ----------
    v : array_like
        The vector.
    shape : tuple of int
        ``(size,)``.
    name : str
        Its name in the error message.

    Returns
    -------
    numpy.ndarray of shape ``shape``
        A float64 copy.

    Raises
    ------
    ConfigError
        A wrong size or a non-finite entry.
    """
    if is_finite_vector(v, shape):
        return v.copy()
    return check_vector(v, shape[0], name)


def installed() -> bool:
    """Whether any MuJoCo control callback is set (by anyone) in this process."""
    return mujoco.get_mjcb_control() is not None


class ControlCallback:
    """Context manager that installs ``policy`` as MuJoCo's control callback for one MjData.

    Attributes after each :meth:`step`: ``last_control`` (the held u), ``n_calls`` (policy
    evaluations so far), ``samples`` (completed samples), ``active``.

    Parameters
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
        The data the callback controls (the callback ignores every other MjData).
    policy : callable
        ``policy(time, state) -> u``: time in s, the state [qpos, qvel], the control (nu,);
        called once per sample, at its start, and the control held over its substeps.
    advance : callable, optional
        Runs one sample with the current ctrl (default: ``substeps`` x ``mj_step``); it may return
        the new state [qpos, qvel] (a new array), which :meth:`step` then returns as is.
    substeps : int
        ``mj_step`` calls per sample for the default ``advance`` (default 1).
    state_buffer : numpy.ndarray, optional
        The float64 array of ``mj_stateSize(model, mjSTATE_INTEGRATION)`` entries that :meth:`step`
        saves the pre-step state into (default: its own), e.g. to share it with ``advance``.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, policy: Policy,
                 advance: Callable[[], None] | None = None, substeps: int = 1, state_buffer: np.ndarray | None = None):
        if not callable(policy):
            raise ConfigTypeError(f"policy must be callable as policy(time, state) -> u, got {type(policy).__name__}")
        if int(substeps) != substeps or substeps < 1:
            raise ConfigError(f"substeps must be a positive integer, got {substeps!r}")
        self._model, self._data, self._policy = model, data, policy
        self._advance = advance if advance is not None else self._mj_steps
        self._substeps = int(substeps)
        self._shape_u = (model.nu,)
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl  # views, fetched once (each access builds one)
        size = mujoco.mj_stateSize(model, _SPEC)
        if state_buffer is not None and (not isinstance(state_buffer, np.ndarray) or state_buffer.dtype != np.float64
                                         or state_buffer.shape != (size,) or not state_buffer.flags.c_contiguous):
            raise ConfigError(f"state_buffer must be a contiguous float64 array of shape ({size},)")
        self._saved = np.empty(size) if state_buffer is None else state_buffer  # the pre-step state, reused
        self._fn = self._callback  # one bound-method object, so we can recognise it later
        self._entered = False
        self.active = False
        self._in_step = False
        self._pending = False
        self._error: BaseException | None = None
        self._latched: np.ndarray | None = None
        self._unhooked = False  # unset by the firing that latched, set again by step()
        self.last_control: np.ndarray | None = None
        self.n_calls = 0
        self.samples = 0

    # -- install / remove
    def __enter__(self) -> ControlCallback:
        if self._entered:
            raise StateError("a ControlCallback can be entered only once; make a new one")
        current = mujoco.get_mjcb_control()
        if current is not None:
            raise StateError(f"a MuJoCo control callback is already installed ({current!r}); nesting is not supported")
        mujoco.set_mjcb_control(self._fn)
        self._entered = self.active = True
        return self

    def __exit__(self, *exc) -> None:
        self._remove()

    def _remove(self) -> None:
        if self.active and mujoco.get_mjcb_control() is self._fn:
            mujoco.set_mjcb_control(None)  # the previous callback: nesting is refused, so None
        self.active = False

    # -- the MuJoCo side
    def _callback(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if not self._in_step or d is not self._data or self._error is not None:
            return
        if self._pending:
            self._pending = False
            try:
                self.n_calls += 1
                # x = [qpos, qvel] as a new array, via plain floats (exact; ~0.3 us less than concatenate)
                u = self._policy(float(d.time), np.array(self._qpos.tolist() + self._qvel.tolist()))
                self._latched = checked_vector(u, self._shape_u, "policy control")
            except BaseException as exc:  # raised from step() once MuJoCo is done
                self._error = exc
            self._unhook()
            if self._error is not None:
                return
        self._ctrl[:] = self._latched

    def _unhook(self) -> None:
        """Unset the callback for the rest of the sample (ctrl holds the latched u)."""
        if mujoco.get_mjcb_control() is self._fn:
            mujoco.set_mjcb_control(None)
            self._unhooked = True

    def _rehook(self) -> None:
        if self._unhooked:
            self._unhooked = False
            if mujoco.get_mjcb_control() is None:
                mujoco.set_mjcb_control(self._fn)

    @contextlib.contextmanager
    def suspended(self):
        """Unset the callback for a block in which other MjData are stepped (a probe's plant): it
        would fire, and return at once, at every stage of their steps (4 Python calls per RK4 step).
        Set again on exit; a no-op when it is not installed."""
        mine = self.active and mujoco.get_mjcb_control() is self._fn
        if mine:
            mujoco.set_mjcb_control(None)
        try:
            yield self
        finally:
            if mine and mujoco.get_mjcb_control() is None:
                mujoco.set_mjcb_control(self._fn)

    def _mj_steps(self) -> None:
        for _ in range(self._substeps):
            mujoco.mj_step(self._model, self._data)

    # -- the Python side
    def step(self) -> np.ndarray:
        """One sample with u = policy(time, x(k)) held; returns x(k+1) = [qpos, qvel]."""
        if not self.active:
            raise StateError("the control callback is not installed (use it inside its `with` block; it is removed after an error)")
        m, d, saved = self._model, self._data, self._saved
        mujoco.mj_getState(m, d, saved, _SPEC_INT)
        self._error, self._pending, self._in_step = None, True, True
        failure: BaseException | None = None
        x = None
        try:
            x = self._advance()
        except BaseException as exc:
            failure = exc
        finally:
            self._in_step = False
            self._rehook()
        if self._error is not None:
            failure = self._error
        elif failure is None and self._pending:
            failure = StateError("the control callback did not fire during the step (was it replaced?)")
        if failure is not None:
            mujoco.mj_setState(m, d, saved, _SPEC)
            self._error = None
            self._remove()
            raise failure
        self.last_control = self._latched  # a new array each sample (checked_vector copies)
        self.samples += 1
        return x if type(x) is np.ndarray else np.concatenate((self._qpos, self._qvel))


def control_callback(model: mujoco.MjModel, data: mujoco.MjData, policy: Policy,
                     advance: Callable[[], None] | None = None, substeps: int = 1,
                     state_buffer: np.ndarray | None = None) -> ControlCallback:
    """``with control_callback(model, data, policy) as cb: cb.step()`` -- see :class:`ControlCallback`.

    Parameters
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
        The data the callback controls (the callback ignores every other MjData).
    policy : callable
        ``policy(time, state) -> u``: time in s, the state [qpos, qvel], the control (nu,);
        called once per sample, at its start, and the control held over its substeps.
    advance : callable, optional
        Runs one sample with the current ctrl (default: ``substeps`` x ``mj_step``); it may return
        the new state [qpos, qvel] (a new array), which :meth:`step` then returns as is.
    substeps : int
        ``mj_step`` calls per sample for the default ``advance`` (default 1).
    state_buffer : numpy.ndarray, optional
        The float64 array of ``mj_stateSize(model, mjSTATE_INTEGRATION)`` entries that :meth:`step`
        saves the pre-step state into (default: its own), e.g. to share it with ``advance``.

    Returns
    -------
    ControlCallback
        Not yet installed: ``with`` installs it, and removes it at the block's end.
    """
    return ControlCallback(model, data, policy, advance=advance, substeps=substeps, state_buffer=state_buffer)
