"""The tracking task, once: what the dm_control and the Gymnasium environments both delegate to.

A :class:`TrackingEpisode` holds everything about the task that is not physics or an API:

* the reference schedule (x_d(0..K), the task index of every step) and its length K;
* the weights Q (on e) and R (on u) of the stage cost (7), checked by ``check_weight``;
* the initial state x0 and its seeded perturbation ``perturbation * U(-1, 1)^n``, drawn from
  the random source the adapter passes (dm_control's ``RandomState``, Gymnasium's ``np_random``);
* the sample counter k, the observation ``{x, x_d, e}`` at sample k;
* the reward of a transition, ``-(e(k)' Q e(k) + u(k)' R u(k))`` (the error at the *start* of
  the step, the one observed before the action), and its two terms;
* the termination: the schedule is over (``time_up``), or the physics blew up (``diverged``).

The adapters (:mod:`lhl_mujoco.envs.dmc`, :mod:`lhl_mujoco.envs.gym`) own the physics and turn
these into their API's observation, reward and episode end.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhl_mujoco.core.checks import check_vector, check_weight
from lhl_mujoco.core.problem import PAPER_X0, stage_cost
from lhl_mujoco.errors import ConfigError, ConfigTypeError
from lhl_mujoco.runs.schedule import ReferenceSchedule

__all__ = ["TrackingEpisode", "Transition", "default_x0", "action_bounds", "DEFAULT_ACTION_BOUND"]

#: N m, the action bound of an actuator the MJCF does not limit (the PD policy u0 peaks near
#: 105 N m at the paper's task switches).
DEFAULT_ACTION_BOUND = 500.0


def action_bounds(ctrllimited, ctrlrange, action_bound: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The finite action bounds both environments use: per actuator its ``ctrlrange`` where the
    MJCF limits it, else ``+-action_bound`` (default :data:`DEFAULT_ACTION_BOUND`).

    Parameters
    ----------
    ctrllimited : array_like of bool
        ``model.actuator_ctrllimited``.
    ctrlrange : array_like, shape (m, 2)
        ``model.actuator_ctrlrange``.
    action_bound : float, optional
        The bound of the unlimited actuators.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``low`` and ``high``, each of shape (m,).
    """
    bound = DEFAULT_ACTION_BOUND if action_bound is None else float(action_bound)
    if not (np.isfinite(bound) and bound > 0):
        raise ConfigError(f"action_bound must be a positive number, got {action_bound!r}")
    limited = np.asarray(ctrllimited, dtype=bool).ravel()
    rng = np.asarray(ctrlrange, dtype=float).reshape(limited.size, 2)
    return np.where(limited, rng[:, 0], -bound), np.where(limited, rng[:, 1], bound)


def default_x0(n: int) -> tuple:
    """The paper's x0 = [0, 1, 1, 0] for a two-link arm (n = 4), zeros otherwise (as scenarios do).

    Parameters
    ----------
    n : int
        The state size.

    Returns
    -------
    tuple of float
    """
    return PAPER_X0 if n == len(PAPER_X0) else (0.0,) * n


@dataclass(frozen=True)
class Transition:
    """What one step k -> k+1 is scored with: the error e(k) and the action u(k), the stage cost
    L = e'Qe + u'Ru and its terms, and the task the step belongs to.

    Parameters
    ----------
    step : int
        k.
    task : int
        The index of the task step k belongs to.
    e : numpy.ndarray of shape (n,)
        The tracking error x(k) - x_d(k).
    u : numpy.ndarray of shape (m,)
        The action applied.
    tracking_cost : float
        e' Q e.
    control_cost : float
        u' R u.
    """

    step: int
    task: int
    e: np.ndarray
    u: np.ndarray
    tracking_cost: float
    control_cost: float

    @property
    def stage_cost(self) -> float:
        """L(X_a(k), u(k)) = e'Qe + u'Ru of eq (7)."""
        return self.tracking_cost + self.control_cost

    @property
    def reward(self) -> float:
        """-L(X_a(k), u(k)), the paper's utility with the sign flipped."""
        return -(self.tracking_cost + self.control_cost)


