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
  the same ``u`` is written to ``data.ctrl`` at every later firing (zero-order hold).
* An exception raised in a callback comes out of ``mj_step`` (4.0.1 re-raises the Python
  exception itself) and aborts the step where it was: raised at the third RK4 stage it
  leaves ``time`` at t + h/2 and qpos/qvel at an intermediate stage.  Here the policy's
  exception is caught inside the callback, the step finishes with the old control, then
  the pre-step integration state (qpos, qvel, act, time, ctrl, warmstart, ...) is
  restored, the callback removed and the ORIGINAL exception re-raised.

The callback ignores every firing outside :meth:`ControlCallback.step` and for any other
MjData (e.g. ``mj_forward`` in a reset, or a scratch MjData), so those leave ``ctrl`` alone.
Nesting is refused: installing while any control callback is set raises RuntimeError.
"""
from __future__ import annotations

from typing import Callable

import mujoco
import numpy as np

from lhl_mujoco.core.checks import check_vector

__all__ = ["ControlCallback", "control_callback", "installed"]

Policy = Callable[[float, np.ndarray], np.ndarray]
_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def installed() -> bool:
    """Whether any MuJoCo control callback is set (by anyone) in this process."""
    return mujoco.get_mjcb_control() is not None


class ControlCallback:
    """Context manager that installs ``policy`` as MuJoCo's control callback for one MjData.

    ``advance`` runs one sample with the current ctrl (default: ``substeps`` x ``mj_step``).
    Attributes after each :meth:`step`: ``last_control`` (the held u), ``n_calls`` (policy
    evaluations so far), ``samples`` (completed samples), ``active``."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, policy: Policy,
                 advance: Callable[[], None] | None = None, substeps: int = 1):
        if not callable(policy):
            raise TypeError(f"policy must be callable as policy(time, state) -> u, got {type(policy).__name__}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self._model, self._data, self._policy = model, data, policy
        self._advance = advance if advance is not None else self._mj_steps
        self._substeps = int(substeps)
        self._fn = self._callback  # one bound-method object, so we can recognise it later
        self._entered = False
        self.active = False
        self._in_step = False
        self._pending = False
        self._error: BaseException | None = None
        self._latched: np.ndarray | None = None
        self.last_control: np.ndarray | None = None
        self.n_calls = 0
        self.samples = 0

    # -- install / remove
    def __enter__(self) -> "ControlCallback":
        if self._entered:
            raise RuntimeError("a ControlCallback can be entered only once; make a new one")
        current = mujoco.get_mjcb_control()
        if current is not None:
            raise RuntimeError(f"a MuJoCo control callback is already installed ({current!r}); nesting is not supported")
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
                u = self._policy(float(d.time), np.concatenate([d.qpos, d.qvel]))
                self._latched = _check_control(u, m.nu)
            except BaseException as exc:  # raised from step() once MuJoCo is done
                self._error = exc
                return
        d.ctrl[:] = self._latched

    def _mj_steps(self) -> None:
        for _ in range(self._substeps):
            mujoco.mj_step(self._model, self._data)

    # -- the Python side
    def step(self) -> np.ndarray:
        """One sample with u = policy(time, x(k)) held; returns x(k+1) = [qpos, qvel]."""
        if not self.active:
            raise RuntimeError("the control callback is not installed (use it inside its `with` block; it is removed after an error)")
        m, d = self._model, self._data
        saved = np.empty(mujoco.mj_stateSize(m, _SPEC))
        mujoco.mj_getState(m, d, saved, _SPEC)
        self._error, self._pending, self._in_step = None, True, True
        failure: BaseException | None = None
        try:
            self._advance()
        except BaseException as exc:
            failure = exc
        finally:
            self._in_step = False
        if self._error is not None:
            failure = self._error
        elif failure is None and self._pending:
            failure = RuntimeError("the control callback did not fire during the step (was it replaced?)")
        if failure is not None:
            mujoco.mj_setState(m, d, saved, _SPEC)
            self._error = None
            self._remove()
            raise failure
        self.last_control = self._latched.copy()
        self.samples += 1
        return np.concatenate([d.qpos, d.qvel])


def _check_control(u, nu: int) -> np.ndarray:
    return check_vector(u, nu, "policy control")


def control_callback(model: mujoco.MjModel, data: mujoco.MjData, policy: Policy,
                     advance: Callable[[], None] | None = None, substeps: int = 1) -> ControlCallback:
    """``with control_callback(model, data, policy) as cb: cb.step()`` -- see :class:`ControlCallback`."""
    return ControlCallback(model, data, policy, advance=advance, substeps=substeps)
