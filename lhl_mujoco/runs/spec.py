"""One run, fully specified: :class:`RunSpec` (controller x seed x plant x schedule) and
:func:`run_spec`, which builds the plant, the controller and the schedule and rolls it out.

A spec is a frozen, picklable value, so worker processes (or a sweep engine) can run it.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from lhl_mujoco.backends import BACKENDS, DEFAULT_BACKEND, check_backend
from lhl_mujoco.core.continual import unwrap, wrap
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.plant import make_plant as _make_plant
from lhl_mujoco.runs.baselines import ComputedTorqueController, LQTrackingController, PDController
from lhl_mujoco.runs.diagnostics import Diagnoser
from lhl_mujoco.runs.probes import DEFAULT_WINDOW, Prober
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import build_schedule, paper_schedule, single_task_schedule
from lhl_mujoco.runs.suites import get_suite, suite_schedule, suite_segment

# BACKENDS / DEFAULT_BACKEND re-exported for the layers above runs (analysis, envs), which may not import backends
__all__ = ["BACKENDS", "CONTEXT", "DEFAULT_BACKEND", "RunSpec", "make_plant", "make_controller", "run_spec", "fresh_specs"]

CONTEXT = ("u0", "computed-torque", "lq")


@dataclass(frozen=True)
class RunSpec:
    """One run, fully specified: a frozen, picklable value that :func:`run_spec` rolls out.

    Parameters
    ----------
    label : str
        The variant's name in the study (unique there); the record's label.
    controller : str
        A preset name (:data:`~lhl_mujoco.core.presets.PRESETS`) for the learning controller, or
        one of ``CONTEXT``: ``'u0'`` (the PD policy alone), ``'computed-torque'``, ``'lq'``.
    seed : int
        The controller's seed (its initial weights and probing noise); default 0.
    overrides : tuple of (str, object)
        Configuration overrides on the preset, in order: ``(("critic.inner_iterations", 3), ...)``.
    cost_preset : str
        The preset whose (gamma, Q, R, kp, kd) the context rows use; '' means ``'stable'``.
    plant : {'mujoco', 'analytic'}
        The engine (default 'mujoco').
    model_path : str
        The MJCF model (a path or a packaged name); '' = the paper arm.
    g_source : {'analytic', 'mujoco'}
        Where the controller's g(x) comes from (default 'analytic', the paper arm's eq (39)).
    callback_route : bool
        Run the controller as MuJoCo's control callback (default True).
    steps : tuple of int
        Samples per task of the paper's schedule (default (3000, 3000, 4000)); one entry: the
        single task of Section IV-A.  With ``suite``: the suite's per-task steps.
    restart_clock : bool
        Restart each task's clock at its onset (deviation D9; default True).
    x0 : tuple of float
        Initial state [qpos, qvel]; default the paper's.
    tasks : tuple of dict
        A scenario's tasks (``reference``, ``steps``, ``restart_clock`` and the reference's
        parameters); when given they replace the paper's schedule.
    suite : str
        A lifelong suite of :mod:`lhl_mujoco.runs.suites` (``SUITES``); '' = the paper's schedule.
    backend : {'numba', 'numpy'}
        Who runs the learning controller's step: compiled (default) or the numpy reference; a run
        option, not part of the configuration (the context rows ignore it).
    probe_every : int
        Steps between the continual-learning probes (:mod:`lhl_mujoco.runs.probes`): a frozen copy
        run on each distinct task over ``probe_window``, and the feed-forward at each task's end;
        0 (default) = off.
    probe_window : tuple of (int, int)
        The task-local steps [start, stop) each probe tracks.
    segment : int
        A suite's task ``segment`` alone, run by a fresh learner (the forward-transfer reference of
        :mod:`lhl_mujoco.analysis.continual`): the same reference (its blend from the previous
        task's point), the arm starting on it, and the probing noise at the draw that task starts
        with in the whole suite; -1 (default) = the whole schedule.
    diagnose_every : int
        Steps between the samples of the critic / actor diagnostic (:mod:`lhl_mujoco.runs.diagnostics`):
        the critic's greedy gain and control against the true value of the frozen policy at each
        task's operating point (a suite's point; a scenario task's ``offset`` or setpoint ``position``),
        the feed-forward against the holding torque, the clipped fraction;
        0 (default) = off.
    diagnose_mc : int
        Visited states per task checked by Monte-Carlo returns (0 = off).
    diagnose_fixed_point : int
        Steps of the frozen-critic actor extension at each window's end (0 = off).
    """

    label: str
    controller: str
    seed: int = 0
    overrides: tuple = ()
    cost_preset: str = ""
    plant: str = "mujoco"
    model_path: str = ""
    g_source: str = "analytic"
    callback_route: bool = True
    steps: tuple = (3000, 3000, 4000)
    restart_clock: bool = True
    x0: tuple = PAPER_X0
    tasks: tuple = ()
    suite: str = ""
    backend: str = DEFAULT_BACKEND
    probe_every: int = 0
    probe_window: tuple = DEFAULT_WINDOW
    segment: int = -1
    diagnose_every: int = 0
    diagnose_mc: int = 0
    diagnose_fixed_point: int = 0

    def __post_init__(self):
        check_backend(self.backend)
        if self.segment >= 0 and not (self.suite and not self.tasks):
            raise ConfigError("RunSpec.segment needs a suite (and no scenario tasks)")

    def schedule(self):
        """The run's reference schedule: the scenario's tasks, the suite (or its segment), or the paper's.

        Returns
        -------
        ReferenceSchedule
        """
        if self.tasks:
            return build_schedule(self.tasks)
        if self.suite and self.segment >= 0:
            return suite_segment(self.suite, self.segment, self.steps, model=self.model_path)
        if self.suite:
            return suite_schedule(self.suite, self.steps, model=self.model_path)
        if len(self.steps) == 1:
            return single_task_schedule(int(self.steps[0]))
        return paper_schedule(self.steps, self.restart_clock)

    def config(self):
        """The learning controller's configuration: the preset with the overrides applied.

        Returns
        -------
        ControllerConfig
        """
        return get_preset(self.controller).replace(**dict(self.overrides))


def make_plant(spec: RunSpec):
    """The plant of a spec (a fresh one: each run owns its plant).

    Parameters
    ----------
    spec : RunSpec

    Returns
    -------
    Plant
    """
    if spec.plant == "analytic":
        return _make_plant("analytic")
    kw = {"g_source": spec.g_source}
    if spec.model_path:
        kw["model_path"] = spec.model_path
    return _make_plant("mujoco", **kw)


def make_controller(spec: RunSpec, plant, schedule):
    """The controller of a spec: a context controller, or an LHLController (wrapped for switch
    detection / rehearsal when its configuration asks, :mod:`lhl_mujoco.core.continual`).

    Parameters
    ----------
    spec : RunSpec
    plant : Plant
        The plant it will drive (its sizes, dt and g(x)).
    schedule : ReferenceSchedule
        The run's schedule (the LQ tracker solves one gain per task).

    Returns
    -------
    object
        Something :func:`~lhl_mujoco.runs.rollout.rollout` can run.
    """
    if spec.controller in CONTEXT:
        cfg = get_preset(spec.cost_preset or "stable").replace(**dict(spec.overrides))
        Q, R = np.diag(cfg.Q), np.diag(cfg.R)
        if spec.controller == "u0":
            return PDController(plant.n, plant.m, cfg.kp, cfg.kd, Q, R)
        if spec.controller == "computed-torque":
            return ComputedTorqueController(cfg.kp, cfg.kd, plant.dt, Q, R)
        return LQTrackingController(schedule, cfg.gamma, Q, R, plant.dt)
    ctrl = LHLController(spec.config(), plant, spec.seed, backend=spec.backend)
    if spec.segment >= 0:  # the noise stream where the whole suite's run starts this task: one draw per step before it
        ctrl.noise_rng.standard_normal((suite_schedule(spec.suite, spec.steps, model=spec.model_path).bounds[spec.segment][0], ctrl.m))
    return wrap(ctrl)  # switch detection / rehearsal (core/continual.py) when the config asks


def run_spec(spec: RunSpec) -> Record:
    """One rollout; a top-level function so that worker processes can run it.

    Parameters
    ----------
    spec : RunSpec

    Returns
    -------
    Record
        With ``meta`` holding the controller, its overrides, the backend, the wall time (``wall_s``) and
        the samples whose control the actuator limits clipped.
    """
    schedule = spec.schedule()
    plant = make_plant(spec)
    outer = make_controller(spec, plant, schedule)
    ctrl = unwrap(outer)
    # a fresh learner of a later task starts on its reference (the suite's first task: at x0, as the suite does)
    x0 = np.array(spec.x0) if spec.segment <= 0 else schedule.xd_array()[0]
    t0 = time.perf_counter()
    # the config's divergence_state bounds |x| (the context rows: their cost preset's)
    lim = ctrl.config.divergence_state if isinstance(ctrl, LHLController) else \
        get_preset(spec.cost_preset or "stable").replace(**dict(spec.overrides)).divergence_state
    probe = None
    if spec.probe_every:  # on a plant of its own, made now (no model compiles inside the control callback)
        points = None
        if spec.suite and not spec.tasks:
            pts = get_suite(spec.suite, spec.model_path).points
            points = [pts[0], next((p for p in pts[1:] if not np.allclose(p, pts[0])), pts[-1])]
        probe = Prober(schedule, make_plant(spec), spec.probe_every, spec.probe_window, points, divergence_state=lim)
    diagnose = None
    if spec.diagnose_every and isinstance(ctrl, LHLController):
        if spec.suite and not spec.tasks:
            points = get_suite(spec.suite, spec.model_path).points
        elif spec.tasks:  # a scenario's tasks: each one's centre, as the scenario file states it
            points = [t.get("offset", t.get("position")) for t in spec.tasks]
            points = None if any(p is None for p in points) else points
        else:
            points = None
        diagnose = Diagnoser(schedule, make_plant(spec), ctrl.config, points=points, every=spec.diagnose_every,
                             mc_states=spec.diagnose_mc, fixed_point_steps=spec.diagnose_fixed_point)
    rec = rollout(plant, outer, schedule, x0, label=spec.label, seed=spec.seed, divergence_state=lim,
                  callback_route=spec.callback_route and spec.plant == "mujoco", probe=probe, diagnose=diagnose)
    rec.meta.update({"controller": spec.controller, "overrides": [list(o) for o in spec.overrides],
                     "wall_s": time.perf_counter() - t0, "plant": spec.plant,
                     "actuator_clipped_samples": int(getattr(plant, "clipped", 0)),
                     "task_names": [t.name for t in schedule.tasks],
                     # the backend that ran the learning controller (the context rows are plain numpy)
                     "backend": ctrl.backend if isinstance(ctrl, LHLController) else "numpy"})
    if isinstance(ctrl, LHLController):
        rec.meta["final_feedforward"] = ctrl.feedforward(np.zeros(ctrl.d)).tolist()
    if outer is not ctrl:
        rec.meta["switches"] = outer.switch_log()
    if spec.segment >= 0:
        rec.meta["segment"] = int(spec.segment)
    return rec


def fresh_specs(specs) -> list[RunSpec]:
    """The fresh learners of a suite study's learning rows (the forward-transfer reference of
    analysis/continual.py): for each spec over a whole suite, one spec per first visit of an
    operating point after the first task (``segment=i``); context rows and other specs have none.

    Parameters
    ----------
    specs : iterable of RunSpec

    Returns
    -------
    list of RunSpec
    """
    out = []
    for s in specs:
        if not s.suite or s.tasks or s.segment >= 0 or s.controller in CONTEXT:
            continue
        suite = get_suite(s.suite, s.model_path)
        out += [dataclasses.replace(s, segment=i) for i, r in enumerate(suite.revisits) if i > 0 and not r]
    return out