class TrackingEpisode:
    """One episode of tracking ``schedule`` (see the module docstring).

    Parameters
    ----------
    schedule : ReferenceSchedule
        The reference tasks; the episode has ``schedule.total_steps`` steps.
    Q, R : array_like, optional
        Weights of (7), matrices or diagonals; default I_n and 0.01 I_m (m = n / 2).
    x0 : array_like, optional
        Initial state [qpos, qvel]; default the paper's x0 for n = 4, zeros otherwise.
    perturbation : float
        Half-width of the uniform perturbation added to x0 at every reset (0: none).
    """

    def __init__(self, schedule: ReferenceSchedule, Q=None, R=None, x0=None, perturbation: float = 0.0):
        if not isinstance(schedule, ReferenceSchedule):
            raise ConfigTypeError(f"schedule must be a ReferenceSchedule, got {type(schedule).__name__}")
        self.schedule = schedule
        n = schedule.n_state
        self.n, self.m = n, n // 2
        self.Q = np.eye(n) if Q is None else check_weight(Q, n, "Q", definite=False)
        self.R = 0.01 * np.eye(self.m) if R is None else check_weight(R, self.m, "R", definite=True)
        self.x0 = check_vector(default_x0(n) if x0 is None else x0, n, "x0")
        if not (np.isfinite(perturbation) and perturbation >= 0):
            raise ConfigError(f"perturbation must be a non-negative number, got {perturbation}")
        self.perturbation = float(perturbation)
        self.total_steps = schedule.total_steps
        self._xd = schedule.xd_array()  # x_d(0..K)
        self._task = schedule.task_array()  # task of steps 0..K-1
        self._zero_e, self._zero_u = np.zeros(n), np.zeros(self.m)
        self.k = 0
        self.diverged: str | None = None

    # -- the episode's course
    def initial_state(self, random=None) -> np.ndarray:
        """x0, plus ``perturbation * random.uniform(-1, 1, n)`` when the perturbation is on.

        Parameters
        ----------
        random : numpy.random.RandomState or numpy.random.Generator, optional
            Anything with ``uniform(low, high, size)``; required only when ``perturbation > 0``.

        Returns
        -------
        numpy.ndarray of shape (n,)
        """
        x = self.x0.copy()
        if self.perturbation > 0:
            if random is None:
                raise ConfigError("a random source is needed to perturb x0")
            x += self.perturbation * random.uniform(-1.0, 1.0, size=x.shape)
        return x

    def reset(self) -> None:
        """Back to sample 0, not diverged."""
        self.k = 0
        self.diverged = None

    @property
    def step_index(self) -> int:
        """k: the sample the current state belongs to (0 after a reset, +1 per step)."""
        return self.k

    @property
    def time_up(self) -> bool:
        """All ``total_steps`` steps of the schedule have been taken."""
        return self.k >= self.total_steps

    @property
    def terminated(self) -> bool:
        """The physics blew up (``diverged`` says why); the episode cannot go on."""
        return self.diverged is not None

    def reference(self) -> np.ndarray:
        """x_d(k); past the end of the schedule, its last sample x_d(K)."""
        return self._xd[min(self.k, self.total_steps)].copy()

    def task_index(self) -> int:
        """The task (from 0) of step k; past the end, the last task."""
        return int(self._task[min(self.k, self.total_steps - 1)])

    def observation(self, x) -> dict:
        """``{"x": x(k), "x_d": x_d(k), "e": x(k) - x_d(k)}`` (new arrays).

        Parameters
        ----------
        x : array_like of shape (n,)
            The state x(k).

        Returns
        -------
        dict of str to numpy.ndarray
        """
        x = np.array(x, dtype=float)
        xd = self.reference()
        return {"x": x, "x_d": xd, "e": x - xd}

    # -- scoring a step
    def cost_terms(self, e, u) -> tuple[float, float]:
        """(e'Qe, u'Ru), each by :func:`~lhl_mujoco.core.problem.stage_cost` with the other
        argument zero, so their sum is the stage cost to the last bit.

        Parameters
        ----------
        e : array_like of shape (n,)
            The tracking error x(k) - x_d(k).
        u : array_like of shape (m,)
            The action u(k), N m on the paper arm.

        Returns
        -------
        (float, float)
        """
        return stage_cost(e, self._zero_u, self.Q, self.R), stage_cost(self._zero_e, u, self.Q, self.R)

    def stage_cost(self, e, u) -> float:
        """L(X_a, u) = e'Qe + u'Ru of eq (7).

        Parameters
        ----------
        e : array_like of shape (n,)
            The tracking error x(k) - x_d(k).
        u : array_like of shape (m,)
            The action u(k), N m on the paper arm.

        Returns
        -------
        float
        """
        return stage_cost(e, u, self.Q, self.R)

    def check_action(self, u, low=None, high=None) -> tuple[np.ndarray, bool]:
        """The action as the step applies it: shape exactly ``(m,)``, finite, and clipped to
        ``[low, high]`` when given.

        Parameters
        ----------
        u : array_like of shape (m,)
            The action.
        low, high : array_like of shape (m,), optional
            Bounds to clip to (both or neither).

        Returns
        -------
        u : numpy.ndarray of shape (m,)
            The action applied.
        clipped : bool
            Whether it was clipped.

        Raises
        ------
        ConfigError
            A wrong shape or a non-finite entry.
        """
        shape = np.shape(u)
        if shape != (self.m,):
            raise ConfigError(f"action must have shape ({self.m},), got {shape}")
        u = check_vector(u, self.m, "action")
        if low is None:
            return u, False
        c = np.clip(u, low, high)
        return c, bool(np.any(c != u))

    def transition(self, x, u) -> Transition:
        """Score the step about to be taken; the counter moves on with :meth:`advance`.

        Parameters
        ----------
        x : array_like of shape (n,)
            The state x(k).
        u : array_like of shape (m,)
            The action u(k) (checked: shape (m,), finite).

        Returns
        -------
        Transition
        """
        u, _ = self.check_action(u)
        e = np.asarray(x, dtype=float) - self.reference()
        qe, ru = self.cost_terms(e, u)
        return Transition(self.k, self.task_index(), e, u, qe, ru)

    def advance(self) -> None:
        """The physics took the step: k -> k + 1."""
        self.k += 1

    def diverge(self, reason: str) -> None:
        """The physics blew up on this step: the episode ends.

        Parameters
        ----------
        reason : str
            Why (kept in ``diverged``).
        """
        self.diverged = str(reason)
