"""The continual-learning options around an :class:`~lhl_mujoco.core.controller.LHLController`:
online switch detection (``switch_detect``, core/switching.py) and actor rehearsal
(``actor.rehearsal``, core/rehearsal.py).

:func:`wrap` returns the controller itself when its config asks for neither, else a
:class:`ContinualController` around it, which the rollout drives like any controller:

* ``act`` is the inner controller's;
* ``learn`` runs the inner step, then the rehearsal steps (when the actor learned at this step),
  then the detector on (x_d(k), x_d(k+1), E_TD(k)); a detection calls the inner ``task_switch()``
  before the next step;
* ``task_switch()``, which the rollout calls at the schedule's switches, does the switch when the
  switches are given, and with a detector only records the step (the scoring needs it).

Everything task-local of the inner controller (consolidation, the task-local noise and learning
windows) then follows the switches that were acted on.  The wrapper's own state (the detector, the
memory) is not part of the inner controller's checkpoint.
"""
from __future__ import annotations

import math

from lhl_mujoco.core.rehearsal import ActorRehearsal
from lhl_mujoco.core.switching import make_detector

__all__ = ["ContinualController", "wrap", "unwrap"]


class ContinualController:
    """An LHL controller with switch detection and / or rehearsal (see the module docstring).

    Parameters
    ----------
    inner : LHLController
        The controller it wraps (its configuration says what to detect and rehearse).
    """

    def __init__(self, inner):
        self.inner = inner
        c = inner.config
        self.detector = make_detector(c, inner.n)
        ac = c.actor
        self.rehearsal = ActorRehearsal(ac.rehearsal, ac.rehearsal_memory, ac.rehearsal_tasks, inner.seed) \
            if ac.rehearsal > 0 else None
        self.given: list[int] = []  # steps k at which the schedule switched (before step k)
        self.detected: list[int] = []  # steps k at which a detected switch took effect (before step k)

    def __getattr__(self, name):  # config, n, m, Q, R, backend, policy, feedforward, ... are the inner's
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def act(self, x, xd, xd_next=None):
        """The inner controller's :meth:`~lhl_mujoco.core.controller.LHLController.act`.

        Parameters
        ----------
        x, xd : array_like of shape (n,)
            The state and the reference at step k.
        xd_next : array_like of shape (n,), optional
            Passed on.

        Returns
        -------
        numpy.ndarray of shape (m,)
        """
        return self.inner.act(x, xd, xd_next)

    def learn(self, x, xd, u, x_next, xd_next, trace=None):
        """The inner controller's :meth:`~lhl_mujoco.core.controller.LHLController.learn`, then a rehearsal
        step while the actor learns, then the switch detector's update (a detected switch is acted on).

        Parameters
        ----------
        x, xd, u, x_next, xd_next, trace
            As :meth:`~lhl_mujoco.core.controller.LHLController.learn`.

        Returns
        -------
        dict or None
            The inner controller's diagnostics.
        """
        inner = self.inner
        ac = inner.config.actor
        rehearse = self.rehearsal is not None and ac.alpha_u > 0 and inner.actor_learns()
        X = inner.augmented(x, xd) if rehearse else None
        td = [math.nan]
        if trace is not None:
            def put(*values):
                td[0] = values[0]
                trace(*values)

            out = inner.learn(x, xd, u, x_next, xd_next, trace=put)
        else:
            out = inner.learn(x, xd, u, x_next, xd_next)
            td[0] = out["td"]
        if rehearse:
            self.rehearsal.observe(X)
            W = self.rehearsal.step(inner.W_a, lambda z: inner.afeat.forward(z)[0][-1], ac.alpha_u, ac.error_clip,
                                    ac.error_clip_mode)
            if W is not inner.W_a:
                inner.W_a = W
                inner.state.epoch += 1  # a backend holding the old array rebinds
        if self.detector is not None and self.detector.update(xd, xd_next, td[0]):
            self.detected.append(int(inner.k))
            self._switch()
        return out

    def task_switch(self):
        """The schedule's switch: acted on when switches are given, only recorded with a detector."""
        self.given.append(int(self.inner.k))
        if self.detector is None:
            self._switch()

    def _switch(self):
        if self.rehearsal is not None:
            self.rehearsal.on_switch(self.inner.feedforward)
        self.inner.task_switch()

    def switch_log(self) -> dict:
        """What was switched on: the mode, the given and the detected steps, the memory's counters."""
        out = {"mode": self.inner.config.switch_detect, "given": list(self.given), "detected": list(self.detected)}
        if self.rehearsal is not None:
            out["rehearsal"] = self.rehearsal.state()
        return out


def wrap(controller):
    """``controller`` itself, or a :class:`ContinualController` around it when its config asks for
    switch detection or rehearsal.

    Parameters
    ----------
    controller : object
        An LHLController (anything else is returned as it is).

    Returns
    -------
    object
    """
    c = getattr(controller, "config", None)
    if c is None or not hasattr(c, "switch_detect"):
        return controller
    if c.switch_detect != "given" or c.actor.rehearsal > 0:
        return ContinualController(controller)
    return controller


def unwrap(controller):
    """The LHL controller inside a :class:`ContinualController` (anything else: itself).

    Parameters
    ----------
    controller : object
        An LHLController (anything else is returned as it is).

    Returns
    -------
    object
    """
    return controller.inner if isinstance(controller, ContinualController) else controller
