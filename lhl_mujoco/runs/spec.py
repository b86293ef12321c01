"""One run, fully specified: :class:`RunSpec` (controller x seed x plant x schedule) and
:func:`run_spec`, which builds the plant, the controller and the schedule and rolls it out.

A spec is a frozen, picklable value, so worker processes (or a sweep engine) can run it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lhl_mujoco.backends import BACKENDS, DEFAULT_BACKEND, check_backend
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.plants.plant import make_plant as _make_plant
from lhl_mujoco.runs.baselines import ComputedTorque, LQTracker, PDController
from lhl_mujoco.runs.probes import DEFAULT_WINDOW, Prober
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import build_schedule, paper_multitask, single_task
from lhl_mujoco.runs.suites import get_suite, suite_schedule

# BACKENDS / DEFAULT_BACKEND re-exported for the layers above runs (analysis, envs), which may not import backends
__all__ = ["BACKENDS", "CONTEXT", "DEFAULT_BACKEND", "RunSpec", "make_plant", "make_controller", "run_spec"]

CONTEXT = ("u0", "computed-torque", "lq")


@dataclass(frozen=True)
class RunSpec:
    label: str  # unique name of the variant in the study
    controller: str  # a preset name or one of CONTEXT
    seed: int = 0
    overrides: tuple = ()  # (("critic.inner_iterations", 3), ...)
    cost_preset: str = ""  # whose (gamma, Q, R) the context rows use
    plant: str = "mujoco"  # 'mujoco' | 'analytic'
    model_path: str = ""
    g_source: str = "analytic"
    callback_route: bool = True
    steps: tuple = (3000, 3000, 4000)
    restart_clock: bool = True
    x0: tuple = PAPER_X0
    tasks: tuple = ()  # scenario tasks: dicts with kind, steps, restart_clock and reference parameters
    suite: str = ""  # a lifelong suite of runs/suites.py (SUITES); '' = the paper's schedule
    # who runs the learning controller's step (lhl_mujoco.backends): 'numba' (compiled, default) or
    # 'numpy' (the reference); a run option, not part of the config.  The context rows ignore it
    backend: str = DEFAULT_BACKEND
    # continual-learning probes (runs/probes.py): a frozen copy evaluated on each distinct task every
    # probe_every steps over the task-local window probe_window, and the feed-forward at each task's end;
    # 0 = off (the default: a study that does not plot them pays nothing)
    probe_every: int = 0
    probe_window: tuple = DEFAULT_WINDOW

    def __post_init__(self):
        check_backend(self.backend)

    def schedule(self):
        if self.tasks:
            return build_schedule(self.tasks)
        if self.suite:
            return suite_schedule(self.suite, self.steps)
        if len(self.steps) == 1:
            return single_task(int(self.steps[0]))
        return paper_multitask(self.steps, self.restart_clock)

    def config(self):
        return get_preset(self.controller).replace(**dict(self.overrides))


def make_plant(spec: RunSpec):
    if spec.plant == "analytic":
        return _make_plant("analytic")
    kw = {"g_source": spec.g_source}
    if spec.model_path:
        kw["model_path"] = spec.model_path
    return _make_plant("mujoco", **kw)


def make_controller(spec: RunSpec, plant, schedule):
    if spec.controller in CONTEXT:
        cfg = get_preset(spec.cost_preset or "stable").replace(**dict(spec.overrides))
        Q, R = np.diag(cfg.Q), np.diag(cfg.R)
        if spec.controller == "u0":
            return PDController(plant.n, plant.m, cfg.kp, cfg.kd, Q, R)
        if spec.controller == "computed-torque":
            return ComputedTorque(cfg.kp, cfg.kd, plant.dt, Q, R)
        return LQTracker(schedule, cfg.gamma, Q, R, plant.dt)
    return LHLController(spec.config(), plant, spec.seed, backend=spec.backend)


def run_spec(spec: RunSpec) -> Record:
    """One rollout; a top-level function so that worker processes can run it."""
    schedule = spec.schedule()
    plant = make_plant(spec)
    ctrl = make_controller(spec, plant, schedule)
    t0 = time.perf_counter()
    # the config's divergence_state bounds |x| (the context rows: their cost preset's)
    lim = ctrl.config.divergence_state if isinstance(ctrl, LHLController) else \
        get_preset(spec.cost_preset or "stable").replace(**dict(spec.overrides)).divergence_state
    probe = None
    if spec.probe_every:  # on a plant of its own, made now (no model compiles inside the control callback)
        points = None
        if spec.suite and not spec.tasks:
            pts = get_suite(spec.suite).points
            points = [pts[0], next((p for p in pts[1:] if not np.allclose(p, pts[0])), pts[-1])]
        probe = Prober(schedule, make_plant(spec), spec.probe_every, spec.probe_window, points, divergence_state=lim)
    rec = rollout(plant, ctrl, schedule, np.array(spec.x0), label=spec.label, seed=spec.seed, divergence_state=lim,
                  callback_route=spec.callback_route and spec.plant == "mujoco", probe=probe)
    rec.meta.update({"controller": spec.controller, "overrides": [list(o) for o in spec.overrides],
                     "wall_s": time.perf_counter() - t0, "plant": spec.plant,
                     "actuator_clipped_samples": int(getattr(plant, "clipped", 0)),
                     "task_names": [t.name for t in schedule.tasks],
                     # the backend that ran the learning controller (the context rows are plain numpy)
                     "backend": ctrl.backend if isinstance(ctrl, LHLController) else "numpy"})
    if isinstance(ctrl, LHLController):
        rec.meta["final_feedforward"] = ctrl.feedforward(np.zeros(ctrl.d)).tolist()
    return rec
