"""Environments for the tracking problem: one task, two adapters.

* :mod:`lhl_mujoco.envs.task`: the task itself, :class:`TrackingEpisode` (schedule, Q, R, x0
  and its perturbation, the counter, the observation, the reward and its terms, the end);
* :mod:`lhl_mujoco.envs.dmc`: dm_control, ``load("track")``, ``load("multitask")``;
* :mod:`lhl_mujoco.envs.gym`: Gymnasium, ``lhl_mujoco/ArmTrack-v0`` (registered on import:
  ``gymnasium.make("lhl_mujoco.envs:lhl_mujoco/ArmTrack-v0")``).
"""
from lhl_mujoco.envs import _gl  # noqa: F401 - first: dm_control without an EGL display at import (see _gl)
from lhl_mujoco.envs.dmc import ENV_NAMES, PAPER_X0, ArmPhysics, PhysicsError, TrackingEnvironment, TrackingTask, load
from lhl_mujoco.envs.gym import ENV_ID, ArmTrackEnv, make_env
from lhl_mujoco.envs.task import TrackingEpisode, Transition

__all__ = ["ArmPhysics", "TrackingTask", "TrackingEnvironment", "PhysicsError", "load", "ENV_NAMES", "PAPER_X0",
           "TrackingEpisode", "Transition", "ArmTrackEnv", "make_env", "ENV_ID"]
