"""Analytic two-link arm of the paper, eqs (38)-(40), and its discrete-time maps.

State ``x = [q1, q2, q1_dot, q2_dot]`` (the paper's ``x1..x4``), input ``u = [u1, u2]`` (N m).

    q_ddot = M(q)^-1 (u - N(q, q_dot))                                   (38)
    M(q)   = [[3 + 2 cos q2, 1 + cos q2], [1 + cos q2, 1]]                (39)
    N(q,qd)= [-(2 qd1 qd2 + qd2^2) sin q2 + 19.6 cos q1 + 9.8 cos(q1+q2),
              qd1^2 sin q2 + 9.8 cos(q1+q2)]                              (40)

Row 2 of (40) is printed with ``x1^2 sin(x2)``; the point-mass arm (and the MJCF model)
has ``x3^2 sin(x2)`` (q1_dot squared).  We use the latter: see docs/deviations.md (D1).

Every function accepts a single state of shape (4,) or a batch of shape (..., 4), so the
same code serves one rollout and many seeds at once.

Discrete maps hold ``u`` constant over the sample (zero-order hold):

* ``step_rk4``: classic 4-stage Runge-Kutta over ``dt`` -- what MuJoCo's RK4 integrator
  computes for this model with one step per sample.
* ``step_euler``: semi-implicit (symplectic) Euler, ``qd+ = qd + dt*qdd; q+ = q + dt*qd+`` --
  what MuJoCo's Euler and implicitfast integrators compute when there is no damping.

The controller only ever sees ``g(x)``, the known input matrix of (1).  For semi-implicit
Euler the discrete map is exactly affine in ``u`` with ``g_d(x) = [dt^2 M^-1; dt M^-1]``;
for RK4 it is affine to O(dt^2) and ``input_matrix(..., method="rk4")`` returns the exact
Jacobian d x(k+1) / d u at the given (x, u).
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core.problem import DT
from lhl_mujoco.errors import ConfigError

N_STATE = 4
N_INPUT = 2
GRAVITY = 9.8

INTEGRATORS = ("rk4", "euler")


def _check_state(x: np.ndarray, name: str = "state") -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (N_STATE,):
        raise ConfigError(f"{name} must have last dimension {N_STATE} (q1, q2, q1_dot, q2_dot), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"{name} contains NaN or inf: {x}")
    return x


def _check_input(u: np.ndarray, batch_shape: tuple) -> np.ndarray:
    u = np.asarray(u, dtype=float)
    if u.shape[-1:] != (N_INPUT,):
        raise ConfigError(f"control must have last dimension {N_INPUT} (u1, u2), got shape {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ConfigError(f"control contains NaN or inf: {u}")
    return np.broadcast_to(u, batch_shape + (N_INPUT,))


def mass_matrix(q: np.ndarray) -> np.ndarray:
    """M(q) of eq (39); ``q`` has shape (..., 2) (or a full state, of which q = x[..., :2])."""
    q = np.asarray(q, dtype=float)
    c2 = np.cos(q[..., 1])
    M = np.empty(q.shape[:-1] + (2, 2))
    M[..., 0, 0] = 3.0 + 2.0 * c2
    M[..., 0, 1] = M[..., 1, 0] = 1.0 + c2
    M[..., 1, 1] = 1.0
    return M


def mass_matrix_inverse(q: np.ndarray) -> np.ndarray:
    """M(q)^-1 in closed form; det M = 2 - cos^2 q2 >= 1, so M is never singular."""
    q = np.asarray(q, dtype=float)
    c2 = np.cos(q[..., 1])
    det = (3.0 + 2.0 * c2) - (1.0 + c2) ** 2
    Minv = np.empty(q.shape[:-1] + (2, 2))
    Minv[..., 0, 0] = 1.0 / det
    Minv[..., 0, 1] = Minv[..., 1, 0] = -(1.0 + c2) / det
    Minv[..., 1, 1] = (3.0 + 2.0 * c2) / det
    return Minv


def bias_forces(x: np.ndarray) -> np.ndarray:
    """N(q, q_dot) of eq (40) (Coriolis, centrifugal and gravity), shape (..., 2).

    Row 2 uses q1_dot^2 sin q2 (the paper prints x1^2 sin x2; deviation D1)."""
    x = np.asarray(x, dtype=float)
    q1, q2, qd1, qd2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    s2 = np.sin(q2)
    c12 = np.cos(q1 + q2)
    N = np.empty(x.shape[:-1] + (2,))
    N[..., 0] = -(2.0 * qd1 * qd2 + qd2**2) * s2 + 2.0 * GRAVITY * np.cos(q1) + GRAVITY * c12
    N[..., 1] = qd1**2 * s2 + GRAVITY * c12
    return N


def gravity_torque(q: np.ndarray) -> np.ndarray:
    """The torque that holds the arm still at q (N(q, 0)), shape (..., 2)."""
    q = np.asarray(q, dtype=float)
    x = np.concatenate([q, np.zeros_like(q)], axis=-1)
    return bias_forces(x)


def acceleration(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """q_ddot = M^-1 (u - N), eq (38)."""
    Minv = mass_matrix_inverse(x[..., :2])
    return np.einsum("...ij,...j->...i", Minv, u - bias_forces(x))


def f_continuous(x: np.ndarray) -> np.ndarray:
    """Drift of the continuous-time model: x_dot = f(x) + g(x) u, f = [q_dot; -M^-1 N]."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([x[..., 2:], acceleration(x, np.zeros(x.shape[:-1] + (2,)))], axis=-1)


