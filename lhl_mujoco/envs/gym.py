"""The Gymnasium environment ``lhl_mujoco/ArmTrack-v0``: the tracking task on the MuJoCo arm.

    import gymnasium
    env = gymnasium.make("lhl_mujoco.envs:lhl_mujoco/ArmTrack-v0", schedule="single")

(or ``import lhl_mujoco.envs`` first, then ``gymnasium.make("lhl_mujoco/ArmTrack-v0")``:
importing :mod:`lhl_mujoco.envs` registers the id.  Gymnasium 1.x has no plugin mechanism;
it finds third-party ids through the ``module:`` prefix or a prior import.)

The task (schedule, Q, R, x0 and its perturbation, the counter, the reward and its terms) is
the same :class:`~lhl_mujoco.envs.task.TrackingEpisode` the dm_control environment runs;
the physics is a :class:`~lhl_mujoco.plants.plant.MujocoPlant`, the plant that
:func:`lhl_mujoco.runs.rollout.rollout` drives, so the three give the same trajectory for the
same actions.  One step = one 10 ms sample.

Observation (``Dict``): ``x`` = [qpos, qvel], ``x_d`` = x_d(k), ``e`` = x - x_d, float64, all
at the sample k the observation belongs to.  ``FlattenObservation`` gives a flat vector
(keys in sorted order: e, x, x_d).  The bounds are MuJoCo's valid range, ``mjMAXVAL`` = 1e10
(2e10 for e): a state beyond it is a blow-up and ends the episode.

Action (``Box``, float64, shape exactly ``(m,)``): the actuator inputs, torques in N m for the
arm's gear-1 motors.  Per actuator the bounds are its ``ctrlrange`` when the MJCF limits it
(MuJoCo clamps to it too), else ``+-action_bound`` (default :data:`DEFAULT_ACTION_BOUND` =
500 N m; the PD policy u0 peaks near 105 N m at the paper's task switches); the dm_control
environment has the same bounds (:func:`~lhl_mujoco.envs.task.action_bounds`).  An action
inside the bounds is applied as given, so that it equals the rollout's control; one outside is
clipped to them before it is applied and scored (``info["action_clipped"]``), so the reward
stays finite.  ``RescaleAction(env, -1, 1)`` suits an agent that acts in [-1, 1].

Reward: ``-(e(k)' Q e(k) + u(k)' R u(k))``, the stage cost (7) of the step just taken, with the
error at its start; the episode's rewards sum to minus the paper's cost.  ``info``:
``step`` (k of the returned observation), ``task`` (the index, from 0, of the task the step
belongs to), ``tracking_cost`` (e'Qe), ``control_cost`` (u'Ru) and ``stage_cost``.

Episode end: the step that completes the schedule returns ``truncated=True`` (the bare
:class:`ArmTrackEnv` as well as in Gymnasium's ``TimeLimit`` wrapper with ``max_episode_steps``
= the schedule's total steps, which :func:`make_env`, the registered entry point, adds;
``time_limit=False`` leaves it off); a further :meth:`~ArmTrackEnv.step` raises until
:meth:`~ArmTrackEnv.reset`.  A physics blow-up (NaN/inf, or
beyond ``mjMAXVAL``, where MuJoCo would silently reset its data; dm_control's
``PhysicsError``) ends the episode: ``terminated=True``, ``info["diverged"]`` says why, the
observation is the last good state, and a further :meth:`~ArmTrackEnv.step` raises until
:meth:`~ArmTrackEnv.reset`.

Seeding: ``reset(seed=...)`` seeds ``np_random``, which draws the x0 perturbation
(``perturbation * U(-1, 1)^n``; none by default).  ``reset(options={"x0": x})`` starts from
exactly ``x``.  dm_control's environment draws its perturbation from a ``RandomState``, so the
two agree for the same x0, not for the same seed with a perturbation.

Rendering: ``render_mode="rgb_array"`` draws the arm with ``mujoco.Renderer`` and, with
``ghost=True``, the translucent reference ghost at q_d(k) (the scene of
:mod:`lhl_mujoco.analysis.rendering`).
"""
from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from lhl_mujoco.analysis.rendering import _ArmScene
from lhl_mujoco.core.checks import check_vector
from lhl_mujoco.core.problem import DT
from lhl_mujoco.envs.task import DEFAULT_ACTION_BOUND, TrackingEpisode, action_bounds
from lhl_mujoco.errors import ConfigError, PlantDiverged, StateError
from lhl_mujoco.plants.model import ARM_XML, MAX_VALUE, is_paper_arm
from lhl_mujoco.plants.plant import MujocoPlant
from lhl_mujoco.runs.scenario import load_scenario
from lhl_mujoco.runs.schedule import ReferenceSchedule, build_schedule, paper_schedule, single_task_schedule

