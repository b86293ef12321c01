"""Is the critic right, and is the actor?  A diagnostic that runs beside a rollout (issue 17).

At each task's operating point q_p (a suite's point, or the mean reference pose where the actor's
learning window ends) the frozen, noise-free policy of the moment is compared with the truth:

* **the true value** of that policy: the plant linearised at q_p held at rest (MuJoCo's
  ``mjd_transitionFD``, :func:`lhl_mujoco.plants.linear.sample_linearization`), the reference's
  local linear dynamics fitted over the window, the policy linearised at X_a = [0; x_p], and the
  discrete Lyapunov equation P = S + gamma Phi' P Phi of that closed loop in z = [e; x_d - x_p; 1]
  (:func:`policy_value`); optionally Monte-Carlo returns of the frozen policy on the plant itself
  (:func:`mc_return`), which check the linearisation;
* **the greedy control** u* the critic implies at the visited transition (computed as the actor
  computes its target) against the one the true value implies there, and their **gains**
  du*/de (m x n; the m x n_q position block is the ``greedy_gain`` of metrics.json): with the
  measured next state X_a(k+1), u* depends on e(k) through the plant's drift, so
  du*/de = d u*(X_a(k+1) + [A de; 0]) / de, A the sampled plant's state Jacobian;
* **the learned feed-forward** u_hat at e = 0, q_d = q_p, q_d' = 0 against the torque that holds
  the plant there;
* **the clipped fraction** of the actor's steps (the recorded u~ at the clip) and the signed mean u~;
  beside it **the net clipped fraction** (:func:`clipped_net`): per motor, the steps clipped upward less
  those clipped downward, over all steps, its largest magnitude.  A ramp (a target that runs away from
  u_hat), or an actor held off its target, clips one way, so the net equals the clipped fraction; an
  actor at a noisy fixed point, or one tracking a target that sweeps past the clip both ways within the
  quarter, clips both ways and nets near zero.  Over a quarter shorter than the reference's period a
  tracking actor may see one side of the sweep only and clip one way too, so the net is also measured
  over the window's last three quarters (``clipped_net_fraction_window``: a longer span, after the
  start-up's first quarter);
* optionally **the actor's fixed point under the frozen critic**: a copy of the controller whose
  critic no longer learns (no probing noise, ``critic.learn_only_with_noise``) and whose actor keeps
  learning past its window, on a plant of its own: does u_hat at q_p settle or ramp?

Samples are sparse (every ``every`` steps, and every ``every_quarter`` steps in the last quarter of
each task's learning window), so a normal run pays ~1 ms per sample (about 130 samples per
10 000-step run).  The result goes into ``record.meta["diagnostics"]``; its ``operating_points``
are the per-task summary of metrics.json.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.linalg

from lhl_mujoco.core import laws
from lhl_mujoco.core.continual import unwrap
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.errors import DIVERGED, ConfigError
from lhl_mujoco.plants.linear import holding_control, sample_linearization
from lhl_mujoco.runs.schedule import ReferenceSchedule

__all__ = ["DEFAULT_EVERY", "OPERATING_POINT_KEYS", "Diagnoser", "LinearModel", "PolicyValue", "clipped_net", "critic_greedy", "critic_gain",
           "linear_model", "mc_return", "measure_quarter", "window_climb", "policy_linearization", "policy_value",
           "reference_dynamics"]

#: The keys of each task's entry in a run's ``operating_points`` (metrics.json); the other measures are in ``details``.
OPERATING_POINT_KEYS = ("task", "q", "feedforward", "holding_torque", "greedy_gain_critic", "greedy_gain_true", "clipped_fraction",
                        "climb", "clipped_net_fraction", "clipped_net_fraction_window")
#: Steps between samples outside the measurement quarters.
DEFAULT_EVERY = 100
#: Steps between samples inside each task's measurement quarter.
DEFAULT_EVERY_QUARTER = 25


# ----------------------------------------------------------------------------------------- models
@dataclass(frozen=True)
class LinearModel:
    """One sample of the plant at pose ``q`` held at rest: dx+ = A dx + B (u - u_hold).

    Parameters
    ----------
    q : numpy.ndarray of shape (nq,)
        The pose, rad.
    A : numpy.ndarray of shape (n, n)
        d x(k+1) / d x(k) at [q; 0].
    B : numpy.ndarray of shape (n, m)
        d x(k+1) / d u(k) there.
    u_hold : numpy.ndarray of shape (m,)
        The control that holds the plant at rest at ``q`` (the holding torque), N m.
    """

    q: np.ndarray
    A: np.ndarray
    B: np.ndarray
    u_hold: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """The equilibrium state [q; 0]."""
        return np.concatenate([self.q, np.zeros_like(self.q)])


def linear_model(plant, q, eps: float = 1e-6) -> LinearModel:
    """The plant's one-sample linearisation at pose ``q`` held at rest, and the holding torque.

    Parameters
    ----------
    plant : Plant
        A MuJoCo plant (``mjd_transitionFD`` through :func:`~lhl_mujoco.plants.linear.sample_linearization`)
        or any plant with ``reset(x)`` / ``step(u)`` (centred differences of one sample; the holding
        torque solves x+(u) = x for a control-affine plant).
    q : array_like, shape (nq,)
        The pose, rad.
    eps : float
        Finite-difference step.

    Returns
    -------
    LinearModel
    """
    q = np.asarray(q, float)
    model = getattr(plant, "model", None)
    if isinstance(model, mujoco.MjModel):
        A, B = sample_linearization(model, q, plant.dt, eps)
        return LinearModel(q, A, B, holding_control(model, q))
    n, m = plant.n, plant.m
    x = np.concatenate([q, np.zeros(n - q.size)])

    def f(x0, u):
        plant.reset(x0)
        return np.asarray(plant.step(np.asarray(u, float)), float)

    u0 = np.zeros(m)
    B = np.column_stack([(f(x, u0 + h) - f(x, u0 - h)) / (2 * eps) for h in eps * np.eye(m)])
    u_hold = np.linalg.lstsq(B, x - f(x, u0), rcond=None)[0]
    A = np.column_stack([(f(x + h, u_hold) - f(x - h, u_hold)) / (2 * eps) for h in eps * np.eye(n)])
    return LinearModel(q, A, B, u_hold)


def reference_dynamics(xd, x_p, ridge: float = 1e-6) -> np.ndarray:
    """F with x_d(k+1) - x_p ~ F (x_d(k) - x_p): least squares over the rows of ``xd``, ridged toward I,
    and scaled to a spectral radius <= 1 (a window inside a blend between points fits a growing
    reference, which no stationary value can describe).

    Parameters
    ----------
    xd : array_like, shape (W, n)
        Consecutive reference states.
    x_p : array_like, shape (n,)
        The operating point [q_p; 0].
    ridge : float
        Weight of |F - I|^2 relative to the mean squared deviation (a reference at rest gives F = I).

    Returns
    -------
    numpy.ndarray, shape (n, n)
    """
    d = np.asarray(xd, float) - np.asarray(x_p, float)
    D0, D1 = d[:-1], d[1:]
    n = d.shape[1]
    lam = ridge * max(float(np.mean(D0 * D0)) * len(D0), 1e-12)
    F = np.linalg.solve(D0.T @ D0 + lam * np.eye(n), D0.T @ D1 + lam * np.eye(n)).T
    r = float(np.max(np.abs(np.linalg.eigvals(F))))
    return F / r if r > 1.0 else F


def policy_linearization(policy, x_p, h: float = 1e-5, batch: bool = False):
    """The noise-free policy u(x, x_d) linearised at x = x_d = x_p: u ~ u_c + J_e e + J_d (x_d - x_p).

    Parameters
    ----------
    policy : callable
        ``policy(x, x_d) -> u`` (for an LHLController: ``lambda x, xd: ctrl.policy(x, xd)[0]``).
    x_p : array_like, shape (n,)
        The operating point.
    h : float
        Central-difference step.
    batch : bool
        ``policy`` takes rows of states and references at once and returns rows of controls.

    Returns
    -------
    tuple
        ``(u_c, J_e, J_d)``, shapes (m,), (m, n), (m, n).
    """
    x_p = np.asarray(x_p, float)
    n = x_p.size
    I = h * np.eye(n)
    # rows: x_p; e = +-h e_i at x_d = x_p; x_d = x_p +- h e_i at e = 0 (x = x_d + e moves with x_d)
    xs = np.vstack([x_p, x_p + I, x_p - I, x_p + I, x_p - I])
    rest = np.tile(x_p, (n, 1))
    xds = np.vstack([x_p, rest, rest, x_p + I, x_p - I])
    if batch:
        U = np.asarray(policy(xs, xds), float)
    else:
        U = np.array([np.asarray(policy(a, b), float) for a, b in zip(xs, xds)])
    J_e = ((U[1:n + 1] - U[n + 1:2 * n + 1]) / (2 * h)).T
    J_d = ((U[2 * n + 1:3 * n + 1] - U[3 * n + 1:]) / (2 * h)).T
    return U[0], J_e, J_d


@dataclass(frozen=True)
class PolicyValue:
    """The true value of a linear(ised) policy at an operating point: V(X_a) = z' P z, z = [e; x_d - x_p; 1].

    Parameters
    ----------
    model : LinearModel
        The plant linearised at the operating point x_p.
    F : numpy.ndarray of shape (n, n)
        The reference's linear transition, d+ = F d for d = x_d - x_p.
    P : numpy.ndarray of shape (2 n + 1, 2 n + 1)
        The value's quadratic form in z.
    Q, R : numpy.ndarray
        The cost weights of eq (7), (n, n) and (m, m).
    gamma : float
        The discount factor.
    """

    model: LinearModel
    F: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    gamma: float

    def z(self, X) -> np.ndarray:
        """z = [e; x_d - x_p; 1] of an augmented state.

        Parameters
        ----------
        X : array_like of shape (2 n,)
            X_a = [e; x_d].

        Returns
        -------
        numpy.ndarray of shape (2 n + 1,)
        """
        X = np.asarray(X, float)
        n = self.model.A.shape[0]
        return np.concatenate([X[:n], X[n:] - self.model.x, [1.0]])

    def value(self, X) -> float:
        """V(X_a).

        Parameters
        ----------
        X : array_like of shape (2 n,)
            The augmented state X_a = [e; x_d].

        Returns
        -------
        float
        """
        z = self.z(X)
        return float(z @ self.P @ z)

    def gain(self) -> np.ndarray:
        """du*/de of the true greedy control, (m, n): -(R + gamma B' P_ee B)^-1 gamma B' P_ee A."""
        A, B, n = self.model.A, self.model.B, self.model.A.shape[0]
        Pee = self.P[:n, :n]
        return -np.linalg.solve(self.R + self.gamma * B.T @ Pee @ B, self.gamma * B.T @ Pee @ A)

    def greedy(self, X1, u_applied) -> np.ndarray:
        """argmin_u L(e, u) + gamma V(z(k+1)(u)), z(k+1)(u) = z(X_a(k+1)) + [B; 0; 0] (u - u_applied).

        Parameters
        ----------
        X1 : array_like of shape (2 n,)
            The augmented state X_a(k+1) reached with ``u_applied``.
        u_applied : array_like of shape (m,)
            The control applied at step k.

        Returns
        -------
        numpy.ndarray of shape (m,)
            The true greedy control at step k.
        """
        B, n = self.model.B, self.model.A.shape[0]
        Pee = self.P[:n, :n]
        z1 = self.z(X1)
        z1[:n] -= B @ np.asarray(u_applied, float)
        return -np.linalg.solve(self.R + self.gamma * B.T @ Pee @ B, self.gamma * B.T @ (self.P[:n] @ z1))


def policy_value(model: LinearModel, F, u_c, J_e, J_d, Q, R, gamma: float) -> PolicyValue | None:
    """The discounted value of u = u_c + J_e e + J_d (x_d - x_p) on the linearised plant and reference.

    e+ = (A + B J_e) e + (A - F + B J_d) d + B (u_c - u_hold), d+ = F d (d = x_d - x_p); stage cost
    e' Q e + u' R u (eq (7)); P = S + gamma Phi' P Phi (scipy's discrete Lyapunov solver).

    Parameters
    ----------
    model : LinearModel
        The plant at the operating point.
    F : array_like, shape (n, n)
        The reference's local dynamics (:func:`reference_dynamics`).
    u_c, J_e, J_d : array_like
        The policy's linearisation (:func:`policy_linearization`).
    Q, R : array_like
        Stage-cost weights, (n, n) and (m, m).
    gamma : float
        Discount, in (0, 1].

    Returns
    -------
    PolicyValue or None
        None when the discounted closed loop is not stable (sqrt(gamma) |lambda| >= 1): the value is infinite.
    """
    A, B = model.A, model.B
    n, m = B.shape
    F, J_e, J_d, u_c = (np.asarray(v, float) for v in (F, J_e, J_d, u_c))
    N = 2 * n + 1
    Phi = np.zeros((N, N))
    Phi[:n, :n] = A + B @ J_e
    Phi[:n, n:2 * n] = A - F + B @ J_d
    Phi[:n, -1] = B @ (u_c - model.u_hold)
    Phi[n:2 * n, n:2 * n] = F
    Phi[-1, -1] = 1.0
    C = np.hstack([J_e, J_d, u_c[:, None]])  # u = C z
    S = C.T @ np.asarray(R, float) @ C
    S[:n, :n] += np.asarray(Q, float)
    a = math.sqrt(gamma) * Phi
    if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0 - 1e-12:
        return None
    P = scipy.linalg.solve_discrete_lyapunov(a.T, S)
    return PolicyValue(model, F, 0.5 * (P + P.T), np.asarray(Q, float), np.asarray(R, float), float(gamma))


# ------------------------------------------------------------------------------------ the critic
def critic_greedy(ctrl: LHLController, x, u, X1, G=None) -> np.ndarray:
    """The greedy control the actor of ``ctrl`` is trained toward at a transition, eq (10) or D15.

    Parameters
    ----------
    ctrl : LHLController
        The controller (its critic as it is now).
    x : array_like, shape (n,)
        The state x(k) (g(x) is taken there).
    u : array_like, shape (m,)
        The control applied at step k.
    X1 : array_like, shape (2n,)
        X_a(k+1) = [x(k+1) - x_d(k+1); x_d(k+1)].
    G : array_like, shape (2n, m), optional
        ``ctrl.G(x)``, when the caller has it.

    Returns
    -------
    numpy.ndarray, shape (m,)
    """
    c = ctrl.config
    G = ctrl.G(np.asarray(x, float)) if G is None else G
    if c.actor.greedy == "implicit":
        P = ctrl.cfeat.local_matrix(ctrl.w_c, X1)
        return laws.greedy_control_implicit_quadratic(P, X1, G, np.asarray(u, float), ctrl.R, c.gamma)[0]
    return laws.greedy_control(G, ctrl.value_gradient(X1), ctrl.R_inv, c.gamma)


def critic_gain(ctrl: LHLController, x, u, X1, A, h: float = 1e-4, G=None) -> np.ndarray:
    """du*/de (m, n) of :func:`critic_greedy`: e(k) moves X_a(k+1) by [A de; 0].

    With the implicit greedy (D15) on a quadratic critic u* is affine in X_a(k+1), and the gain is
    -(R + gamma G' P G)^-1 gamma G' P_x,e A (eq (10)'s -gamma R^-1 G' P_x,e A where R + gamma G' P G is
    not positive definite, as the law falls back); otherwise central differences of u*.

    Parameters
    ----------
    ctrl : LHLController
        The controller.
    x, u, X1 : array_like
        The transition, as in :func:`critic_greedy`.
    A : array_like, shape (n, n)
        The plant's state Jacobian over one sample.
    h : float
        Central-difference step.
    G : array_like, shape (2n, m), optional
        ``ctrl.G(x)``, when the caller has it.

    Returns
    -------
    numpy.ndarray, shape (m, n)
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    X1 = np.asarray(X1, float)
    G = ctrl.G(np.asarray(x, float)) if G is None else G
    c = ctrl.config
    if c.actor.greedy == "implicit":
        d = X1.size
        P = ctrl.cfeat.local_matrix(ctrl.w_c, X1)[:d, :d]
        rhs = c.gamma * G.T @ P[:, :n] @ A
        try:
            return -scipy.linalg.cho_solve(scipy.linalg.cho_factor(ctrl.R + c.gamma * G.T @ P @ G, lower=True), rhs)
        except np.linalg.LinAlgError:
            return -ctrl.R_inv @ rhs
    cols = []
    for i in range(n):
        dx = np.zeros(2 * n)
        dx[:n] = h * A[:, i]
        cols.append((critic_greedy(ctrl, x, u, X1 + dx, G) - critic_greedy(ctrl, x, u, X1 - dx, G)) / (2 * h))
    return np.column_stack(cols)


def _policy_batch(ctrl: LHLController, x, xd) -> np.ndarray:
    """``ctrl.policy(x, x_d)[0]`` for rows of x and x_d at once: row by row through the compiled act
    kernel on a compiled controller (~5 us a row), else through the actor's features on the batch."""
    x, xd = np.ascontiguousarray(np.atleast_2d(x), float), np.ascontiguousarray(np.atleast_2d(xd), float)
    if ctrl.compiled_policy() is not None:
        return np.array([ctrl.policy(a, b)[0] for a, b in zip(x, xd)])
    return _policy_rows(ctrl, x, xd)


def _policy_rows(ctrl: LHLController, x, xd) -> np.ndarray:
    """:func:`_policy_batch` through the actor's (numpy) features on the whole batch."""
    e = x - xd
    uh = ctrl.afeat(np.concatenate([e, xd], axis=1)) @ ctrl.W_a
    c = ctrl.config
    if c.policy == "residual":
        return -e @ ctrl.K0.T + uh
    if ctrl.k < c.u0_steps:
        return -e @ ctrl.K0.T
    return uh


# ---------------------------------------------------------------------------------- Monte Carlo
def mc_return(plant, policy, reference, t0: float, x0, horizon: int, Q, R, gamma: float, dt: float) -> float:
    """The discounted return of a frozen policy from state ``x0`` at reference time ``t0``, on ``plant``.

    Parameters
    ----------
    plant : Plant
        A plant of its own (reset to ``x0``).
    policy : callable
        ``policy(x, x_d) -> u``, noise-free.
    reference : callable
        ``reference(t) -> x_d`` (a task's reference; its clock).
    t0 : float
        Reference time of the first step, s.
    x0 : array_like, shape (n,)
        The initial state.
    horizon : int
        Steps summed (the discounted tail gamma^horizon is left out).
    Q, R : array_like
        Stage-cost weights.
    gamma : float
        Discount.
    dt : float
        Sampling period, s.

    Returns
    -------
    float
        sum_k gamma^k (e' Q e + u' R u); NaN when the state diverged.
    """
    x = plant.reset(np.asarray(x0, float))
    ts = t0 + dt * np.arange(horizon + 1)
    xd = np.asarray(reference(ts), float)
    limit = getattr(plant, "limit_policy", None)
    act = limit(lambda x_, xd_, xdn_=None: policy(x_, xd_)) if limit is not None else (lambda x_, xd_, xdn_=None: policy(x_, xd_))
    total, disc = 0.0, 1.0
    try:
        for k in range(horizon):
            u = np.asarray(act(x, xd[k], xd[k + 1]), float)
            e = x - xd[k]
            total += disc * float(e @ Q @ e + u @ R @ u)
            disc *= gamma
            x = plant.step(u)
            if not np.all(np.isfinite(x)):
                return math.nan
    except DIVERGED:
        return math.nan
    return total


# ------------------------------------------------------------------------------------- per task
def measure_quarter(window, task_steps: int) -> tuple[int, int]:
    """The task-local [start, stop) of a task's measurement quarter: the last quarter of the actor's
    learning window cut to the task (the last quarter of the task when the window is () or outside it).

    Parameters
    ----------
    window : tuple
        ``ActorConfig.learn_window``: () or (start, stop).
    task_steps : int
        The task's length.

    Returns
    -------
    tuple of int
    """
    start, stop = (0, task_steps) if not window else (int(window[0]), min(int(window[1]), task_steps))
    if start >= stop:
        start, stop = 0, task_steps
    return stop - max(1, (stop - start) // 4), stop


def window_climb(probes, task_bounds, learn_window) -> list:
    """The climb of each task's frozen error inside its own learning window (issue 17's aim: the error
    does not climb back): from the continual probes (:class:`lhl_mujoco.runs.record.Probes`), the
    error of the task's probe column at the checkpoints in [start + w0, start + w1) of the task, and at
    the window's end: the first checkpoint at or after start + w1 inside the task, the controller as the
    window leaves it (D17: the actor takes no step outside its window, so every checkpoint from the
    window's stop to the task's end probes the same policy; the task's end is always a checkpoint).
    The window's stop is where the iterate average (``actor.average_last``) and the window solve replace
    W_a; a checkpoint before it probes a raw iterate (on a swept reference it follows the target along the
    sweep), which cannot stand for the window's end.

    Parameters
    ----------
    probes : Probes or None
        The record's probes (``RunSpec(probe_every=...)``); None gives None per task.
    task_bounds : sequence of (int, int)
        Each task's global [start, stop).
    learn_window : tuple
        ``actor.learn_window`` (task-local [w0, w1)); () = the whole task.

    Returns
    -------
    list of dict or None
        Per task: ``{"climb": end - lowest (>= 0), "lowest", "end", "lowest_at" (task-local step),
        "end_at" (task-local step of the end's checkpoint), "relative": climb / lowest, "checkpoints"}``
        (the lowest is over the checkpoints inside the window and the end); None where no checkpoint
        falls in the window, none ends it, or the probe diverged there.
    """
    out = []
    for i, (a, b) in enumerate(task_bounds):
        if probes is None or i >= probes.same_as.size:
            out.append(None)
            continue
        w0, w1 = (learn_window if len(learn_window) == 2 else (0, b - a))
        stop = min(a + w1, b)
        steps = np.asarray(probes.steps)
        after = np.flatnonzero((steps >= stop) & (steps <= b))
        inside = np.flatnonzero((steps >= a + w0) & (steps < stop))
        if after.size == 0:
            out.append(None)
            continue
        idx = np.concatenate([inside, after[np.argmin(steps[after])][None]])
        e = probes.rms[idx, int(probes.same_as[i])]
        if e.size < 2 or not np.all(np.isfinite(e)):
            out.append(None)
            continue
        j = int(np.argmin(e))
        lo, end = float(e[j]), float(e[-1])
        out.append({"climb": end - lo, "lowest": lo, "end": end, "lowest_at": int(steps[idx[j]] - a),
                    "end_at": int(steps[idx[-1]] - a), "relative": (end - lo) / lo if lo > 0 else math.nan,
                    "checkpoints": int(e.size)})
    return out


def _clipped(ut: np.ndarray, clip: float, mode: str) -> np.ndarray:
    """Which recorded u~ rows sit at the clip (D16)."""
    if not np.isfinite(clip):
        return np.zeros(len(ut), bool)
    tol = clip * (1.0 - 1e-9)
    if mode == "norm":
        return np.sqrt(np.sum(ut * ut, axis=1)) >= tol
    return np.any(np.abs(ut) >= tol, axis=1)


def clipped_net(ut: np.ndarray, clip: float, mode: str) -> float | None:
    """The net clipped fraction of recorded u~ rows: per motor, the mean over the rows of the clip's
    sign (+1 clipped upward, -1 downward, 0 not clipped; with the 'norm' clip, a clipped row counts
    its unit direction's component), and the largest magnitude over the motors.  At most the clipped
    fraction; equal to it when every clip on that motor has one sign (a ramp).

    Parameters
    ----------
    ut : numpy.ndarray of shape (k, m)
        u~ rows (finite).
    clip : float
        The actor's error clip (D16); inf: none.
    mode : {'elementwise', 'norm'}
        The clip's mode.

    Returns
    -------
    float or None
        None for no rows.
    """
    if not len(ut):
        return None
    if not np.isfinite(clip):
        return 0.0
    tol = clip * (1.0 - 1e-9)
    if mode == "norm":
        nrm = np.sqrt(np.sum(ut * ut, axis=1, keepdims=True))
        s = np.where(nrm >= tol, ut / np.maximum(nrm, 1e-300), 0.0)
    else:
        s = np.where(np.abs(ut) >= tol, np.sign(ut), 0.0)
    return float(np.max(np.abs(s.mean(axis=0))))


def _copy_controller(ctrl: LHLController, **changes) -> LHLController:
    """A numpy copy of ``ctrl`` with config ``changes``, carrying its whole state."""
    cfg = ctrl.config.replace(**changes)
    c = LHLController(cfg, n=ctrl.n, m=ctrl.m, input_matrix=ctrl.input_matrix, seed=ctrl.seed, backend="numpy")
    s = ctrl.state_dict()
    s["config_fingerprint"] = c.state_dict()["config_fingerprint"]
    c.load_state_dict(s)
    return c


class Diagnoser:
    """The diagnostic of one rollout: ``rollout(..., diagnose=Diagnoser(...))`` calls :meth:`observe`
    after learning at each step of :meth:`steps`; :meth:`result` gives ``record.meta["diagnostics"]``.

    Parameters
    ----------
    schedule : ReferenceSchedule
        The run's tasks.
    plant : Plant
        A plant of the run's kind, of its own (made before the rollout): linearisations, Monte Carlo and
        the fixed-point test run on it.
    config : ControllerConfig
        The learning controller's configuration (its actor window, clip, Q, R, gamma).
    points : array_like, shape (T, nq), optional
        Each task's operating point (a suite's points); default the mean q_d over the task's measurement quarter.
    every : int
        Steps between samples over the whole run (the figure over training).
    every_quarter : int
        Steps between samples inside each task's measurement quarter (the metrics).
    mc_states : int
        Visited states per task at which the Monte-Carlo return checks the value (0: off).
    mc_horizon : int
        Steps of each Monte-Carlo return.
    fixed_point_steps : int
        Steps of the frozen-critic actor extension at the end of each task's window (0: off).
    copy_controller : callable, optional
        ``copy_controller(ctrl, **config_changes)`` -> a numpy copy carrying ctrl's state with the changes
        (the fixed-point test's frozen critic); default: an LHLController rebuilt from ``state_dict``
        (pass one for a subclass of LHLController that has state of its own).
    """

    def __init__(self, schedule: ReferenceSchedule, plant, config, points=None, every: int = DEFAULT_EVERY,
                 every_quarter: int = DEFAULT_EVERY_QUARTER, mc_states: int = 0, mc_horizon: int = 600,
                 fixed_point_steps: int = 0, copy_controller=None):
        for name, v in (("every", every), ("every_quarter", every_quarter)):
            if int(v) != v or v < 1:
                raise ConfigError(f"diagnostic {name} must be a positive integer, got {v!r}")
        self.schedule, self.plant, self.config = schedule, plant, config
        self.every, self.every_quarter = int(every), int(every_quarter)
        self.mc_states, self.mc_horizon, self.fixed_point_steps = int(mc_states), int(mc_horizon), int(fixed_point_steps)
        self.copy_controller = _copy_controller if copy_controller is None else copy_controller
        self.Q, self.R = np.diag(config.Q), np.diag(config.R)
        self.n = schedule.n_state
        nq = self.n // 2
        xd = schedule.xd_array()
        self.quarters, self.points, self.F = [], [], []
        for i, (b0, b1) in enumerate(schedule.bounds):
            s0, s1 = measure_quarter(config.actor.learn_window, b1 - b0)
            self.quarters.append((b0 + s0, b0 + s1))
            rows = xd[b0 + s0: b0 + s1 + 1]
            p = np.asarray(points[i], float) if points is not None else rows[:, :nq].mean(axis=0)
            self.points.append(p)
            self.F.append(reference_dynamics(rows, np.concatenate([p, np.zeros(nq)])))
        self.models: dict = {}
        self.samples: list[dict] = []
        self.fixed_points: dict = {}
        self.mc: dict = {}
        self.n_plant_steps = 0
        self.seconds = 0.0  # wall time spent in observe(): the diagnostic's cost

    def steps(self, total_steps: int) -> list[int]:
        """The global steps at which :meth:`observe` is due.

        Parameters
        ----------
        total_steps : int
            Steps of the run.

        Returns
        -------
        list of int
        """
        s = set(range(self.every - 1, int(total_steps), self.every))
        for a, b in self.quarters:
            s |= set(range(a, b, self.every_quarter)) | {b - 1}
        s |= {b1 - 1 for _, b1 in self.schedule.bounds}  # each task's last step: its feed-forward at the end
        return sorted(k for k in s if 0 <= k < total_steps)

    def _model(self, i: int) -> LinearModel:
        if i not in self.models:
            self.models[i] = linear_model(self.plant, self.points[i])
        return self.models[i]

    def _task_of(self, k: int) -> int:
        return next(i for i, (b0, b1) in enumerate(self.schedule.bounds) if b0 <= k < b1)

    def observe(self, k: int, ctrl, x, xd, u, x1, xd1) -> None:
        """Sample the transition of step ``k`` (after the controller learned from it).

        Parameters
        ----------
        k : int
            The step.
        ctrl : object
            The controller (a continual wrapper is unwrapped; a context controller is ignored).
        x, xd : numpy.ndarray of shape (n,)
            State and reference at step k.
        u : numpy.ndarray of shape (m,)
            The control applied.
        x1, xd1 : numpy.ndarray of shape (n,)
            State and reference at step k + 1.
        """
        ctrl = unwrap(ctrl)  # the LHL controller inside a continual wrapper (core/continual.py)
        if not isinstance(ctrl, LHLController):
            return
        t0 = time.perf_counter()
        try:
            self._observe(k, ctrl, x, xd, u, x1, xd1)
        finally:
            self.seconds += time.perf_counter() - t0

    def _observe(self, k, ctrl, x, xd, u, x1, xd1):
        i = self._task_of(k)
        mdl = self._model(i)
        x_p = mdl.x
        n = self.n
        u_c, J_e, J_d = policy_linearization(lambda xs, xds: _policy_batch(ctrl, xs, xds), x_p, batch=True)
        pv = policy_value(mdl, self.F[i], u_c, J_e, J_d, self.Q, self.R, ctrl.config.gamma)
        x, xd, u, x1, xd1 = (np.asarray(v, float) for v in (x, xd, u, x1, xd1))
        X, X1 = np.concatenate([x - xd, xd]), np.concatenate([x1 - xd1, xd1])
        u0 = ctrl.u0(X[:n]) if ctrl.config.policy == "residual" else np.zeros(ctrl.m)
        G = ctrl.G(x)
        us_c = critic_greedy(ctrl, x, u, X1, G)
        K_c = critic_gain(ctrl, x, u, X1, mdl.A, G=G)
        nan_m, nan_mn = np.full(ctrl.m, np.nan), np.full((ctrl.m, n), np.nan)
        row = {"k": int(k), "task": i, "in_quarter": bool(self.quarters[i][0] <= k < self.quarters[i][1]),
               "feedforward": ctrl.policy(x_p, x_p)[1], "gain_critic": K_c,
               "gain_true": pv.gain() if pv else nan_mn, "greedy_critic": us_c - u0,
               "greedy_true": (pv.greedy(X1, u) - u0) if pv else nan_m,
               "value_critic": ctrl.value(X), "value_true": pv.value(X) if pv else math.nan}
        self.samples.append(row)
        if row["in_quarter"] and self.mc_states and self.mc.get(i, {}).get("n", 0) < self.mc_states:
            self._monte_carlo(i, k, ctrl, x, xd, row)
        if k == self.quarters[i][1] - 1 and self.fixed_point_steps:
            self._fixed_point(i, k, ctrl, x1)

    def _monte_carlo(self, i, k, ctrl, x, xd, row):
        task, (b0, _) = self.schedule.tasks[i], self.schedule.bounds[i]
        t0 = ((k - b0) if task.restart_clock else k) * self.schedule.dt
        policy = _frozen_policy(ctrl)
        v = mc_return(self.plant, policy, task.reference, t0, x, self.mc_horizon, self.Q, self.R, ctrl.config.gamma,
                      self.schedule.dt)
        self.n_plant_steps += self.mc_horizon
        d = self.mc.setdefault(i, {"n": 0, "value_mc": [], "value_true": [], "value_critic": []})
        d["n"] += 1
        d["value_mc"].append(v)
        d["value_true"].append(row["value_true"])
        d["value_critic"].append(row["value_critic"])

    def _fixed_point(self, i, k, ctrl, x1):
        """The actor's fixed point under the frozen critic, from the state at the end of the window."""
        ac = ctrl.config.actor
        if ac.pi_block or ac.alpha_u == 0:
            return
        c = self.copy_controller(ctrl, **{"noise_std": 0.0, "critic.learn_only_with_noise": True, "actor.learn_window": (),
                                      "actor.average_from": -1, "actor.average_last": 0.0})
        task, (b0, _) = self.schedule.tasks[i], self.schedule.bounds[i]
        t0 = ((k + 1 - b0) if task.restart_clock else k + 1) * self.schedule.dt
        N = self.fixed_point_steps
        xd = np.asarray(task.reference(t0 + self.schedule.dt * np.arange(N + 1)), float)
        x_p = self._model(i).x
        x = self.plant.reset(np.asarray(x1, float))
        every = max(1, N // 20)
        steps, ff, ut = [0], [c.policy(x_p, x_p)[1]], []
        try:
            for j in range(N):
                u = c.act(x, xd[j])
                xn = self.plant.step(u)
                d = c.learn(x, xd[j], u, xn, xd[j + 1])
                ut.append(d["u_tilde"])
                x = xn
                if (j + 1) % every == 0:
                    steps.append(j + 1)
                    ff.append(c.policy(x_p, x_p)[1])
        except DIVERGED:
            pass
        self.n_plant_steps += len(ut)
        ut = np.array(ut).reshape(-1, ctrl.m)
        last = ut[-max(1, len(ut) // 4):]
        net = clipped_net(last, ac.error_clip, ac.error_clip_mode)
        self.fixed_points[i] = {"steps": steps, "feedforward": np.array(ff),
                                "clipped_fraction_last_quarter": float(np.mean(_clipped(last, ac.error_clip, ac.error_clip_mode))) if len(last) else math.nan,
                                "clipped_net_fraction_last_quarter": math.nan if net is None else net}

    def result(self, record=None) -> dict:
        """The samples (arrays over the sampled steps) and the per-task ``operating_points``.

        Parameters
        ----------
        record : Record, optional
            The rollout's record: its u~ trace gives the clipped fraction and mean u~ of each quarter.

        Returns
        -------
        dict
        """
        S = self.samples
        samples = {key: np.array([r[key] for r in S]) for key in (S[0] if S else ())}
        ac = self.config.actor
        nq = self.n // 2
        ops, details = [], []
        climbs = window_climb(getattr(record, "probes", None), self.schedule.bounds, ac.learn_window)
        for i, (a, b) in enumerate(self.quarters):
            rows = [r for r in S if r["task"] == i and r["in_quarter"]]
            mdl = self._model(i)
            op = {"task": i, "q": self.points[i], "quarter": [a, b], "n_samples": len(rows),
                  "holding_torque": mdl.u_hold}
            if rows:
                end = max(rows, key=lambda r: r["k"])
                Kc = np.mean([r["gain_critic"] for r in rows], axis=0)
                Kt = np.nanmean([r["gain_true"] for r in rows], axis=0) if any(np.all(np.isfinite(r["gain_true"])) for r in rows) else np.full_like(Kc, np.nan)
                last = max((r for r in S if r["task"] == i), key=lambda r: r["k"])  # the task's end
                op.update({"feedforward": last["feedforward"], "feedforward_window_end": end["feedforward"], "greedy_gain_critic": Kc[:, :nq], "greedy_gain_true": Kt[:, :nq],
                           "greedy_gain_critic_full": Kc, "greedy_gain_true_full": Kt,
                           "greedy_critic": np.mean([r["greedy_critic"] for r in rows], axis=0),
                           "greedy_true": np.nanmean([r["greedy_true"] for r in rows], axis=0),
                           "value_critic": float(np.mean([r["value_critic"] for r in rows])),
                           "value_true": float(np.nanmean([r["value_true"] for r in rows]))})
                ff_rows = np.array([r["feedforward"] for r in rows])
                op["feedforward_change_in_quarter"] = ff_rows[-1] - ff_rows[0]
            if record is not None and record.u_tilde is not None:
                ut = record.u_tilde[a:b]
                ut = ut[np.all(np.isfinite(ut), axis=1)]
                op["clipped_fraction"] = float(np.mean(_clipped(ut, ac.error_clip, ac.error_clip_mode))) if len(ut) else None
                op["clipped_net_fraction"] = clipped_net(ut, ac.error_clip, ac.error_clip_mode)
                # the same over the window's last three quarters (after its first quarter, the start-up's share):
                # a span of more than one period of these suites' reference, over which tracking nets out
                a3 = max(b - 3 * (b - a), self.schedule.bounds[i][0])
                uw = record.u_tilde[a3:b]
                uw = uw[np.all(np.isfinite(uw), axis=1)]
                op["clipped_net_fraction_window"] = clipped_net(uw, ac.error_clip, ac.error_clip_mode)
                op["mean_u_tilde"] = ut.mean(axis=0) if len(ut) else None
            op["climb"] = climbs[i]
            if i in self.mc:
                op["monte_carlo"] = self.mc[i]
            if i in self.fixed_points:
                op["fixed_point"] = self.fixed_points[i]
            details.append(op)
            ops.append({key: op.get(key) for key in OPERATING_POINT_KEYS})
        return {"every": self.every, "every_quarter": self.every_quarter, "samples": samples, "operating_points": ops,
                "details": details, "plant_steps": self.n_plant_steps, "seconds": self.seconds}


def _frozen_policy(ctrl: LHLController):
    """A noise-free ``policy(x, x_d)`` of a copy of ``ctrl`` frozen now."""
    c = _copy_controller(ctrl)
    return lambda x, xd: c.policy(x, xd)[0]
