"""Lifelong suites whose tasks conflict: references at different operating points (docs/lifelong-suite.md).

On the paper's schedule (eq (41), doubled frequency, eq (41) again) every task decays to regulation
near the same pose, so the gravity feed-forward a learner needs is the same in all three tasks and
there is nothing to forget.  A suite here places each task's reference around its own operating
point q_p, so the feed-forward g(q_p) differs between tasks (with opposite sign in ``conflict``),
and task 3 returns to task 1's point:

    q_d(t) = q_start + s(t / T_b) (q_p - q_start) + A sin(w t + phase),    s = 10 t^3 - 15 t^4 + 6 t^5

``q_start`` is the previous task's point (the first task starts from the initial pose), so the
reference blends between points over ``T_b`` seconds instead of jumping (a 1.3-1.5 rad jump into
task 3 swamps every controller's error, PD included).  With ``phase`` 0 and a task length of a
whole number of periods, position and velocity are continuous across a switch.

Suites are registered by name in :data:`SUITES`; :func:`suite_schedule` builds the schedule.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from lhl_mujoco.core.problem import DT, PAPER_X0
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.arms import SUITE_AMPLITUDE, operating_points
from lhl_mujoco.plants.model import is_paper_arm, load_model, resolve_model
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task

__all__ = ["BlendedSinusoid", "SuiteTask", "Suite", "SUITES", "suite_schedule", "suite_segment", "get_suite", "arm_suite"]


def _smoothstep(tau):
    """Quintic s(tau) on [0, 1] (0 and 1 outside), with s' = s'' = 0 at both ends; and s'."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau * tau * (1.0 - tau) ** 2
    return s, ds


@dataclass(frozen=True)
class BlendedSinusoid:
    """A sinusoid around the operating point ``point``, blended in from ``start`` over ``blend`` s.

    ``q_d,i(t) = start_i + s(t / blend) (point_i - start_i) + amplitude_i sin(frequency t + phase_i)``,
    velocities its exact derivative.  ``blend`` 0 jumps to the point at t = 0.

    Parameters
    ----------
    point : tuple of float
        The operating point q_p, rad (one entry per joint).
    start : tuple of float
        Where the blend starts (the previous task's point), rad.
    blend : float
        The blend's duration, s (default 3; 0 jumps at once).
    amplitude : tuple of float
        The sinusoid's amplitude per joint, rad (default 0.2).
    frequency : float
        rad/s (default 1).
    phase : tuple of float
        Per joint, rad (default 0).
    """

    point: tuple[float, ...] = (0.0, 0.0)
    start: tuple[float, ...] = (0.0, 0.0)
    blend: float = 3.0
    amplitude: tuple[float, ...] = (0.2, 0.2)
    frequency: float = 1.0
    phase: tuple[float, ...] = (0.0, 0.0)

    def __post_init__(self):
        n = len(self.point)
        if not (len(self.start) == len(self.amplitude) == len(self.phase) == n):
            raise ConfigError(f"point, start, amplitude and phase must have the same length, got "
                             f"{len(self.point)}, {len(self.start)}, {len(self.amplitude)}, {len(self.phase)}")
        if not (np.isfinite(self.blend) and self.blend >= 0 and np.isfinite(self.frequency)):
            raise ConfigError(f"blend must be finite and >= 0 and frequency finite, got {self.blend}, {self.frequency}")

    @property
    def n_joints(self) -> int:
        """The joints the reference drives."""
        return len(self.point)

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)[..., None]
        p, q0 = np.asarray(self.point, float), np.asarray(self.start, float)
        A, ph, w = np.asarray(self.amplitude, float), np.asarray(self.phase, float), self.frequency
        if self.blend > 0:
            s, ds = _smoothstep(t / self.blend)
            ds = ds / self.blend
        else:
            s, ds = np.ones_like(t), np.zeros_like(t)
        q = q0 + s * (p - q0) + A * np.sin(w * t + ph)
        qd = ds * (p - q0) + A * w * np.cos(w * t + ph)
        return np.concatenate([q, qd], axis=-1)


@dataclass(frozen=True)
class SuiteTask:
    """One task of a suite: a sinusoid around an operating point.

    Parameters
    ----------
    point : tuple of float
        The operating point q_p, rad.
    frequency : float
        The sinusoid's frequency around it, rad/s.
    name : str
        Its name in tables and figures ('' = "task i (q=...)").
    """

    point: tuple[float, float]
    frequency: float
    name: str = ""