__all__ = ["ENV_ID", "DEFAULT_ACTION_BOUND", "SCHEDULES", "ArmTrackEnv", "make_env", "make_schedule", "register"]

#: The registered id.
ENV_ID = "lhl_mujoco/ArmTrack-v0"
#: The named schedules: Section IV-B's three tasks, Section IV-A's one.
SCHEDULES = ("paper", "single")


def make_schedule(schedule="paper", steps=None, restart_clock: bool = True) -> ReferenceSchedule:
    """The reference schedule an environment option names.

    Parameters
    ----------
    schedule : {'paper', 'single'}, path or ReferenceSchedule
        ``'paper'``: Section IV-B's three tasks (:func:`~lhl_mujoco.runs.schedule.paper_schedule`);
        ``'single'``: Section IV-A's one (:func:`~lhl_mujoco.runs.schedule.single_task_schedule`); a
        scenario TOML file: its ``[[task]]`` tables; a schedule: itself.
    steps : int or sequence of 3 int, optional
        Samples per task for the named schedules (default 3000 / (3000, 3000, 4000)).
    restart_clock : bool
        'paper' only: restart each task's clock at its onset (D9).

    Returns
    -------
    ReferenceSchedule
    """
    if isinstance(schedule, ReferenceSchedule):
        if steps is not None:
            raise ConfigError("steps applies to the named schedules only, not to a ReferenceSchedule")
        return schedule
    if schedule == "paper":
        return paper_schedule((3000, 3000, 4000) if steps is None else tuple(steps), restart_clock)
    if schedule == "single":
        return single_task_schedule(3000 if steps is None else int(steps))
    if isinstance(schedule, (str, Path)) and (Path(schedule).suffix == ".toml" or Path(schedule).is_file()):
        if steps is not None:
            raise ConfigError("steps applies to the named schedules only; a scenario gives each task's steps")
        return build_schedule(load_scenario(schedule).tasks)
    raise ConfigError(f"unknown schedule {schedule!r}; expected one of {', '.join(map(repr, SCHEDULES))}, "
                     "a scenario .toml path or a ReferenceSchedule")


