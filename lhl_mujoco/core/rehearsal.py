"""Rehearsal: a replay memory of earlier tasks that the actor keeps training on (``actor.rehearsal``).

Replay that keeps samples of earlier tasks across a switch is the strongest baseline of
continual-RL benchmarks (Continual World's reservoir replay; for the actor, behaviour cloning on
the replayed states, Wolczyk et al. 2022).  Here:

* while a task's actor learns (inside ``actor.learn_window``), a reservoir of up to
  ``rehearsal_memory`` augmented states X_a is sampled uniformly from the steps it learned on;
* at the task switch the reservoir is frozen with its targets, the actor's own output u_hat(X_a)
  at that moment (what the task taught), and joins the memory; the memory keeps the last
  ``rehearsal_tasks`` tasks;
* at every later actor step, ``rehearsal`` memory samples are drawn uniformly and each takes the
  step of law (29) toward its target:  W <- W - alpha_u phi u~^T / (phi^T phi + 1),
  u~ = u_hat(X_j) - target_j (clipped as the actor's own error is).

The actor's penalty of online EWC (D18) with Fisher E[phi phi^T] is, in expectation, the same squared
output change over the task's states, anchored to one set of weights for every earlier task; the
memory anchors each task to the output it had when that task was left.
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core import laws
from lhl_mujoco.errors import ConfigError

__all__ = ["ActorRehearsal"]


class ActorRehearsal:
    """The memory and the replayed steps of one controller (see the module docstring).

    Parameters
    ----------
    per_step : int
        Memory samples replayed at each actor step.
    memory : int
        States kept per task.
    tasks : int
        Tasks kept (the most recent ones).
    seed : int
        Seeds the reservoir and the draws (a stream of its own: the probing noise is not touched).
    """

    def __init__(self, per_step: int, memory: int, tasks: int, seed: int = 0):
        for name, v, low in (("per_step", per_step, 1), ("memory", memory, 1), ("tasks", tasks, 1)):
            if int(v) != v or v < low:
                raise ConfigError(f"rehearsal {name} must be an integer >= {low}, got {v!r}")
        self.per_step, self.capacity, self.tasks = int(per_step), int(memory), int(tasks)
        self.rng = np.random.default_rng([int(seed), 2])
        self.current: list[np.ndarray] = []
        self.seen = 0
        self.X = None  # (N, d) the memory's states, all kept tasks together
        self.T = None  # (N, m) their targets
        self.parts: list[tuple[np.ndarray, np.ndarray]] = []
        self.replayed = 0

    def observe(self, X) -> None:
        """A state the actor learned on in the current task (reservoir sampling).

        Parameters
        ----------
        X : array_like of shape (2 n,)
            The augmented state X_a.
        """
        self.seen += 1
        if len(self.current) < self.capacity:
            self.current.append(np.array(X, float))
            return
        j = int(self.rng.integers(self.seen))
        if j < self.capacity:
            self.current[j] = np.array(X, float)

    def on_switch(self, feedforward) -> None:
        """The task ends: its reservoir joins the memory with targets ``feedforward(X)`` (the actor now).

        Parameters
        ----------
        feedforward : callable
            ``feedforward(X_a) -> u_hat`` of the actor as the task ends.
        """
        if self.current:
            X = np.array(self.current)
            T = np.array([feedforward(x) for x in X])
            self.parts = (self.parts + [(X, T)])[-self.tasks:]
            self.X = np.concatenate([p[0] for p in self.parts])
            self.T = np.concatenate([p[1] for p in self.parts])
        self.current, self.seen = [], 0

    @property
    def size(self) -> int:
        """States in the memory (0 before the first switch)."""
        return 0 if self.X is None else len(self.X)

    def step(self, W, features, alpha_u: float, clip: float, clip_mode: str) -> np.ndarray:
        """``per_step`` replayed steps of (29) on the output weights ``W`` (returns the new W).

        ``features(X) -> phi`` is the actor's last hidden layer (its frozen features).

        Parameters
        ----------
        W : numpy.ndarray
            The actor's output weights.
        features : callable
            ``features(X_a) -> phi``.
        alpha_u : float
            The actor's step size (29).
        clip : float
            The control-input error's clip (``actor.error_clip``).
        clip_mode : str
            How it clips (``actor.error_clip_mode``).

        Returns
        -------
        numpy.ndarray
            The new W (``W`` itself when the memory is empty).
        """
        if self.X is None:
            return W
        for j in self.rng.integers(len(self.X), size=self.per_step):
            phi = features(self.X[j])
            ut = laws.actor_error(phi @ W, self.T[j], clip, clip_mode)
            W = laws.actor_output_step(W, phi, ut, alpha_u)
            self.replayed += 1
        return W

    def state(self) -> dict:
        """``{"size", "tasks_kept", "replayed"}``: the memory's size, the tasks in it and the replayed steps so far."""
        return {"size": self.size, "tasks_kept": len(self.parts), "replayed": self.replayed}
