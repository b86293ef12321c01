"""Continual-learning probes: a frozen copy of the controller, evaluated while it learns.

At regular checkpoints of a rollout (every ``every`` steps, and at the end) a *frozen copy* of the
controller -- its weights at that step, no learning, no probing noise -- tracks each distinct task's
reference for a short window on a second plant of the same kind, from the reference's own state at
the window's start (zero initial error).  The RMS ||e|| of each window, ``error_i(t)``, is what
shows forgetting in the continual-learning sense: task 1's error rising while task 2 is learned.

At the end of each task (just before each switch, and at the end of the run) the learned
feed-forward u_hat is evaluated along the segment between the schedule's operating points, at
e = 0 and q_d' = 0, through the controller's own policy (so any actor features work), beside the
torque that holds the plant at rest there (the true gravity torque).

Tasks with the same reference over the window (task 3 returning to task 1) share one probe.
Everything is opt-in (``RunSpec(probe_every=...)``): a study that does not ask pays nothing.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from lhl_mujoco.backends import numba_rollout
from lhl_mujoco.core.continual import unwrap
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.errors import DIVERGED, ConfigError
from lhl_mujoco.plants import dynamics
from lhl_mujoco.plants.linear import holding_control
from lhl_mujoco.plants.model import MAX_VALUE
from lhl_mujoco.plants.native import native_ready
from lhl_mujoco.runs.record import Probes
from lhl_mujoco.runs.schedule import ReferenceSchedule

__all__ = ["DEFAULT_WINDOW", "DEFAULT_EVERY", "Prober", "frozen_copy", "frozen_policy", "probe_references",
           "rest_torque", "segment"]

#: Task-local steps of each probe window: after a suite's 3 s blend, the first 5 s at the operating
#: point (the recall window of analysis/continual.py).
DEFAULT_WINDOW = (300, 800)
#: Steps between checkpoints when a study turns the probes on.
DEFAULT_EVERY = 250


def frozen_copy(controller):
    """A copy of ``controller`` that the live one does not share state with.

    An :class:`LHLController` (or the one inside a continual wrapper, core/continual.py) is copied by
    :meth:`~LHLController.copy` (its state, on its backend);
    anything else is deep-copied.

    Parameters
    ----------
    controller : object
        The live controller.

    Returns
    -------
    object
        The copy.
    """
    controller = unwrap(controller)
    if isinstance(controller, LHLController):
        return controller.copy()
    return copy.deepcopy(controller)


def frozen_policy(controller):
    """The noise-free policy of a frozen copy: ``(x, x_d, x_d_next) -> u`` and ``(x, x_d) -> u_hat``.

    For an :class:`LHLController` it is :meth:`~LHLController.policy` (u0 and the actor as in force
    at the copy's step, no probing noise); for another controller ``act`` (no learned part: u_hat is
    the control at zero error).

    Parameters
    ----------
    controller : object
        A frozen copy (:func:`frozen_copy`); it is never asked to learn.

    Returns
    -------
    tuple of callable
        ``(act, feedforward)``.
    """
    if isinstance(controller, LHLController):
        return (lambda x, xd, xdn=None: controller.policy(x, xd)[0]), (lambda x, xd: controller.policy(x, xd)[1])
    return controller.act, (lambda x, xd: controller.act(x, xd, xd))


def probe_references(schedule: ReferenceSchedule, window: Sequence[int] = DEFAULT_WINDOW):
    """The distinct tasks' references over the probe window.

    Parameters
    ----------
    schedule : ReferenceSchedule
        The run's tasks.
    window : (int, int)
        Task-local steps [start, stop); ``stop`` at most the shortest task's length.

    Returns
    -------
    tuple
        ``(tasks, same_as, refs)``: the schedule index of each probed task (the first task with its
        reference), ``same_as[i]`` the probe column of schedule task i, and each probe's x_d over the
        window, shape (stop - start + 1, n).
    """
    start, stop = (int(v) for v in window)
    shortest = min(t.steps for t in schedule.tasks)
    if not 0 <= start < stop <= shortest:
        raise ConfigError(f"probe window [{start}, {stop}) must lie within the shortest task (0..{shortest})")
    tasks, refs, same_as = [], [], []
    for i, (task, (b0, _)) in enumerate(zip(schedule.tasks, schedule.bounds)):
        local = np.arange(start, stop + 1)
        clock = local if task.restart_clock else local + b0
        xd = np.asarray(task.reference(clock * schedule.dt), float)
        hit = next((j for j, r in enumerate(refs) if r.shape == xd.shape and np.allclose(r, xd, rtol=0, atol=1e-9)), None)
        if hit is None:
            tasks.append(i)
            refs.append(xd)
            hit = len(refs) - 1
        same_as.append(hit)
    return tasks, same_as, refs


def segment(points, extend: float = 0.25, n: int = 61) -> tuple[np.ndarray, np.ndarray]:
    """q_d along the segment between two poses, extended by ``extend`` of its length past both ends.

    Parameters
    ----------
    points : array_like, shape (2, nq)
        The end poses A and B (rad).
    extend : float
        Fraction of |B - A| added before A and after B.
    n : int
        Number of poses.

    Returns
    -------
    tuple of numpy.ndarray
        ``(s, q)``: the parameter s (0 at A, 1 at B), shape (n,), and q = A + s (B - A), shape (n, nq).
    """
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[0] != 2:
        raise ConfigError(f"points must have shape (2, nq), got {p.shape}")
    s = np.linspace(-float(extend), 1.0 + float(extend), int(n))
    return s, p[0] + s[:, None] * (p[1] - p[0])


def rest_torque(plant, q: np.ndarray) -> np.ndarray:
    """The control that holds ``plant`` still at each pose of ``q``: the true gravity torque at rest.

    Parameters
    ----------
    plant : Plant
        A MuJoCo plant (any MJCF arm: the actuator force equal to ``qfrc_bias`` at q' = 0,
        :func:`lhl_mujoco.plants.linear.holding_control`) or the analytic paper arm
        (:func:`lhl_mujoco.plants.dynamics.gravity_torque`).
    q : array_like, shape (G, nq)
        The poses, rad.

    Returns
    -------
    numpy.ndarray, shape (G, m)
        N m; NaN where the plant is neither.
    """
    q = np.atleast_2d(np.asarray(q, float))
    model = getattr(plant, "model", None)
    if isinstance(model, mujoco.MjModel):
        data = mujoco.MjData(model)
        return np.array([holding_control(model, qi, data) for qi in q])
    if q.shape[1] == dynamics.N_INPUT and plant.m == dynamics.N_INPUT:
        return np.asarray(dynamics.gravity_torque(q), float)
    return np.full((q.shape[0], plant.m), np.nan)


@dataclass
class _Window:
    xd: np.ndarray  # (W + 1, n)
    rows: list  # per-step rows of xd
    x0: np.ndarray


class Prober:
    """Probes one rollout: ``checkpoint(k, controller)`` every ``every`` steps, ``task_end(k, controller)``
    before each switch and at the end; :meth:`result` gives the :class:`~lhl_mujoco.runs.record.Probes`.

    Parameters
    ----------
    schedule : ReferenceSchedule
        The run's tasks.
    plant : Plant
        A second plant of the run's kind, made before the rollout (a MuJoCo model cannot be compiled
        while the live run's control callback is installed); the probes reset and step it.
    every : int
        Steps between checkpoints (> 0).
    window : (int, int)
        Task-local probe window, see :func:`probe_references`; cut to the shortest task.
    points : array_like, shape (2, nq), optional
        The ends of the feed-forward segment (a suite's two operating points); default the mean q_d
        of the first two distinct probe windows (the only one's and q = 0 when there is one).
    extend : float
        See :func:`segment`.
    n_points : int
        Poses along the segment.
    divergence_state : float
        A probe whose state leaves |x| <= this is stopped and scored NaN.
    """

    def __init__(self, schedule: ReferenceSchedule, plant, every: int = DEFAULT_EVERY, window=DEFAULT_WINDOW, points=None,
                 extend: float = 0.25, n_points: int = 61, divergence_state: float = 1e3):
        if int(every) != every or every < 1:
            raise ConfigError(f"probe every must be a positive integer, got {every!r}")
        self.schedule, self.plant, self.every = schedule, plant, int(every)
        # tasks shorter than the window (a short --steps): the window ends with the shortest task
        shortest = min(t.steps for t in schedule.tasks)
        start, stop = int(window[0]), int(window[1])
        self.window = (start, stop) if stop <= shortest else (min(start, shortest // 2), shortest)
        self.tasks, self.same_as, refs = probe_references(schedule, self.window)
        self.windows = [_Window(np.ascontiguousarray(r, float), list(r), r[0].copy()) for r in refs]
        self.names = [schedule.tasks[i].name or f"task {i + 1}" for i in self.tasks]
        nq = schedule.n_state // 2
        if points is None:
            means = [r[:, :nq].mean(axis=0) for r in refs[:2]]
            points = means if len(means) == 2 else [means[0], np.zeros(nq)]
        self.points = np.asarray(points, float)
        self.s, self.q = segment(self.points, extend, n_points)
        self.gravity = rest_torque(plant, self.q)
        self.lim = float(divergence_state)
        self.steps: list[int] = []
        self.rms: list[np.ndarray] = []
        self.ff_steps: list[int] = []
        self.ff: list[np.ndarray] = []
        self.n_probe_steps = 0
        self.n_compiled = 0  # windows run by the compiled loop (the rest: the Python loop)
        self._fixed: dict = {}  # a fixed policy's window results (it scores the same at every checkpoint)
        native = getattr(plant, "native", None)
        self._native = native() if callable(native) else None
        n, m = schedule.n_state, plant.m
        self._scratch = (np.zeros(n), np.zeros(m), np.zeros(m), np.zeros(3), np.zeros((1, m)))

    def checkpoints(self, total_steps: int) -> list[int]:
        """The steps k at which :meth:`checkpoint` is due: 0, every, 2 every, ..., every switch (the
        end of each task) and ``total_steps``.

        Parameters
        ----------
        total_steps : int
            Steps of the run.

        Returns
        -------
        list of int
        """
        switches = {int(s) for s in self.schedule.switch_steps if 0 < s < total_steps}
        return sorted(set(range(0, int(total_steps), self.every)) | switches | {int(total_steps)})

    def _track(self, act, w: _Window) -> float:
        plant, lim = self.plant, self.lim
        x = plant.reset(w.x0)
        limit = getattr(plant, "limit_policy", None)
        if limit is not None:
            act = limit(act)
        rows, sq = w.rows, 0.0
        W = len(rows) - 1
        isfinite = math.isfinite
        try:
            for j in range(W):
                x = plant.step(act(x, rows[j], rows[j + 1]))
                self.n_probe_steps += 1
                v = x.tolist()  # on plain floats: a finite sum has no NaN/inf term, then max / min bound every entry
                if not (isfinite(sum(v)) and max(v) <= lim and min(v) >= -lim):
                    return math.nan
                e = x - rows[j + 1]
                sq += e @ e
        except DIVERGED:
            return math.nan
        return math.sqrt(sq / W)

    def _compiled_track(self, compiled, w: _Window) -> float | None:
        """:meth:`_track` of a compiled controller's frozen policy as one compiled loop
        (:func:`lhl_mujoco.backends.numba_rollout.frozen_window`): the same samples, the same result;
        None when the Python loop must run it (it words an error the compiled loop only detected)."""
        ctx, k, task_k = compiled
        x, u, uh, out, noise = self._scratch
        self.plant.reset(w.x0)
        status = numba_rollout.frozen_window(ctx, k, task_k, noise, w.xd, self._native, min(self.lim, MAX_VALUE), x, u, uh, out)
        if status in (numba_rollout.ACT_FAILED, numba_rollout.CONTROL_NOT_FINITE):
            return None
        self.n_compiled += 1
        self.n_probe_steps += int(out[1])
        if hasattr(self.plant, "clipped"):
            self.plant.clipped += int(out[2])
        if status != numba_rollout.OK:  # PLANT_DIVERGED, OUT_OF_BOUND
            return math.nan
        return math.sqrt(out[0] / (len(w.rows) - 1))

    def _score(self, frozen, w: _Window) -> float:
        compiled = frozen.compiled_policy() if isinstance(frozen, LHLController) else None
        if compiled is not None and self._native is not None and native_ready():
            r = self._compiled_track(compiled, w)
            if r is not None:
                return r
        return self._track(frozen_policy(frozen)[0], w)

    def checkpoint(self, k: int, controller) -> None:
        """Evaluate a frozen copy of ``controller`` (its weights before step ``k``) on every probe window.

        A compiled controller's windows run as one compiled loop each on a MuJoCo plant
        (:meth:`_compiled_track`); a fixed policy (``fixed_policy``: u0, computed torque) is scored
        once and its scores reused, as they cannot change.

        Parameters
        ----------
        k : int
            The step.
        controller : LHLController
            The learning controller (copied and frozen; it is not changed).
        """
        live = unwrap(controller)
        fixed = getattr(live, "fixed_policy", False) is True
        if fixed and self._fixed:
            rms = self._fixed["rms"]
        else:
            frozen = frozen_copy(controller)
            rms = np.array([self._score(frozen, w) for w in self.windows])
            if fixed:
                self._fixed["rms"] = rms
        self.steps.append(int(k))
        self.rms.append(rms.copy())

    def task_end(self, k: int, controller) -> None:
        """Snapshot the feed-forward along the segment (the controller as it ends the task before step ``k``).

        Parameters
        ----------
        k : int
            The step.
        controller : LHLController
            The learning controller (copied and frozen; it is not changed).
        """
        _, ff = frozen_policy(frozen_copy(controller))
        n = self.schedule.n_state
        out = []
        for q in self.q:
            xd = np.concatenate([q, np.zeros(n - q.size)])
            out.append(np.asarray(ff(xd, xd), float))
        self.ff_steps.append(int(k))
        self.ff.append(np.array(out))

    def result(self) -> Probes:
        """What was probed, as a :class:`~lhl_mujoco.runs.record.Probes`."""
        m = self.plant.m
        return Probes(steps=np.array(self.steps, int), tasks=np.array(self.tasks, int), names=list(self.names),
                      same_as=np.array(self.same_as, int), window=np.array(self.window, int),
                      rms=np.array(self.rms, float).reshape(len(self.steps), len(self.tasks)),
                      ff_steps=np.array(self.ff_steps, int), ff_s=self.s, ff_q=self.q, ff_points=self.points,
                      ff=np.array(self.ff, float).reshape(len(self.ff_steps), self.s.size, m),
                      gravity=self.gravity)
