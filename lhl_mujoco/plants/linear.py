"""The sampled closed loop of u0 = -[kp I, kd I] e on any MJCF arm, linearised by MuJoCo.

At a pose q* held by gravity compensation (q_dot = 0, ctrl = the torque that cancels
``qfrc_bias``) the state after one sample of ``dt`` (``substeps = dt / opt.timestep`` calls of
``mj_step``, control held) is, to first order, ``dx+ = A dx + B du``.  With u = u* - K e and a
reference at rest at q*, e = dx, so the sampled loop is ``dx+ = (A - B K) dx``: it is stable when
every eigenvalue of ``A - B K`` lies inside the unit circle.  A PD law that is stable in continuous
time can fail this test: kd dt / m_min beyond about 2.8 (RK4; 2 for Euler), m_min the smallest
eigenvalue of the mass matrix, throws the light joint's velocity across zero by more than it was.

(A, B) come from MuJoCo itself: ``mujoco.mjd_transitionFD`` where it supports the model's
integrator (Euler, implicit, implicitfast), chained over the substeps; MuJoCo 4.0 refuses RK4
(``mjd_transitionFD: RK4 integrator is not supported``), and there the same centred differences are
taken over ``mj_step`` directly (docs/deviations.md, D29).  Either way the model's integrator,
timestep and substeps are the ones the run uses.

:func:`u0_warning` is the one-line check a run prints before it starts.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from lhl_mujoco.core.checks import gain_vector
from lhl_mujoco.core.problem import DT
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.model import ARM_XML, check_model, load_model

__all__ = ["PDCheck", "holding_control", "sample_linearization", "pd_closed_loop", "check_pd", "u0_warning"]

_FD_INTEGRATORS = (int(mujoco.mjtIntegrator.mjINT_EULER), int(mujoco.mjtIntegrator.mjINT_IMPLICIT),
                   int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST))


@dataclass(frozen=True)
class PDCheck:
    """The worst sampled-loop eigenvalue of u0 over the poses checked.

    Attributes
    ----------
    stable : bool
        Every eigenvalue at every pose has modulus < 1.
    rho : float
        The largest eigenvalue modulus (the spectral radius at the worst pose).
    joint : int
        The dominant joint (0-based) of that eigenvalue's eigenvector (|q| + |q_dot| parts).
    q : tuple of float
        The worst pose.
    kp, kd : float or tuple of float
        The gains checked (a tuple: one per joint).
    hint : str
        What to try, e.g. ``"try kd <= 4.7"``; empty when stable.
    """

    stable: bool
    rho: float
    joint: int
    q: tuple
    kp: float | tuple
    kd: float | tuple
    hint: str = ""


def _substeps(model: mujoco.MjModel, dt: float) -> int:
    ratio = dt / model.opt.timestep
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise ConfigError(f"sample time dt={dt} is not an integer multiple of the model timestep {model.opt.timestep}")
    return int(round(ratio))


def holding_control(model: mujoco.MjModel, q, data: mujoco.MjData | None = None) -> np.ndarray:
    """The control that holds pose ``q`` at rest: actuator force = ``qfrc_bias`` (gravity) at q_dot = 0.

    Parameters
    ----------
    model : mujoco.MjModel
        A fully actuated model (nq == nv == nu).
    q : array_like, shape (nq,)
        The pose.
    data : mujoco.MjData, optional
        Scratch data (its state is overwritten).

    Returns
    -------
    numpy.ndarray, shape (nu,)
    """
    d = mujoco.MjData(model) if data is None else data
    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(model, d)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
    Bt = moment * model.actuator_gainprm[:, :1]  # qfrc_actuator = Bt^T ctrl
    return np.linalg.lstsq(Bt.T, d.qfrc_bias, rcond=None)[0]


def sample_linearization(model: mujoco.MjModel, q=None, dt: float = DT, eps: float = 1e-6, method: str = "auto"):
    """(A, B) of one sample of ``dt`` at pose ``q`` held at rest, from MuJoCo.

    Parameters
    ----------
    model : mujoco.MjModel
        A fully actuated model with nq == nv (its integrator and timestep are used as they are).
    q : array_like, shape (nq,), optional
        The pose (default: ``qpos0``).
    dt : float
        Sampling period, s; a multiple of ``model.opt.timestep``.
    eps : float
        Finite-difference step.
    method : {'auto', 'transitionFD', 'step'}
        ``'transitionFD'``: ``mujoco.mjd_transitionFD`` (centred) on one timestep, chained over the
        substeps (exact at rest, where every substep has the same Jacobians); ``'step'``: centred
        differences of the whole sample over ``mj_step``; ``'auto'``: the former where MuJoCo
        supports the integrator (not RK4), else the latter.

    Returns
    -------
    A : numpy.ndarray, shape (2 nv, 2 nv)
    B : numpy.ndarray, shape (2 nv, nu)
    """
    check_model(model)
    nv, nu = model.nv, model.nu
    k = _substeps(model, dt)
    d = mujoco.MjData(model)
    q = np.array(model.qpos0 if q is None else q, dtype=float)
    u = holding_control(model, q, d)
    if method == "auto":
        method = "transitionFD" if int(model.opt.integrator) in _FD_INTEGRATORS else "step"
    if method == "transitionFD":
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, 0.0, u
        mujoco.mj_forward(model, d)
        A1, B1 = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, nu))
        mujoco.mjd_transitionFD(model, d, eps, True, A1, B1, None, None)
        A, B = np.eye(2 * nv), np.zeros((2 * nv, nu))
        for _ in range(k):  # x_{i+1} = A1 x_i + B1 u with u held: A = A1^k, B = sum A1^i B1
            A, B = A1 @ A, A1 @ B + B1
        return A, B
    if method != "step":
        raise ConfigError(f"unknown linearisation method {method!r}; expected 'auto', 'transitionFD' or 'step'")

    def sample(x, ctrl):
        mujoco.mj_resetData(model, d)
        d.qpos[:], d.qvel[:], d.ctrl[:] = x[:nv], x[nv:], ctrl
        for _ in range(k):
            mujoco.mj_step(model, d)
        return np.concatenate([d.qpos, d.qvel])

    x = np.concatenate([q, np.zeros(nv)])
    A = np.column_stack([(sample(x + h, u) - sample(x - h, u)) / (2 * eps) for h in eps * np.eye(2 * nv)])
    B = np.column_stack([(sample(x, u + h) - sample(x, u - h)) / (2 * eps) for h in eps * np.eye(nu)])
    return A, B


def pd_closed_loop(A, B, kp, kd) -> np.ndarray:
    """A - B K with K = [diag(kp), diag(kd)], the sampled loop of u0 = -K e.

    Parameters
    ----------
    A : array_like, shape (2 nv, 2 nv)
    B : array_like, shape (2 nv, nu), nu == nv
    kp, kd : float or sequence of float
        The PD gains, one for every joint or one per joint.

    Returns
    -------
    numpy.ndarray, shape (2 nv, 2 nv)
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    nv = A.shape[0] // 2
    K = np.hstack([np.diag(gain_vector(kp, nv, "kp")), np.diag(gain_vector(kd, nv, "kd"))])
    return A - B @ K