class ArmTrackEnv(gymnasium.Env):
    """Track a reference schedule with a MuJoCo arm (see the module docstring).

    Parameters
    ----------
    schedule : {'paper', 'single'}, path or ReferenceSchedule
        The reference tasks (:func:`make_schedule`; default 'paper').
    steps : int or sequence of 3 int, optional
        Samples per task of a named schedule (default 3000 / (3000, 3000, 4000)).
    restart_clock : bool
        'paper' only: restart each task's clock at its onset (D9; default True).
    model_path : path
        The MJCF arm (default the paper's two-link arm); any fully actuated model whose joint
        count matches the schedule's references.
    Q, R : array_like, optional
        Weights of the stage cost (7): matrices or diagonals; default I and 0.01 I.
    x0 : array_like, optional
        Initial state; default the paper's [0, 1, 1, 0] (zeros for another joint count).
    perturbation : float
        Half-width of the uniform x0 perturbation drawn at each reset from ``np_random``.
    integrator : str, optional
        None keeps the MJCF's (RK4 for the arm); else 'rk4' | 'euler' | 'implicitfast' | 'implicit'.
    action_bound : float, optional
        The bound of actuators without a ``ctrlrange`` (default :data:`DEFAULT_ACTION_BOUND`).
    render_mode : {None, 'rgb_array'}
    width, height, camera : int, int, str or int
        The frame size and the MJCF camera ('front' on the packaged arms).
    ghost : bool
        Draw the reference pose q_d(k) as a translucent ghost.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / DT))}

    def __init__(self, schedule="paper", *, model_path=ARM_XML, Q=None, R=None, x0=None, perturbation: float = 0.0,
                 steps=None, restart_clock: bool = True, integrator: str | None = None, action_bound: float | None = None,
                 render_mode: str | None = None, width: int = 480, height: int = 360, camera="front", ghost: bool = True):
        sched = make_schedule(schedule, steps, restart_clock)
        self.plant = MujocoPlant(model_path, integrator=integrator, dt=sched.dt,
                                 g_source="analytic" if is_paper_arm(model_path) else "mujoco")
        if sched.n_state != self.plant.n:
            raise ConfigError(f"the schedule's references have {sched.n_state} states but {model_path} has n = {self.plant.n} "
                             f"({self.plant.n // 2} joints)")
        self.episode = TrackingEpisode(sched, Q=Q, R=R, x0=x0, perturbation=perturbation)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=float(1.0 / sched.dt))

        n, m, model = self.plant.n, self.plant.m, self.plant.model
        low, high = action_bounds(model.actuator_ctrllimited, model.actuator_ctrlrange, action_bound)
        self.action_space = spaces.Box(low, high, shape=(m,), dtype=np.float64)
        big = np.full(n, MAX_VALUE)
        self.observation_space = spaces.Dict({
            "x": spaces.Box(-big, big, shape=(n,), dtype=np.float64),
            "x_d": spaces.Box(-big, big, shape=(n,), dtype=np.float64),
            "e": spaces.Box(-2 * big, 2 * big, shape=(n,), dtype=np.float64),
        })

        self.width, self.height, self.camera, self.ghost = int(width), int(height), camera, bool(ghost)
        self._scene: _ArmScene | None = None
        self._x = self.plant.state
        self._needs_reset = True

    # -- properties
    @property
    def schedule(self) -> ReferenceSchedule:
        """The reference schedule the episodes track."""
        return self.episode.schedule

    @property
    def total_steps(self) -> int:
        """The schedule's steps: the ``max_episode_steps`` of :func:`make_env`'s TimeLimit."""
        return self.episode.total_steps

    @property
    def state(self) -> np.ndarray:
        """x(k) = [qpos, qvel] (a copy)."""
        return self._x.copy()

    # -- the API
    def _obs(self) -> dict:
        return self.episode.observation(self._x)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        x0 = options.pop("x0", None)
        if options:
            raise ConfigError(f"unknown reset option(s) {sorted(options)}; the only one is 'x0'")
        if x0 is None:
            x = self.episode.initial_state(self.np_random)
        else:
            x = check_vector(x0, self.plant.n, "x0")
        if np.any(np.abs(x) > MAX_VALUE):
            raise ConfigError(f"x0 lies beyond MuJoCo's valid range |x| <= {MAX_VALUE:g}: {x}")
        self._x = self.plant.reset(x)
        self.episode.reset()
        self._needs_reset = False
        return self._obs(), {"step": 0, "task": self.episode.task_index()}

    def step(self, action):
        if self._needs_reset:
            if self.episode.diverged is not None:
                raise StateError(f"the episode ended ({self.episode.diverged}); call reset() before step()")
            raise StateError("the episode was truncated at the end of its schedule; call reset() before step()"
                               if self.episode.time_up else "call reset() before step()")
        u, clipped = self.episode.check_action(action, self.action_space.low, self.action_space.high)
        tr = self.episode.transition(self._x, u)
        info = {"task": tr.task, "tracking_cost": tr.tracking_cost, "control_cost": tr.control_cost,
                "stage_cost": tr.stage_cost, "action_clipped": clipped}
        try:
            x1 = self.plant.step(tr.u)
        except PlantDiverged as exc:  # the plant is back at x(k); the episode cannot go on
            self.episode.diverge(str(exc))
            self._needs_reset = True
            info.update(step=self.episode.step_index, diverged=str(exc))
            return self._obs(), tr.reward, True, False, info
        self._x = x1
        self.episode.advance()
        info["step"] = self.episode.step_index
        truncated = self.episode.time_up
        self._needs_reset = truncated
        return self._obs(), tr.reward, False, truncated, info

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode: make the environment with render_mode='rgb_array'")
            return None
        if self._scene is None:
            self._scene = _ArmScene(self.plant.model, self.width, self.height, self.camera)
        nq = self.plant.model.nq
        ghost = self.episode.reference()[:nq] if self.ghost else None
        return self._scene.render(self._x[:nq], ghost)

    def close(self):
        if self._scene is not None:
            self._scene.close()
            self._scene = None
        super().close()


def make_env(time_limit: bool = True, **kwargs) -> gymnasium.Env:
    """The registered entry point: an :class:`ArmTrackEnv` in a ``TimeLimit`` of its schedule's
    total steps.

    ``gymnasium.make(ENV_ID, ...)`` calls it with its keyword arguments.  (Re-making from a made
    environment's ``spec``, whose ``max_episode_steps`` is that limit, adds a second, equal
    TimeLimit: harmless.)

    Parameters
    ----------
    time_limit : bool
        Wrap in ``TimeLimit(max_episode_steps=total_steps)``; False gives the bare environment.
    **kwargs
        :class:`ArmTrackEnv`'s options.

    Returns
    -------
    gymnasium.Env
    """
    env = ArmTrackEnv(**kwargs)
    return TimeLimit(env, max_episode_steps=env.total_steps) if time_limit else env


make_env.metadata = ArmTrackEnv.metadata  # gymnasium.make reads the render modes off the entry point


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once; importing :mod:`lhl_mujoco.envs` does it)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=f"{__name__}:make_env")


register()