def g_continuous(x: np.ndarray) -> np.ndarray:
    """Input matrix of the continuous-time model, g = [0; M^-1], shape (..., 4, 2)."""
    x = np.asarray(x, dtype=float)
    g = np.zeros(x.shape[:-1] + (N_STATE, N_INPUT))
    g[..., 2:, :] = mass_matrix_inverse(x[..., :2])
    return g


def xdot(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Right-hand side of (38)."""
    return np.concatenate([x[..., 2:], acceleration(x, u)], axis=-1)


def step_rk4(x: np.ndarray, u: np.ndarray, dt: float = DT) -> np.ndarray:
    """One classic RK4 step of (38) with u held over [t, t+dt]."""
    x = _check_state(x)
    u = _check_input(u, x.shape[:-1])
    k1 = xdot(x, u)
    k2 = xdot(x + 0.5 * dt * k1, u)
    k3 = xdot(x + 0.5 * dt * k2, u)
    k4 = xdot(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def step_euler(x: np.ndarray, u: np.ndarray, dt: float = DT) -> np.ndarray:
    """One semi-implicit Euler step: qd+ = qd + dt qdd(x, u); q+ = q + dt qd+."""
    x = _check_state(x)
    u = _check_input(u, x.shape[:-1])
    qd_next = x[..., 2:] + dt * acceleration(x, u)
    q_next = x[..., :2] + dt * qd_next
    return np.concatenate([q_next, qd_next], axis=-1)


def step(x: np.ndarray, u: np.ndarray, dt: float = DT, integrator: str = "rk4") -> np.ndarray:
    """Discrete map x(k+1) = F_dt(x(k), u(k)) for the named integrator."""
    if integrator == "rk4":
        return step_rk4(x, u, dt)
    if integrator == "euler":
        return step_euler(x, u, dt)
    raise ConfigError(f"unknown integrator {integrator!r}; expected one of {INTEGRATORS}")


def discrete_input_matrix_from_minv(Minv: np.ndarray, dt: float = DT) -> np.ndarray:
    """g_d = [dt^2 M^-1; dt M^-1] for any fully actuated arm given M^-1 (shape (..., m, m))."""
    Minv = np.asarray(Minv, dtype=float)
    m = Minv.shape[-1]
    g = np.empty(Minv.shape[:-2] + (2 * m, m))
    g[..., :m, :] = dt * dt * Minv
    g[..., m:, :] = dt * Minv
    return g


def input_matrix(x: np.ndarray, dt: float = DT, method: str = "euler", u: np.ndarray | None = None) -> np.ndarray:
    """The known discrete input matrix g(x) of (1), shape (..., 4, 2).

    ``method="euler"``: [dt^2 M^-1; dt M^-1], exact for the semi-implicit Euler map and
    first-order accurate for RK4 (the default the controller uses).
    ``method="rk4"``: the Jacobian d step_rk4(x, u) / d u at (x, u) (u = 0 by default),
    by central differences (the map is smooth; error ~1e-10).
    """
    x = _check_state(x)
    if method == "euler":
        return discrete_input_matrix_from_minv(mass_matrix_inverse(x[..., :2]), dt)
    if method == "rk4":
        u0 = np.zeros(x.shape[:-1] + (N_INPUT,)) if u is None else _check_input(u, x.shape[:-1]).copy()
        g = np.empty(x.shape[:-1] + (N_STATE, N_INPUT))
        h = 1e-4
        for j in range(N_INPUT):
            du = np.zeros(N_INPUT)
            du[j] = h
            g[..., :, j] = (step_rk4(x, u0 + du, dt) - step_rk4(x, u0 - du, dt)) / (2 * h)
        return g
    raise ConfigError(f"unknown input-matrix method {method!r}; expected 'euler' or 'rk4'")


def linearize(x_eq: np.ndarray, u_eq: np.ndarray, dt: float = DT, integrator: str = "rk4", eps: float = 1e-6):
    """Jacobians (A, B) of the discrete map at (x_eq, u_eq), by central differences."""
    x_eq = _check_state(x_eq)
    u_eq = _check_input(u_eq, ())
    A = np.empty((N_STATE, N_STATE))
    B = np.empty((N_STATE, N_INPUT))
    for i in range(N_STATE):
        d = np.zeros(N_STATE)
        d[i] = eps
        A[:, i] = (step(x_eq + d, u_eq, dt, integrator) - step(x_eq - d, u_eq, dt, integrator)) / (2 * eps)
    for j in range(N_INPUT):
        d = np.zeros(N_INPUT)
        d[j] = eps
        B[:, j] = (step(x_eq, u_eq + d, dt, integrator) - step(x_eq, u_eq - d, dt, integrator)) / (2 * eps)
    return A, B
