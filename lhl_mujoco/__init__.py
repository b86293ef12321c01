"""lhl-mujoco: lifelong hybrid learning optimal adaptive tracking (LHL-OAT) on MuJoCo arms.

The package is layered; data flows down this list and never back:

* :mod:`lhl_mujoco.core`: configurations, presets, the update laws, features, replay,
  consolidation and :class:`LHLController` (numpy only, no MuJoCo);
* :mod:`lhl_mujoco.backends`: the controller step, as numpy reference or compiled kernels;
* :mod:`lhl_mujoco.plants`: the analytic arm, the MuJoCo plant and the control-callback owner;
* :mod:`lhl_mujoco.runs`: reference schedules, run specs, the rollout, baselines, studies,
  scenarios and the benchmark;
* :mod:`lhl_mujoco.analysis`: metrics, figures, the report and rendering;
* :mod:`lhl_mujoco.envs`: the dm_control environments;
* :mod:`lhl_mujoco.cli`: the ``lhl-mujoco`` command.

The names most users need are importable from here (lazily, so that ``import lhl_mujoco.core``
stays free of MuJoCo).
"""
from __future__ import annotations

import importlib as _importlib
import os as _os

from lhl_mujoco._deprecation import deprecated_attribute as _deprecated_attribute

# Off-screen rendering: EGL unless the user chose otherwise.  Must precede `import mujoco`.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

_EXPORTS = {
    "LHLController": "lhl_mujoco.core.controller",
    "ControllerConfig": "lhl_mujoco.core.config",
    "get_preset": "lhl_mujoco.core.presets",
    "PRESETS": "lhl_mujoco.core.presets",
    "MujocoPlant": "lhl_mujoco.plants.plant",
    "AnalyticPlant": "lhl_mujoco.plants.plant",
    "make_plant": "lhl_mujoco.plants.plant",
    "ARM_XML": "lhl_mujoco.plants.model",
    "MODELS_DIR": "lhl_mujoco.plants.model",
    "PDController": "lhl_mujoco.runs.baselines",
    "ComputedTorqueController": "lhl_mujoco.runs.baselines",
    "LQTrackingController": "lhl_mujoco.runs.baselines",
    "rollout": "lhl_mujoco.runs.rollout",
    "paper_schedule": "lhl_mujoco.runs.schedule",
    "single_task_schedule": "lhl_mujoco.runs.schedule",
    "Record": "lhl_mujoco.runs.record",
    "run_study": "lhl_mujoco.runs.studies",
}

#: Names of earlier releases: deprecated aliases of the same objects, which warn once (not in ``__all__``).
_RENAMED = {
    "paper_multitask": ("lhl_mujoco.runs.schedule", "paper_schedule"),
    "single_task": ("lhl_mujoco.runs.schedule", "single_task_schedule"),
    "ComputedTorque": ("lhl_mujoco.runs.baselines", "ComputedTorqueController"),
    "LQTracker": ("lhl_mujoco.runs.baselines", "LQTrackingController"),
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(_importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    return _deprecated_attribute(__name__, name, _RENAMED)


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
