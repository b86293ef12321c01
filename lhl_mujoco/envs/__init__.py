"""Environments for the tracking problem: dm_control (``load("track")``, ``load("multitask")``).

See :mod:`lhl_mujoco.envs.dmc`."""
from lhl_mujoco.envs.dmc import ENV_NAMES, PAPER_X0, ArmPhysics, PhysicsError, TrackingEnvironment, TrackingTask, load

__all__ = ["ArmPhysics", "TrackingTask", "TrackingEnvironment", "PhysicsError", "load", "ENV_NAMES", "PAPER_X0"]