def _worst(lins, kp, kd):
    best = (-1.0, 0, 0)
    for i, (A, B) in enumerate(lins):
        ev, V = np.linalg.eig(pd_closed_loop(A, B, kp, kd))
        j = int(np.argmax(np.abs(ev)))
        if abs(ev[j]) > best[0]:
            nv = A.shape[0] // 2
            w = np.abs(V[:nv, j]) + np.abs(V[nv:, j])
            best = (float(abs(ev[j])), i, int(np.argmax(w)))
    return best


def _radii(lins, kps, kds) -> np.ndarray:
    """max |lambda| over the poses for each (kp, kd) pair, batched: shape (G,); a pair is two
    scalars or two per-joint vectors (kps, kds of shape (G,) or (G, nv))."""
    A = np.stack([a for a, _ in lins])  # (P, n, n)
    B = np.stack([b for _, b in lins])  # (P, n, m)
    nv = A.shape[1] // 2
    kps, kds = np.asarray(kps, float), np.asarray(kds, float)
    kps = kps[:, None] * np.ones(nv) if kps.ndim == 1 else kps
    kds = kds[:, None] * np.ones(nv) if kds.ndim == 1 else kds
    eye = np.eye(nv)
    K = np.concatenate([kps[:, :, None] * eye, kds[:, :, None] * eye], axis=2)  # (G, m, n)
    Acl = A[None] - np.einsum("pij,gjk->gpik", B, K)
    return np.abs(np.linalg.eigvals(Acl)).max(axis=(1, 2))


