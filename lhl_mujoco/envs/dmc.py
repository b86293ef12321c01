"""dm_control environments for viewer-free rollouts of the tracking problem, suite style.

``load("track")``: Section IV-A, one task on eq (41) (``trajectories.single_task_schedule``).
``load("multitask")``: Section IV-B, tasks eq (41) / doubled frequency / eq (41)
(``trajectories.paper_schedule``, clock restarted at each task by default).

One env step = one 10 ms sample = one physics step (the paper arm has timestep = dt).
Observations (OrderedDict): ``position`` q, ``velocity`` q_dot, ``reference`` x_d(k) (4),
``error`` e(k) = x(k) - x_d(k) (4), all at the sample the observation belongs to.

Action: the actuator torques, shape exactly (m,), bounded by each actuator's ``ctrlrange`` where
the MJCF limits it, else +-``action_bound`` (default 500 N m): the Gymnasium environment's bounds
(:func:`lhl_mujoco.envs.task.action_bounds`).  An action outside them is clipped before it is
applied and scored (``task.action_clipped``).

Reward: the paper's utility with the sign flipped, ``-L(X_a(k), u(k)) = -(e(k)' Q e(k) +
u(k)' R u(k))``, Q = I4 and R = 0.01 I2 by default.  It is the stage cost of the transition
just taken, so it uses the error at the *start* of the step (the one observed before the
action) and the action; the episode's rewards sum to minus the paper's cost V(0).

The episode ends (discount 1, a time-limit truncation) after ``schedule.total_steps``
steps.  The initial state is the paper's x0 = [0, 1, 1, 0], optionally perturbed by
``perturbation * U(-1, 1)^4`` drawn from the task's seeded RandomState, so the same seed
gives the same episode.
"""
from __future__ import annotations

import collections

import numpy as np
from dm_control import mujoco
from dm_control.rl import control
from dm_control.rl.control import PhysicsError
from dm_control.suite import base
from dm_env import specs

from lhl_mujoco.core.checks import check_vector
from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.envs.task import TrackingEpisode, Transition, action_bounds
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.model import ARM_XML, INTEGRATORS
from lhl_mujoco.runs import schedule as trajectories

__all__ = ["ArmPhysics", "TrackingTask", "TrackingEnvironment", "PhysicsError", "load", "ENV_NAMES", "PAPER_X0"]

ENV_NAMES = ("track", "multitask")


class ArmPhysics(mujoco.Physics):
    """Physics with readouts for the two-link arm."""

    def position(self) -> np.ndarray:
        """qpos, a copy (rad for hinge joints)."""
        return self.data.qpos.copy()

    def velocity(self) -> np.ndarray:
        """qvel, a copy (rad/s for hinge joints)."""
        return self.data.qvel.copy()

    def state_vector(self) -> np.ndarray:
        """x = [q1, q2, q1_dot, q2_dot]."""
        return np.concatenate([self.data.qpos, self.data.qvel])

    def set_state_vector(self, x) -> None:
        """Set qpos and qvel from a state vector (no forward pass: dm_control runs it after).

        Parameters
        ----------
        x : array_like of shape (2 nv,)
            [qpos, qvel].
        """
        x = check_vector(x, 2 * self.model.nv, "state")
        self.data.qpos[:] = x[: self.model.nq]
        self.data.qvel[:] = x[self.model.nq :]

    def tip_position(self) -> np.ndarray:
        """End-effector (x, z) in the arm's plane."""
        return self.named.data.site_xpos["tip"][[0, 2]].copy()


