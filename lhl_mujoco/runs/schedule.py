"""Reference trajectories x_d and multi-task schedules, eqs (2) and (41).

A reference gives the desired state x_d(t) = [q_d(t); q_d_dot(t)] in closed form.  The
paper's (41) is a decaying sinusoid, written with ``k`` but meant as time t = k * dt
(at 10 ms per sample, k in (0, 3000] is 30 s):

    x_d(t) = e^{-t/4} [sin t, cos t, cos t - 1/4 sin t, -sin t - 1/4 cos t]

and Section IV-B's second task doubles the frequency (its printed third component,
``2 cos 2k - 0.25 cos 2k``, is a typo for the derivative ``2 cos 2k - 0.25 sin 2k``; D8).

The clock: as printed, every task reads the global time, so by the second task
e^{-30/4} < 1e-3 and tasks 2 and 3 are regulation to zero.  ``restart_clock=True`` restarts
each task's clock at its onset, which gives three distinct tasks at the price of a reference
jump at each switch (D9).  Both are supported; the studies default to restarting.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from lhl_mujoco._deprecation import deprecated_attribute
from lhl_mujoco.core.problem import DT
from lhl_mujoco.errors import ConfigError

__all__ = ["DecayingSinusoid", "Setpoint", "Blended", "Task", "ReferenceSchedule", "paper_reference", "single_task_schedule", "paper_schedule", "build_schedule"]


@dataclass(frozen=True)
class DecayingSinusoid:
    """q_d,i(t) = A_i e^{-a t} sin(w t + phase_i), velocities its exact derivative.

    The default phases (0, pi/2) give the paper's [sin, cos] pair.

    Parameters
    ----------
    frequency : float
        w, rad/s (default 1, eq (41)).
    decay : float
        a, 1/s (default 0.25, eq (41)).
    amplitude : tuple of float
        A_i per joint, rad (default (1, 1)).
    phase : tuple of float
        Per joint, rad (default (0, pi/2)).
    offset : tuple of float
        A constant added to each joint's angle, rad (default 0).
    """

    frequency: float = 1.0
    decay: float = 0.25
    amplitude: tuple[float, ...] = (1.0, 1.0)
    phase: tuple[float, ...] = (0.0, np.pi / 2)
    offset: tuple[float, ...] = (0.0, 0.0)

    def __post_init__(self):
        n = len(self.amplitude)
        if len(self.phase) != n or len(self.offset) != n:
            raise ConfigError(
                f"reference amplitude, phase and offset must have the same length, got {len(self.amplitude)}, {len(self.phase)}, {len(self.offset)}"
            )
        for name in ("frequency", "decay"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ConfigError(f"reference {name} must be finite, got {v}")

    @property
    def n_joints(self) -> int:
        """The joints the reference drives (x_d has 2 n_joints entries)."""
        return len(self.amplitude)

    def transition(self, dt: float):
        """(Phi, c) with x_d(t + dt) = Phi x_d(t) + c exactly: each joint's q - offset obeys
        q'' + 2 a q' + (a^2 + w^2) q = 0, so the reference generator h of (2) is affine.

        Parameters
        ----------
        dt : float
            The step, s.

        Returns
        -------
        Phi : numpy.ndarray of shape (2 n, 2 n)
        c : numpy.ndarray of shape (2 n,)
        """
        from scipy.linalg import expm

        n = self.n_joints
        w, a = self.frequency, self.decay
        Ac = np.zeros((2 * n, 2 * n))
        Ac[:n, n:] = np.eye(n)
        Ac[n:, :n] = -(a * a + w * w) * np.eye(n)
        Ac[n:, n:] = -2.0 * a * np.eye(n)
        Phi = expm(Ac * dt)
        o = np.concatenate([np.asarray(self.offset, float), np.zeros(n)])
        return Phi, o - Phi @ o

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)[..., None]
        A = np.asarray(self.amplitude)
        ph = np.asarray(self.phase)
        w, a = self.frequency, self.decay
        env = np.exp(-a * t)
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        q = np.asarray(self.offset) + A * env * s
        qd = A * env * (w * c - a * s)
        return np.concatenate([q, qd], axis=-1)


@dataclass(frozen=True)
class Setpoint:
    """A constant joint-space goal q_d with zero velocity.

    Parameters
    ----------
    position : tuple of float
        q_d per joint, rad (default (0, 0)).
    """

    position: tuple[float, ...] = (0.0, 0.0)

    @property
    def n_joints(self) -> int:
        """The joints the reference drives (x_d has 2 n_joints entries)."""
        return len(self.position)

    def transition(self, dt: float):
        """(Phi, c) = (I, 0): x_d(t + dt) = x_d(t).

        Parameters
        ----------
        dt : float
            The step, s (any).

        Returns
        -------
        Phi : numpy.ndarray of shape (2 n, 2 n)
        c : numpy.ndarray of shape (2 n,)
        """
        n = self.n_joints
        return np.eye(2 * n), np.zeros(2 * n)

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        q = np.broadcast_to(np.asarray(self.position, float), t.shape + (len(self.position),))
        return np.concatenate([q, np.zeros_like(q)], axis=-1)


@dataclass(frozen=True)
class Blended:
    """A reference reached from the pose ``start`` over ``blend`` seconds instead of jumped to.

    ``q_d(t) = reference(t).q + (1 - s(t / blend)) (start - target)`` with the quintic
    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (s' = s'' = 0 at both ends), velocities its exact derivative;
    ``target`` is the reference's own centre (a sinusoid's offset, a setpoint's position).  On a
    sinusoid with decay 0 this is the suites' blended sinusoid (runs/suites.py).

    Parameters
    ----------
    reference : DecayingSinusoid or Setpoint
        The reference blended into.
    start : tuple of float
        The pose the blend starts from, rad (one entry per joint).
    blend : float
        The blend's duration, s (default 3).
    """

    reference: object
    start: tuple
    blend: float = 3.0

    def __post_init__(self):
        if len(self.start) != self.reference.n_joints:
            raise ConfigError(f"blend start has {len(self.start)} entries for a {self.reference.n_joints}-joint reference")
        if not (np.isfinite(self.blend) and self.blend > 0):
            raise ConfigError(f"blend must be a positive number of seconds, got {self.blend}")

    @property
    def n_joints(self) -> int:
        """The joints the reference drives (x_d has 2 n_joints entries)."""
        return self.reference.n_joints

    @property
    def target(self) -> np.ndarray:
        """The reference's centre: a sinusoid's offset, a setpoint's position (rad)."""
        ref = self.reference
        return np.asarray(ref.offset if hasattr(ref, "offset") else ref.position, float)

    def __call__(self, t) -> np.ndarray:
        x = np.array(self.reference(t), dtype=float)
        t = np.asarray(t, dtype=float)[..., None]
        tau = np.clip(t / self.blend, 0.0, 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        ds = 30.0 * tau * tau * (1.0 - tau) ** 2 / self.blend
        gap = np.asarray(self.start, float) - self.target
        n = self.n_joints
        x[..., :n] += (1.0 - s) * gap
        x[..., n:] -= ds * gap
        return x


def paper_reference(frequency: float = 1.0) -> DecayingSinusoid:
    """Eq (41) (frequency 1) and Section IV-B's second task (frequency 2).

    Parameters
    ----------
    frequency : float
        rad/s (default 1).

    Returns
    -------
    DecayingSinusoid
    """
    return DecayingSinusoid(frequency=frequency, decay=0.25)


@dataclass(frozen=True)
class Task:
    """One task of a schedule: a reference tracked for a number of samples.

    Parameters
    ----------
    reference : callable
        ``t -> x_d(t)`` (s -> [q_d, q_d'] of 2 n_joints entries), with an ``n_joints`` attribute
        (:class:`DecayingSinusoid`, :class:`Setpoint`, :class:`Blended`, ...).
    steps : int
        Samples of the task.
    restart_clock : bool
        The reference's clock starts at 0 at the task's onset (default True, D9); False reads
        the schedule's global clock.
    name : str
        Its name in tables and figures.
    """

    reference: object
    steps: int
    restart_clock: bool = True
    name: str = ""

    def __post_init__(self):
        if int(self.steps) != self.steps or self.steps <= 0:
            raise ConfigError(f"task steps must be a positive integer, got {self.steps!r}")


@dataclass(frozen=True)
class ReferenceSchedule:
    """A sequence of tasks sampled at ``dt``; sample k lies in exactly one task.

    ``xd_array()`` gives x_d(0..K) (K + 1 samples: the state after the last step has a
    reference too); ``task_array()`` gives the task index of steps 0..K-1.

    Parameters
    ----------
    tasks : tuple of Task
        At least one; all with references of the same size.
    dt : float
        Sample time, s (default 0.01).
    """

    tasks: tuple[Task, ...]
    dt: float = DT

    def __post_init__(self):
        if not self.tasks:
            raise ConfigError("a schedule needs at least one task")
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ConfigError(f"dt must be positive, got {self.dt}")
        n = {t.reference.n_joints for t in self.tasks}
        if len(n) != 1:
            raise ConfigError(f"all tasks must have references of the same size, got joint counts {sorted(n)}")

    @property
    def n_state(self) -> int:
        """n = 2 n_joints, the size of x_d."""
        return 2 * self.tasks[0].reference.n_joints

    @property
    def total_steps(self) -> int:
        """K, the samples of all tasks."""
        return int(sum(t.steps for t in self.tasks))

    @property
    def switch_steps(self) -> list[int]:
        """First step of tasks 2, 3, ... (the steps at which the task changes)."""
        return [int(s) for s in np.cumsum([t.steps for t in self.tasks])[:-1]]

    @property
    def bounds(self) -> list[tuple[int, int]]:
        """[start, stop) step range of each task."""
        edges = [0] + [int(s) for s in np.cumsum([t.steps for t in self.tasks])]
        return [(edges[i], edges[i + 1]) for i in range(len(self.tasks))]

    def task_array(self) -> np.ndarray:
        """The task index of steps 0..K-1, shape (K,), int."""
        return np.concatenate([np.full(t.steps, i, dtype=int) for i, t in enumerate(self.tasks)])

    def xd_next_array(self) -> np.ndarray:
        """x_d(k+1) as task(k) continues it, for k = 0..K-1: equal to xd_array()[k + 1] except
        at the last step of a task, where it is that task's own next reference, not the new
        task's.  A transition that straddles a switch therefore stays a transition of (6): the
        reference jump is exogenous, and learning from it (TD error ~1e4) wrecks the critic."""
        out = []
        start = 0
        for task in self.tasks:
            k = np.arange(start + 1, start + task.steps + 1)
            local = k - start if task.restart_clock else k
            out.append(task.reference(local * self.dt))
            start += task.steps
        return np.concatenate(out, axis=0)

    def xd_array(self) -> np.ndarray:
        """x_d at samples 0..K, shape (K + 1, n); each task on its own clock when it restarts it."""
        out = []
        start = 0
        for i, task in enumerate(self.tasks):
            k = np.arange(start, start + task.steps + (1 if i == len(self.tasks) - 1 else 0))
            local = k - start if task.restart_clock else k
            out.append(task.reference(local * self.dt))
            start += task.steps
        return np.concatenate(out, axis=0)


def single_task_schedule(steps: int = 3000, frequency: float = 1.0, dt: float = DT) -> ReferenceSchedule:
    """Section IV-A: one task on eq (41).

    Parameters
    ----------
    steps : int
        Samples in the task (3000 = 30 s at 10 ms).
    frequency : float
        The sinusoid's frequency, rad/s (eq (41): 1).
    dt : float
        Sampling period, s.

    Returns
    -------
    ReferenceSchedule
    """
    return ReferenceSchedule((Task(paper_reference(frequency), steps, True, f"w={frequency:g}"),), dt)


def paper_schedule(steps: Sequence[int] = (3000, 3000, 4000), restart_clock: bool = True, dt: float = DT) -> ReferenceSchedule:
    """Section IV-B: tasks 1, 2, 3 = eq (41), its doubled frequency, eq (41) again.

    Parameters
    ----------
    steps : sequence of 3 int
        Samples per task.
    restart_clock : bool
        Restart each task's clock at its onset (D9); False reads the global clock, as printed.
    dt : float
        Sampling period, s.

    Returns
    -------
    ReferenceSchedule
    """
    freqs = (1.0, 2.0, 1.0)
    if len(steps) != 3:
        raise ConfigError(f"the paper's schedule has three tasks, got {len(steps)} step counts")
    return ReferenceSchedule(
        tuple(Task(paper_reference(f), int(s), restart_clock, f"task {i + 1} (w={f:g})") for i, (f, s) in enumerate(zip(freqs, steps))),
        dt,
    )


def build_schedule(tasks, dt: float = DT) -> ReferenceSchedule:
    """A schedule from task dicts, as a scenario file gives them.

    Parameters
    ----------
    tasks : sequence of dict
        Each with ``reference`` ('sinusoid' | 'setpoint'), ``steps``, optionally
        ``restart_clock`` and ``name``, the reference's parameters, and ``blend`` (s) with ``start``
        (the pose the task's reference starts from: :class:`Blended`).
    dt : float
        Sampling period, s.

    Returns
    -------
    ReferenceSchedule
    """
    out = []
    for t in tasks:
        t = dict(t)
        kind = t.pop("reference")
        steps = t.pop("steps")
        restart = t.pop("restart_clock", True)
        name = t.pop("name", "")
        blend, start = t.pop("blend", None), t.pop("start", None)
        ref = DecayingSinusoid(**t) if kind == "sinusoid" else Setpoint(**t)
        if blend:  # reached from the previous task's centre (``start``) over ``blend`` s
            ref = Blended(ref, tuple(start), float(blend))
        out.append(Task(ref, steps, restart, name or f"{kind}"))
    return ReferenceSchedule(tuple(out), dt)


#: Names of earlier releases, kept as deprecated aliases (they warn once, and are the same objects).
_RENAMED = {"paper_multitask": "paper_schedule", "single_task": "single_task_schedule"}


def __getattr__(name: str):
    return deprecated_attribute(__name__, name, _RENAMED)