def _hint(lins, kp, kd) -> str:
    """What to change, as a bound on one gain with the other held: scalar gains are searched
    directly, per-joint gains by one common factor (their ratios kept)."""
    nv = lins[0][0].shape[0] // 2
    kpv, kdv = gain_vector(kp, nv, "kp"), gain_vector(kd, nv, "kd")
    scalar = np.ndim(kp) == 0 and np.ndim(kd) == 0
    kd_unit = kdv if kdv.any() else np.ones(nv)
    kp_unit = np.maximum(kpv, 1e-3)
    kd_scale = np.linspace(0.0, 2.0, 201) if kdv.any() else np.linspace(0.0, 50.0, 201)
    kp_scale = np.geomspace(1e-2, 10.0, 201)
    now_kd = 1.0 if kdv.any() else 0.0
    now_kp = float(np.max(kpv / kp_unit))
    for name, scale, now, unit, radii in (
            ("kd", kd_scale, now_kd, kd_unit, lambda g: _radii(lins, np.tile(kpv, (g.size, 1)), g[:, None] * kd_unit)),
            ("kp", kp_scale, now_kp, kp_unit, lambda g: _radii(lins, g[:, None] * kp_unit, np.tile(kdv, (g.size, 1))))):
        ok = radii(scale) < 1.0
        if ok.any():
            lo, hi = (_show(f * unit, digits=3) if not scalar else f"{f * unit[0]:.3g}" for f in (scale[ok].min(), scale[ok].max()))
            tail = "" if scalar else " (the same ratios)"
            if now > scale[ok].max():
                return f"try {name} <= {hi}{tail}"
            if now < scale[ok].min():
                return f"try {name} >= {lo}{tail}"
            return f"try {name} in [{lo}, {hi}]{tail}"
    return "no kd in [0, 2 kd] or kp in [kp/100, 10 kp] stabilises it"


def check_pd(model: mujoco.MjModel, kp, kd, poses=None, dt: float = DT) -> PDCheck:
    """Whether u0 = -[diag(kp), diag(kd)] e keeps the sampled loop stable at every pose in ``poses``.

    Parameters
    ----------
    model : mujoco.MjModel
        A fully actuated model with nq == nv.
    kp, kd : float or sequence of float
        The PD gains, one for every joint or one per joint.
    poses : array_like, shape (P, nq), optional
        The poses to linearise at (default: ``qpos0`` only).
    dt : float
        Sampling period, s.

    Returns
    -------
    PDCheck
        The worst pose's spectral radius, dominant joint and, when unstable, a hint.
    """
    poses = np.atleast_2d(np.asarray(model.qpos0 if poses is None else poses, dtype=float))
    lins = [sample_linearization(model, q, dt) for q in poses]
    rho, i, joint = _worst(lins, kp, kd)
    stable = rho < 1.0
    return PDCheck(stable, rho, joint, tuple(float(v) for v in poses[i]), _gain(kp), _gain(kd),
                   "" if stable else _hint(lins, kp, kd))


def _gain(k):
    """A gain as checked: a float, or a tuple of floats (one per joint)."""
    return float(k) if np.ndim(k) == 0 else tuple(float(v) for v in np.ravel(k))


def _show(k, digits: int = 6) -> str:
    """``100`` or ``(120, 60, 20)``, to ``digits`` significant digits."""
    if np.ndim(k) == 0:
        return f"{float(k):.{digits}g}"
    return "(" + ", ".join(f"{float(v):.{digits}g}" for v in np.ravel(k)) + ")"


def _joint_name(model: mujoco.MjModel, j: int) -> str:
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
    return f"joint {j + 1}" + (f" ({name})" if name else "")


def u0_warning(model_path, kp, kd, xd=None, x0=None, dt: float = DT, every: int = 100) -> str | None:
    """One line when u0 makes the sampled loop unstable somewhere on the reference, else None.

    Linearises at the reference's poses (every ``every``-th sample of ``xd``, held at rest) and at
    x0's pose, and reports the worst.

    Parameters
    ----------
    model_path : str or os.PathLike
        The MJCF arm ('' or None: the paper's arm).
    kp, kd : float or sequence of float
        u0's gains, one for every joint or one per joint.
    xd : array_like, shape (K, 2 nq), optional
        The reference states x_d(k) (``ReferenceSchedule.xd_array()``); None: ``qpos0`` only.
    x0 : array_like, shape (2 nq,), optional
        The initial state.
    dt : float
        Sampling period, s.
    every : int
        Stride through ``xd``.

    Returns
    -------
    str or None
        e.g. ``"warning: u0 (kp=100, kd=20) makes the sampled loop unstable at the linearisation of
        three_link_arm.xml: |lambda| = 3.85 on joint 3 (j3) at q = (0, 0, 0) (try kd <= 5.2)"``.
    """
    model_path = model_path or ARM_XML
    model = load_model(model_path)
    nq = model.nq
    poses = []
    if x0 is not None:
        poses.append(np.asarray(x0, float)[:nq])
    if xd is not None:
        xd = np.asarray(xd, float)
        poses.extend(xd[:: max(1, int(every)), :nq])
    res = check_pd(model, kp, kd, np.array(poses) if poses else None, dt)
    if res.stable:
        return None
    q = ", ".join(f"{v:.3g}" for v in res.q)
    return (f"warning: u0 (kp={_show(kp)}, kd={_show(kd)}) makes the sampled loop unstable at the linearisation of "
            f"{Path(model_path).name}: |lambda| = {res.rho:.3g} on {_joint_name(model, res.joint)} at q = ({q}) ({res.hint})")