@dataclass(frozen=True)
class Suite:
    """A named list of tasks at operating points, with one amplitude and blend time for all.

    Parameters
    ----------
    name : str
        The suite's name (``reproduce lifelong --suite NAME``).
    tasks : tuple of SuiteTask
        The tasks, in order.
    amplitude : tuple of float
        The sinusoid's amplitude per joint, rad (default 0.2).
    blend : float
        Seconds each task blends in from the previous task's point (default 3).
    description : str
        One line for reports.
    steps : tuple of int
        The default samples per task (default (3000, 3000, 4000)).
    family : str
        The preset family ``reproduce lifelong --suite`` runs by default (default 'lifelong-rbf').
    """

    name: str
    tasks: tuple[SuiteTask, ...]
    amplitude: tuple[float, float] = (0.2, 0.2)
    blend: float = 3.0
    description: str = ""
    steps: tuple[int, ...] = (3000, 3000, 4000)
    family: str = "lifelong-rbf"

    def schedule(self, steps: Sequence[int] | None = None, dt: float = DT, q0=None) -> ReferenceSchedule:
        """The schedule: task i blends from task i-1's point (task 1 from ``q0``, default the
        paper's initial pose) to its own, then circles it; each task's clock restarts.

        Parameters
        ----------
        steps : sequence of int, optional
            Samples per task (default the suite's own :attr:`steps`).
        dt : float
            Sample time, s (default 0.01).
        q0 : sequence of float, optional
            Where task 1 blends from, rad (default the paper's initial pose).

        Returns
        -------
        ReferenceSchedule
        """
        steps = tuple(int(s) for s in (self.steps if steps is None else steps))
        if len(steps) != len(self.tasks):
            raise ConfigError(f"suite {self.name!r} has {len(self.tasks)} tasks, got {len(steps)} step counts")
        start = tuple(float(v) for v in (PAPER_X0[:2] if q0 is None else q0))
        out = []
        for i, (t, k) in enumerate(zip(self.tasks, steps)):
            ref = BlendedSinusoid(point=tuple(t.point), start=start, blend=self.blend, amplitude=tuple(self.amplitude),
                                  frequency=float(t.frequency), phase=(0.0,) * len(t.point))
            out.append(Task(ref, k, True, t.name or f"task {i + 1} (q={t.point[0]:g},{t.point[1]:g})"))
            start = tuple(t.point)
        return ReferenceSchedule(tuple(out), dt)

    @property
    def points(self) -> np.ndarray:
        """The tasks' operating points, (T, nq), rad."""
        return np.array([t.point for t in self.tasks], float)

    @property
    def distinct(self) -> list[int]:
        """The distinct operating point of each task: ``distinct[i]`` is the index of the first task
        at task i's point (A B A B A -> [0, 1, 0, 1, 0])."""
        out, seen = [], []
        for t in self.tasks:
            hit = next((j for j, p in seen if np.allclose(p, t.point)), None)
            if hit is None:
                hit = len(out)
                seen.append((hit, t.point))
            out.append(hit)
        return out

    @property
    def revisits(self) -> list[bool]:
        """Whether each task returns to an operating point an earlier task visited."""
        d = self.distinct
        return [d[i] in d[:i] for i in range(len(d))]


# 5 periods in 30 s: a 3000-step task ends where it began (phase 0), so a switch is continuous
W1 = 2.0 * np.pi * 5 / 30.0
#: samples per task of the revisit suites: 4 whole periods of W1 (24 s), so their switches are continuous too
REVISIT_STEPS = 2400

# the operating points of the revisit suites (gravity at rest from the model, N m)
_A, _B = (0.3, -0.3), (1.6, 1.2)  # (28.5, 9.8), (-9.8, -9.2): opposite sign
_A1, _B1, _C1 = (1.1, 0.4), (-0.3, 0.3), (0.5, 1.4)  # (9.6, 0.7), (28.5, 9.8), (14.0, -3.2)


def _revisit(name, points, labels, description):
    tasks = tuple(SuiteTask(p, W1, f"task {i + 1} ({lab})") for i, (p, lab) in enumerate(zip(points, labels)))
    return Suite(name, tasks, description=description, steps=(REVISIT_STEPS,) * len(tasks), family="lifelong-cl")

SUITES = {
    s.name: s
    for s in (
        # gravity (28.5, 9.8) N m at A, (-9.8, -9.2) at B: the feed-forward changes sign between tasks
        Suite("conflict", (SuiteTask((0.3, -0.3), W1, "task 1 (A)"), SuiteTask((1.6, 1.2), W1, "task 2 (B)"),
                           SuiteTask((0.3, -0.3), W1, "task 3 (A again)")),
              description="opposite gravity at the two operating points; task 3 returns to task 1"),
        # gravity (18.1, 4.4) and (22.7, 9.0) N m: different poses, similar feed-forward (a control suite)
        Suite("similar", (SuiteTask((0.8, 0.3), W1, "task 1 (A)"), SuiteTask((-0.8, 1.2), W1, "task 2 (B)"),
                          SuiteTask((0.8, 0.3), W1, "task 3 (A again)")),
              description="different poses, similar gravity feed-forward; little to forget"),
        # continual-learning suites with revisits (docs/lifelong-suite.md, round 4): >= 5 tasks of 2400 steps
        _revisit("revisit", (_A1, _B1, _A1, _B1, _A1), ("A'", "B'", "A' again", "B' again", "A' again"),
                 "A' B' A' B' A': same-sign gravity, 19 N m apart on joint 1; where a coarse basis forgets"),
        _revisit("revisit-conflict", (_A, _B, _A, _B, _A), ("A", "B", "A again", "B again", "A again"),
                 "A B A B A at the conflict suite's points (opposite gravity)"),
        _revisit("revisit-three", (_A1, _B1, _C1, _A1, _B1, _C1), ("A'", "B'", "C'", "A' again", "B' again", "C' again"),
                 "A' B' C' A' B' C': three operating points, each revisited once"),
    )
}