class TrackingTask(base.Task):
    """Track ``schedule``'s x_d with reward -L(X_a, u) (see the module docstring).

    The task itself (schedule, weights, x0 and its perturbation, the sample counter, the
    reward and its terms) is a :class:`~lhl_mujoco.envs.task.TrackingEpisode`, shared with the
    Gymnasium environment; this class adapts it to dm_control's ``base.Task``.

    Parameters
    ----------
    schedule : ReferenceSchedule
        The reference tasks.
    Q, R : array_like, optional
        Weights of the stage cost (7): matrices or diagonals; default I and 0.01 I.
    x0 : array_like of shape (n,)
        Initial state (default the paper's [0, 1, 1, 0]).
    perturbation : float
        Half-width of the uniform x0 perturbation drawn at each episode start (default 0: none).
    random : int or numpy.random.RandomState, optional
        dm_control's random source (a seed), used for the perturbation.
    action_bound : float, optional
        The bound of actuators without a ``ctrlrange`` (default
        :data:`~lhl_mujoco.envs.task.DEFAULT_ACTION_BOUND`, N m).
    """

    def __init__(self, schedule: trajectories.ReferenceSchedule, Q=None, R=None, x0=PAPER_X0,
                 perturbation: float = 0.0, random=None, action_bound: float | None = None):
        super().__init__(random=random)
        self.episode = TrackingEpisode(schedule, Q=Q, R=R, x0=x0, perturbation=perturbation)
        action_bounds([False], [[0.0, 0.0]], action_bound)  # checks the bound now, not at the first step
        self.action_bound = action_bound
        self.action_clipped = False  # the last action was outside the bounds and clipped to them
        self._last: Transition | None = None  # the step in progress (before_step -> get_reward)

    schedule = property(lambda self: self.episode.schedule, doc="The reference schedule.")
    Q = property(lambda self: self.episode.Q, doc="The error weight of the stage cost, (n, n).")
    R = property(lambda self: self.episode.R, doc="The control weight of the stage cost, (m, m).")
    x0 = property(lambda self: self.episode.x0, doc="The unperturbed initial state, (n,).")
    perturbation = property(lambda self: self.episode.perturbation, doc="Half-width of the x0 perturbation.")

    @property
    def step_index(self) -> int:
        """k: the sample the current state belongs to (0 at the episode's start)."""
        return self.episode.step_index

    @property
    def last_transition(self) -> Transition | None:
        """The step just taken: its error, action, cost terms and task (None before the first)."""
        return self._last

    def reference(self) -> np.ndarray:
        """x_d(k), the reference at the current sample."""
        return self.episode.reference()

    def initialize_episode(self, physics: ArmPhysics) -> None:
        physics.set_state_vector(self.episode.initial_state(self.random))
        super().initialize_episode(physics)  # base.Task calls after_step() here ...
        self.episode.reset()  # ... so the sample counter is reset afterwards
        self._last = None

    def action_spec(self, physics: ArmPhysics) -> specs.BoundedArray:
        """Finite bounds, the Gymnasium environment's: each actuator's ``ctrlrange`` where the MJCF
        limits it, else +-``action_bound`` (:func:`~lhl_mujoco.envs.task.action_bounds`)."""
        low, high = action_bounds(physics.model.actuator_ctrllimited, physics.model.actuator_ctrlrange, self.action_bound)
        names = [physics.model.id2name(i, "actuator") or str(i) for i in range(physics.model.nu)]
        return specs.BoundedArray(shape=(physics.model.nu,), dtype=float, minimum=low, maximum=high, name="\t".join(names))

    def before_step(self, action, physics: ArmPhysics) -> None:
        spec = self.action_spec(physics)
        u, self.action_clipped = self.episode.check_action(getattr(action, "continuous_actions", action), spec.minimum, spec.maximum)
        self._last = self.episode.transition(physics.state_vector(), u)
        super().before_step(u, physics)

    def after_step(self, physics: ArmPhysics) -> None:
        self.episode.advance()
        super().after_step(physics)

    def get_observation(self, physics: ArmPhysics) -> collections.OrderedDict:
        o = self.episode.observation(physics.state_vector())
        obs = collections.OrderedDict()
        obs["position"] = physics.position()
        obs["velocity"] = physics.velocity()
        obs["reference"] = o["x_d"]
        obs["error"] = o["e"]
        return obs

    def stage_cost(self, e, u) -> float:
        """L(X_a, u) = e'Qe + u'Ru of eq (7).

        Parameters
        ----------
        e : array_like of shape (n,)
            The tracking error.
        u : array_like of shape (m,)
            The action.

        Returns
        -------
        float
        """
        return self.episode.stage_cost(e, u)

    def get_reward(self, physics: ArmPhysics) -> float:
        return 0.0 if self._last is None else self._last.reward

    def get_termination(self, physics: ArmPhysics):
        return 1.0 if self.episode.time_up else None


class TrackingEnvironment(control.Environment):
    """``control.Environment`` that ends the episode on a physics error.

    A ``PhysicsError`` (MuJoCo flagged a NaN, inf or huge value and reset its data) propagates
    to the caller, and the next :meth:`step` starts a new episode: the episode never
    continues silently from the state MuJoCo reset to.

    Parameters
    ----------
    physics, task, time_limit, control_timestep, n_sub_steps, flat_observation, legacy_step
        As ``dm_control.rl.control.Environment``; :func:`load` passes the arm's physics, a
        :class:`TrackingTask`, the schedule's duration (s) and its dt (s).
    """

    def step(self, action):
        try:
            return super().step(action)
        except PhysicsError as exc:
            self._reset_next_step = True
            if isinstance(self.task, TrackingTask):
                self.task.episode.diverge(str(exc))
            raise


def _environment(schedule, seed, integrator=None, model_path=ARM_XML, **task_kw) -> control.Environment:
    physics = ArmPhysics.from_xml_path(str(model_path))
    if integrator is not None:
        if integrator not in INTEGRATORS:
            raise ConfigError(f"unknown MuJoCo integrator {integrator!r}; expected None or one of {tuple(INTEGRATORS)}")
        physics.model.opt.integrator = INTEGRATORS[integrator]
    task = TrackingTask(schedule, random=seed, **task_kw)
    return TrackingEnvironment(
        physics, task,
        time_limit=schedule.total_steps * schedule.dt,
        control_timestep=schedule.dt,
    )


def _track(seed, steps: int = 3000, frequency: float = 1.0, **kw) -> control.Environment:
    return _environment(trajectories.single_task_schedule(steps, frequency), seed, **kw)


def _multitask(seed, steps=(3000, 3000, 4000), restart_clock: bool = True, **kw) -> control.Environment:
    return _environment(trajectories.paper_schedule(steps, restart_clock), seed, **kw)


_BUILDERS = {"track": _track, "multitask": _multitask}


def load(name: str, seed=None, **kw) -> control.Environment:
    """A dm_control environment by name.

    Parameters
    ----------
    name : {'track', 'multitask'}
        Section IV-A's single task or Section IV-B's three tasks.
    seed : int, numpy.random.RandomState or None
        The task's random state (the x0 perturbation).
    **kw
        ``steps``, ``frequency`` (track), ``restart_clock`` (multitask), ``Q``, ``R``, ``x0``,
        ``perturbation``, ``integrator`` (None keeps the XML's RK4), ``model_path``, ``action_bound``
        (the bound of actuators without a ``ctrlrange``, default 500 N m).

    Returns
    -------
    dm_control.rl.control.Environment
    """
    if name not in _BUILDERS:
        raise ConfigError(f"unknown environment {name!r}; available: {', '.join(ENV_NAMES)}")
    return _BUILDERS[name](seed, **kw)
