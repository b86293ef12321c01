"""The package's exceptions, in one place.

Every error that lhl-mujoco raises on purpose derives from :class:`LHLError`:

* :class:`ConfigError` (also a ``ValueError``): a configuration, scenario or argument that
  cannot be run; the message names the offending key.  Its forms: :class:`ScenarioError` (a
  scenario file), :class:`ModelError` (an MJCF model the controller cannot drive) and
  :class:`ConfigTypeError` (an argument of the wrong type; also a ``TypeError``).
* :class:`ControllerDiverged`: the learning left the finite / bounded range.
* :class:`RenderError`: off-screen rendering is unavailable on this machine.
* :class:`ReportError`: a figure or table of a run's report could not be written; everything
  else in the run directory is complete, and the message names what is missing.
* :class:`PlantDiverged`: the physics produced a non-finite or runaway state (MuJoCo's
  ``mjMAXVAL``); the plant is restored to the last good sample.  dm_control's
  ``PhysicsError`` plays the same role inside :mod:`lhl_mujoco.envs`.
* :class:`RunIncomplete`: worker processes died; their runs are lost, every other one is kept.
* :class:`StateError` (also a ``RuntimeError``): a call that the object's state does not allow: a
  finished episode stepped before ``reset()``, a MuJoCo control callback nested or entered twice, a
  model compiled while a callback is installed.

:class:`RunInterrupted` (Ctrl-C) is a ``KeyboardInterrupt`` that carries the finished runs.
"""
from __future__ import annotations

import numpy as np

__all__ = ["LHLError", "ConfigError", "ScenarioError", "ModelError", "ConfigTypeError", "ControllerDiverged", "PlantDiverged", "RenderError", "ReportError",
           "RunInterrupted", "RunIncomplete", "StateError", "DIVERGED"]


class LHLError(Exception):
    """Base class of the package's own errors."""


class ConfigError(LHLError, ValueError):
    """A configuration or argument that cannot be run; the message names the key."""


class ScenarioError(ConfigError):
    """A scenario file that cannot be run; the message names the offending key."""


class ModelError(ConfigError):
    """An MJCF model that the controller cannot drive (not fully actuated, a free or ball joint, a
    timestep that does not divide the sample time, ...); the message names the model and what to change."""


class ConfigTypeError(ConfigError, TypeError):
    """An argument of the wrong type (a callable, a schedule, a configuration); also a ``TypeError``,
    so code that catches either keeps working."""


class ControllerDiverged(LHLError, RuntimeError):
    """The learning diverged: weights or outputs left the finite / bounded range.

    Parameters
    ----------
    step : int
        The controller's sample counter when it diverged.
    what : str
        Which quantity left its range.
    """

    def __init__(self, step: int, what: str):
        super().__init__(f"controller diverged at step {step}: {what}")
        self.step = step
        self.what = what


class PlantDiverged(LHLError, RuntimeError):
    """The physics produced a non-finite or runaway state.

    Parameters
    ----------
    message : str
        What diverged.
    state, time : array_like or None, float or None
        The last good sample, to which the plant was restored.
    """

    def __init__(self, message: str, state: np.ndarray | None = None, time: float | None = None):
        super().__init__(message)
        self.state = None if state is None else np.array(state, dtype=float)
        self.time = time


class RenderError(LHLError, RuntimeError):
    """Off-screen rendering is not available (no usable OpenGL for ``MUJOCO_GL``)."""


class StateError(LHLError, RuntimeError):
    """A call that the object's state does not allow (step a finished episode, nest a control callback);
    the message says what to do instead.  Also a ``RuntimeError``, so code that catches it keeps working."""


class ReportError(LHLError, RuntimeError):
    """A figure or table of a run's report could not be written (a bug); everything computed is
    kept in the run directory, which is marked incomplete, and the message names what is missing."""


#: What ends a rollout as "diverged" (the record is kept, NaN-padded) rather than as a bug.
DIVERGED = (ControllerDiverged, PlantDiverged, FloatingPointError, np.linalg.LinAlgError)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a multi-run study: the workers were stopped at once.

    Parameters
    ----------
    records : list
        One entry per spec: its Record, or None where the run did not finish.
    specs : list
        The specs, in the same order.

    Attributes
    ----------
    result : StudyResult or None
        Set by ``run_study``: the finished part of the study, to be written as an incomplete run.
    """

    def __init__(self, records, specs):
        super().__init__(f"interrupted after {sum(r is not None for r in records)} of {len(specs)} runs")
        self.records = list(records)
        self.specs = list(specs)
        self.result = None


class RunIncomplete(LHLError, RuntimeError):
    """Some runs of a study were lost: their worker process died (killed, out of memory, a crash).

    Every other run finished and is kept; ``--resume`` runs only the lost ones.

    Parameters
    ----------
    records : list
        One entry per spec: its Record, or None where the run was lost.
    specs : list
        The specs, in the same order.
    lost : list of (int, str)
        The index of each lost run and why (its worker's fate).

    Attributes
    ----------
    result : StudyResult or None
        Set by ``run_study``: the finished part of the study.
    """

    def __init__(self, records, specs, lost):
        self.records = list(records)
        self.specs = list(specs)
        self.lost = list(lost)
        self.result = None
        names = ", ".join(f"{specs[i].label} seed {specs[i].seed}" for i, _ in self.lost[:4])
        more = f" and {len(self.lost) - 4} more" if len(self.lost) > 4 else ""
        super().__init__(f"{len(self.lost)} of {len(specs)} rollouts were lost ({names}{more}: "
                         f"{self.lost[0][1] if self.lost else ''})")