def get_suite(name: str, model="") -> Suite:
    """Suite ``name`` of :data:`SUITES`; with ``model`` (another arm than the paper's), the same
    tasks at that arm's operating points (:func:`arm_suite`).

    Parameters
    ----------
    name : str
        One of :data:`SUITES`.
    model : str or path-like
        Another arm's MJCF (path or packaged name); '' (default) or the paper arm: the suite as posed.

    Returns
    -------
    Suite
    """
    if name not in SUITES:
        raise ConfigError(f"unknown suite {name!r}; available: {', '.join(SUITES)}")
    if model and not is_paper_arm(model):
        return arm_suite(name, model)
    return SUITES[name]


@functools.lru_cache(maxsize=16)
def _arm_suite(name: str, path: str, mtime: float) -> Suite:
    base = SUITES[name]
    kind = _ARM_KINDS.get(name)
    if kind is None:
        raise ConfigError(f"suite {name!r} is posed at the paper arm's points; with another arm use one of "
                         f"{', '.join(_ARM_KINDS)}")
    model = load_model(path)
    op = operating_points(model, kind, amplitude=SUITE_AMPLITUDE)
    tasks = tuple(SuiteTask(tuple(op.points[d]), float(t.frequency), t.name) for t, d in zip(base.tasks, base.distinct))
    return Suite(name, tasks, (SUITE_AMPLITUDE,) * model.nq, base.blend, f"{base.description}; {Path(path).name}: {op.how}",
                 steps=base.steps, family=base.family)


#: the suites another arm can run, and the kind of operating-point pair each needs (two distinct points)
_ARM_KINDS = {"conflict": "conflict", "similar": "similar", "revisit-conflict": "conflict"}


def arm_suite(name: str, model) -> Suite:
    """Suite ``name`` (``'conflict'``, ``'similar'`` or ``'revisit-conflict'``) for another arm: the
    same sequence of tasks, its two operating points A and B chosen by their holding torques inside
    the joint limits and clear of self-contact (:func:`lhl_mujoco.plants.arms.operating_points`); the
    same frequency, blend and steps as the paper arm's suite, amplitude SUITE_AMPLITUDE on every joint.

    Parameters
    ----------
    name : str
        ``'conflict'``, ``'similar'`` or ``'revisit-conflict'``.
    model : str or os.PathLike
        The arm (a name, ``package://PKG/PATH`` or a path).

    Returns
    -------
    Suite
    """
    path = resolve_model(model)
    return _arm_suite(name, str(path), path.stat().st_mtime)


def suite_schedule(name: str, steps: Sequence[int] | None = None, dt: float = DT, model="") -> ReferenceSchedule:
    """The schedule of suite ``name`` (a key of :data:`SUITES`).

    Parameters
    ----------
    name : str
        A key of :data:`SUITES`.
    steps : sequence of int, optional
        Samples per task, one per task of the suite (default the suite's own).
    dt : float
        Sampling period, s.
    model : str or os.PathLike, optional
        Another arm than the paper's: the suite at its operating points (:func:`arm_suite`), starting
        at A (so x0 = x_d(0) is A at the sinusoid's initial velocity).

    Returns
    -------
    ReferenceSchedule
    """
    suite = get_suite(name, model)
    return suite.schedule(steps, dt, q0=suite.points[0] if suite is not SUITES[name] else None)


def suite_segment(name: str, segment: int, steps: Sequence[int] | None = None, dt: float = DT, model="") -> ReferenceSchedule:
    """Task ``segment`` of suite ``name`` as a schedule of its own: the same reference (blending from
    the previous task's point) and length, for a fresh learner to be compared with the suite's.

    Parameters
    ----------
    name : str
        A key of :data:`SUITES`.
    segment : int
        The task's index in the suite.
    steps, dt, model
        As :func:`suite_schedule`.

    Returns
    -------
    ReferenceSchedule
        One task.
    """
    full = suite_schedule(name, steps, dt, model)
    if not 0 <= int(segment) < len(full.tasks):
        raise ConfigError(f"suite {name!r} has tasks 0..{len(full.tasks) - 1}, got segment {segment!r}")
    return ReferenceSchedule((full.tasks[int(segment)],), full.dt)
