"""Online elastic weight consolidation, eqs (31)-(33), for the critic and (extension) the actor.

During a task, :class:`FisherAccumulator` averages the Fisher estimate of each weight group:

* critic output layer: F_w = E[J J^T] with J = d E_TD / d w_c = Delta phi_c (the paper's
  "Jacobian of the TDE"), a full (p, p) matrix;
* critic hidden layers: the diagonal F_v = E[(d E_TD / d v_c)^2], by backpropagation (the
  printed F_v formula is garbled; D14);
* actor output layer (extension, D18): F_a = E[phi_a phi_a^T] = E[J J^T] with J = d u_hat / d w_a.

At a task switch :meth:`OnlineEWC.consolidate` freezes the anchors w* (the weights at the end of
the task) and folds the task's Fisher into the running one, F <- decay F + F_task (online EWC:
any number of tasks, one anchor).  The penalty gradient lambda F (w - w*) enters the update laws
(32)/(33); before the first switch there is no anchor and no penalty.

The arrays are allocated once and updated in place (the controller step holds references);
:func:`fisher_add_full` / :func:`fisher_add_diagonal` are the per-sample kernels.
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core.kernel import kernel
from lhl_mujoco.core.linalg import rank1
from lhl_mujoco.errors import ConfigError


@kernel
def fisher_add_full(acc, count, jac):
    """One Fisher sample J J^T into the running sum ``acc`` (``count`` a 1-element array)."""
    rank1(acc, 1.0, jac, jac)
    count[0] += 1


@kernel
def fisher_add_diagonal(acc, count, jac):
    """One diagonal Fisher sample J .* J into ``acc``."""
    acc += jac * jac
    count[0] += 1


class FisherAccumulator:
    """Running mean of Fisher samples (outer products or elementwise squares)."""

    def __init__(self, shape, full: bool):
        self.full = bool(full)
        self.shape = tuple(shape)
        self.sum = np.zeros(self.shape)
        self.counts = np.zeros(1, np.int64)

    count = property(lambda self: int(self.counts[0]), lambda self, v: self.counts.__setitem__(0, v))

    def add(self, jac):
        jac = np.asarray(jac, float)
        (fisher_add_full if self.full else fisher_add_diagonal)(self.sum, self.counts, jac)

    def mean(self):
        return self.sum / max(self.count, 1)

    def reset(self):
        self.sum[...] = 0.0
        self.counts[0] = 0


class OnlineEWC:
    """Anchors and Fisher for a list of weight arrays (one group per layer)."""

    def __init__(self, shapes, full, lam, decay: float = 1.0):
        if isinstance(full, bool):
            full = [full] * len(shapes)
        if np.isscalar(lam):
            lam = [lam] * len(shapes)
        for v in lam:
            if not (v >= 0 and np.isfinite(v)):
                raise ConfigError(f"consolidation strength lambda must be finite and >= 0, got {v!r}")
        if not 0 <= decay <= 1:
            raise ConfigError(f"online-EWC decay must be in [0, 1], got {decay!r}")
        self.lam = [float(v) for v in lam]
        self.decay = float(decay)
        self.acc = []
        for s, f in zip(shapes, full):
            s = tuple(s)
            self.acc.append(FisherAccumulator((s[0], s[0]) if f else s, f))
        self.fisher = [np.zeros(a.shape) for a in self.acc]
        self.anchor_values = [np.zeros(tuple(s)) for s in shapes]  # w*, valid once a task was consolidated
        self.tasks_consolidated = 0

    @property
    def active(self) -> bool:
        return self.tasks_consolidated > 0

    @property
    def anchors(self) -> list:
        """w* of each group (None before the first consolidation)."""
        return list(self.anchor_values) if self.active else [None] * len(self.acc)

    def observe(self, jacobians):
        for a, j in zip(self.acc, jacobians):
            if j is not None:
                a.add(j)

    def consolidate(self, weights):
        """Task switch: F <- decay F + F_task, anchors <- current weights, restart accumulation."""
        for F, a, anchor, w in zip(self.fisher, self.acc, self.anchor_values, weights):
            F *= self.decay
            F += a.mean()
            anchor[...] = w
            a.reset()
        self.tasks_consolidated += 1

    def grad(self, i, w):
        """lambda_i F_i (w - w*_i) for group i (matrix F: F @ (w - w*); diagonal F: F * (w - w*))."""
        if not self.active or self.lam[i] == 0.0:
            return None
        d = w - self.anchor_values[i]
        F = self.fisher[i]
        return self.lam[i] * (F @ d if self.acc[i].full else F * d)

    def penalty(self, weights) -> float:
        """(1/2) sum_i lambda_i |w_i - w*_i|^2_{F_i}, the regulariser of (31)."""
        if not self.active:
            return 0.0
        total = 0.0
        for i, w in enumerate(weights):
            g = self.grad(i, w)
            if g is not None:
                total += 0.5 * float(np.sum((w - self.anchor_values[i]) * g))
        return total

    def state(self) -> dict:
        s = {"tasks_consolidated": self.tasks_consolidated}
        for i, a in enumerate(self.acc):
            s[f"fisher_{i}"] = self.fisher[i].copy()
            s[f"acc_sum_{i}"] = a.sum.copy()
            s[f"acc_count_{i}"] = a.count
            s[f"anchor_{i}"] = self.anchor_values[i].copy() if self.active else None
        return s

    def load(self, s: dict):
        """Copy a :meth:`state` in (in place; the shapes were checked by the controller)."""
        self.tasks_consolidated = int(s["tasks_consolidated"])
        for i, a in enumerate(self.acc):
            self.fisher[i][...] = s[f"fisher_{i}"]
            a.sum[...] = s[f"acc_sum_{i}"]
            a.count = int(s[f"acc_count_{i}"])
            anc = s[f"anchor_{i}"]
            self.anchor_values[i][...] = 0.0 if anc is None else anc
