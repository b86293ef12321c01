"""Context controllers for the studies (they do not learn):

* :class:`PDController` -- the initial admissible policy u0 = -[kp I, kd I] e of Section IV alone.
* :class:`ComputedTorqueController` -- u = M(q) (q_d'' - kp e_q - kd e_qd) + N(q, q_d) with the TRUE model
  (38)-(40): what perfect model knowledge buys.
* :class:`LQTrackingController` -- the discounted LQ optimum of the arm linearised at rest (q = 0), posed on
  the affine augmented state Z = [e; x_d; 1] with the reference generator's exact transition:
  the model-based answer to the paper's own cost (7) with a given (gamma, Q, R); gravity enters
  through the constant state, so the gain includes a feed-forward.

All expose ``act(x, x_d, x_d_next)``, ``task_switch()`` and the cost matrices ``Q``, ``R``.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from lhl_mujoco._deprecation import deprecated_attribute
from lhl_mujoco.core.checks import gain_vector, pd_gain
from lhl_mujoco.plants import dynamics as dyn

__all__ = ["PDController", "ComputedTorqueController", "LQTrackingController"]


class PDController:
    """The paper's initial admissible policy u0 = -K e, K = [diag(kp), diag(kd)] (Section IV).

    Parameters
    ----------
    n, m : int
        State and input sizes (n = 2 m for a fully actuated arm).
    kp, kd : float or sequence of float
        Position and velocity gains, N m / rad and N m s / rad: one for every joint (the
        paper's kp I, kd I) or one per joint.
    Q, R : array_like, optional
        Weights its cost is scored with (default I and 0.01 I).
    """

    name = "u0 (PD)"
    #: act depends on its arguments alone (the probes evaluate such a policy once, runs/probes.py)
    fixed_policy = True

    def __init__(self, n: int = 4, m: int = 2, kp: float = 100.0, kd: float = 20.0, Q=None, R=None):
        self.K = pd_gain(kp, kd, n, m)
        self.Q = np.eye(n) if Q is None else np.asarray(Q, float)
        self.R = 0.01 * np.eye(m) if R is None else np.asarray(R, float)

    def act(self, x, xd, xd_next=None):
        """The control for state ``x`` and reference ``xd``.

        Parameters
        ----------
        x, xd : array_like of shape (n,)
            The state and the reference [qpos, qvel].
        xd_next : array_like of shape (4,), optional
            The reference one sample on (unused: the PD law needs none).

        Returns
        -------
        numpy.ndarray of shape (m,)
            u = -K (x - xd), in actuator units (N m on the paper arm).
        """
        return -self.K @ (np.asarray(x) - np.asarray(xd))

    def task_switch(self):
        """Called by the rollout at each task switch: nothing changes (the policy is fixed)."""
        pass


class ComputedTorqueController:
    """Computed torque with the true model of (38)-(40): u = M(q) (q''_d - kp e - kd e') + N(q, q').

    A context row that knows what the learner must not: f, M and the reference's acceleration
    (a finite difference of x_d over one sample).

    Parameters
    ----------
    kp, kd : float
        Gains of the error dynamics.
    dt : float
        Sampling period, s.
    Q, R : array_like, optional
        Weights its cost is scored with (default I and 0.01 I).
    """

    name = "computed torque (true model)"
    #: act depends on its arguments alone (the probes evaluate such a policy once, runs/probes.py)
    fixed_policy = True

    def __init__(self, kp: float = 100.0, kd: float = 20.0, dt: float = dyn.DT, Q=None, R=None):
        self.kp, self.kd, self.dt = gain_vector(kp, 2, "kp"), gain_vector(kd, 2, "kd"), dt
        self.Q = np.eye(4) if Q is None else np.asarray(Q, float)
        self.R = 0.01 * np.eye(2) if R is None else np.asarray(R, float)

    def act(self, x, xd, xd_next=None):
        """The control for state ``x`` and reference ``xd``.

        Parameters
        ----------
        x, xd : array_like of shape (4,)
            The state and the reference [q1, q2, q1_dot, q2_dot] (rad, rad/s).
        xd_next : array_like of shape (4,), optional
            The reference one sample on (its velocity gives the reference's acceleration; None: zero).

        Returns
        -------
        numpy.ndarray of shape (2,)
            The torque, N m.
        """
        x, xd = np.asarray(x, float), np.asarray(xd, float)
        qdd_d = np.zeros(2) if xd_next is None else (np.asarray(xd_next)[2:] - xd[2:]) / self.dt
        e = x - xd
        a = qdd_d - self.kp * e[:2] - self.kd * e[2:]
        return dyn.mass_matrix(x[:2]) @ a + dyn.bias_forces(x)

    def task_switch(self):
        """Called by the rollout at each task switch: nothing changes (the law needs no task)."""
        pass


def augmented_linear_model(A, B, c, Phi, phi0):
    """Z(k+1) = Az Z(k) + Bz u(k) for Z = [e; x_d; 1], from x+ = A x + B u + c and
    x_d+ = Phi x_d + phi0 (eq (6) with the plant linearised)."""
    n = A.shape[0]
    m = B.shape[1]
    Az = np.zeros((2 * n + 1, 2 * n + 1))
    Az[:n, :n] = A
    Az[:n, n:2 * n] = A - Phi
    Az[:n, -1] = c - phi0
    Az[n:2 * n, n:2 * n] = Phi
    Az[n:2 * n, -1] = phi0
    Az[-1, -1] = 1.0
    Bz = np.zeros((2 * n + 1, m))
    Bz[:n] = B
    return Az, Bz


def discounted_lq(Az, Bz, Qz, R, gamma):
    """P, K of min sum gamma^k (Z'Qz Z + u'Ru): u = -K Z (scipy's discrete Riccati solver on
    sqrt(gamma)-scaled dynamics)."""
    s = np.sqrt(gamma)
    P = solve_discrete_are(s * Az, s * Bz, Qz, R)
    K = gamma * np.linalg.solve(R + gamma * Bz.T @ P @ Bz, Bz.T @ P @ Az)
    return P, K


def arm_linearization(dt: float = dyn.DT, integrator: str = "rk4"):
    """(A, B, c) of the arm at rest at q = 0 with x+ ~ A x + B u + c (c = -B u_grav)."""
    u_eq = dyn.gravity_torque(np.zeros(2))
    A, B = dyn.linearize(np.zeros(4), u_eq, dt, integrator)
    return A, B, -B @ u_eq


class LQTrackingController:
    """Model-based discounted LQ tracker on Z = [e; x_d; 1] (context row, not a learner).

    The arm is linearised at rest (q = 0); each task's reference generator enters through its exact
    transition, so each task has its own gain, solved once here by the discrete Riccati equation.

    Parameters
    ----------
    schedule : ReferenceSchedule
        The tasks to track (one gain per task; :meth:`task_switch` moves to the next).
    gamma : float
        Discount factor of the cost (7), in (0, 1] (default 0.99).
    Q, R : array_like, optional
        Weights of the cost (7): Q on the 4 tracking errors (default I), R on the 2 torques
        (default 1e-4 I).
    dt : float
        Sample time, s (default 0.01).
    """

    name = "LQ tracker (model-based)"

    def __init__(self, schedule, gamma: float = 0.99, Q=None, R=None, dt: float = dyn.DT):
        self.Q = np.eye(4) if Q is None else np.asarray(Q, float)
        self.R = 1e-4 * np.eye(2) if R is None else np.asarray(R, float)
        self.gamma = gamma
        A, B, c = arm_linearization(dt)
        Qz = np.zeros((9, 9))
        Qz[:4, :4] = self.Q
        self.gains = []
        for task in schedule.tasks:
            Phi, phi0 = task.reference.transition(dt)
            Az, Bz = augmented_linear_model(A, B, c, Phi, phi0)
            self.gains.append(discounted_lq(Az, Bz, Qz, self.R, gamma)[1])
        self.task = 0

    @property
    def K(self):
        """The current task's gain on Z = [e; x_d; 1], shape (2, 9)."""
        return self.gains[self.task]

    def feedforward(self):
        """The constant part -K[:, -1] of the gain: the learned-gravity analogue."""
        return -self.K[:, -1]

    def act(self, x, xd, xd_next=None):
        """The control for state ``x`` and reference ``xd``.

        Parameters
        ----------
        x, xd : array_like of shape (4,)
            The state and the reference [q1, q2, q1_dot, q2_dot] (rad, rad/s).
        xd_next : array_like of shape (4,), optional
            The reference one sample on (unused: the gain holds the reference's transition).

        Returns
        -------
        numpy.ndarray of shape (2,)
            The torque, N m.
        """
        Z = np.concatenate([np.asarray(x) - np.asarray(xd), np.asarray(xd), [1.0]])
        return -self.K @ Z

    def task_switch(self):
        """Called by the rollout at each task switch: the next task's gain is used."""
        self.task = min(self.task + 1, len(self.gains) - 1)


#: Names of earlier releases, kept as deprecated aliases (they warn once, and are the same objects).
_RENAMED = {"ComputedTorque": "ComputedTorqueController", "LQTracker": "LQTrackingController"}


def __getattr__(name: str):
    return deprecated_attribute(__name__, name, _RENAMED)
