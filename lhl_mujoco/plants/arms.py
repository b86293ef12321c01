"""Bring your own arm: inspect an MJCF arm, make it controllable, and propose what a run needs.

* :func:`actuated` compiles a model (a name such as ``"jaco"``, ``package://PKG/PATH`` or a path)
  with a torque motor on every joint when it has none (:func:`~lhl_mujoco.plants.model.compile_model`)
  and checks it (:func:`~lhl_mujoco.plants.model.check_model`).
* :func:`inspect_arm` lists joints, actuators, limits, armature, damping, friction loss and the geom
  pairs that can touch.
* :func:`holding_torques` is the joint torque that holds a pose at rest (MuJoCo's ``qfrc_bias`` at
  zero velocity: gravity, and springs where the model has them).
* :func:`inertia_gains` is the per-joint u0 rule of docs/deviations.md D29, and :func:`propose_gains`
  applies it with the sampled-loop eigenvalue check of :mod:`lhl_mujoco.plants.linear`;
  :func:`noise_scale` scales the probing noise like the inertia (D29).
* :func:`operating_points` picks the two operating points of a lifelong suite (and so x0) inside the
  joint limits and away from self-contact, by their holding torques; :func:`check_x0` refuses a start
  outside a joint's range.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.stats import qmc

from lhl_mujoco.core.checks import check_vector
from lhl_mujoco.core.problem import DT
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.linear import PDCheck, check_pd
from lhl_mujoco.plants.model import (
    _INTEGRATOR_NAMES,
    check_model,
    compile_model,
    contact_pairs,
    joint_name,
    resolve_model,
)

__all__ = ["GAIN_DAMPING", "GAIN_RATIO", "PAPER_LAMBDA_MIN", "SUITE_AMPLITUDE", "JointInfo", "ArmInfo", "GainProposal", "HoldingTorque",
           "OperatingPoints", "actuated", "inspect_arm", "mass_matrix", "holding_torques", "inertia_gains", "propose_gains",
           "noise_scale", "joint_ranges", "check_x0", "operating_points", "min_contact_distance"]

#: D29's rule: kd_j = GAIN_DAMPING / (M^-1_jj dt), the normalised damping of every joint's sampled loop.
GAIN_DAMPING = 0.5
#: D29's rule: kp_j = GAIN_RATIO kd_j.
GAIN_RATIO = 20.0
#: The smallest eigenvalue of the paper arm's M(q = 0), kg m^2: the inertia its probing noise (1 N m) is sized for.
PAPER_LAMBDA_MIN = float(0.5 * (4.0 + 2.0 * np.cos(0.0) - np.sqrt((4.0 + 2.0 * np.cos(0.0)) ** 2 - 4.0 * (2.0 - np.cos(0.0) ** 2))))
#: The suites' sinusoid amplitude around an operating point, rad (runs/suites.py).
SUITE_AMPLITUDE = 0.2

_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)


def actuated(model_or_name, base=None) -> mujoco.MjModel:
    """A fully actuated MjModel of an arm, with a torque motor on every joint when it has none.

    Parameters
    ----------
    model_or_name : str, os.PathLike or mujoco.MjModel
        A model name (``"jaco"``: the Kinova Jaco inside dm_control), ``package://PKG/PATH``, a path,
        or a compiled model (checked and returned as it is).
    base : str or os.PathLike, optional
        The folder a relative path is read from.

    Returns
    -------
    mujoco.MjModel
        Stepped at one RK4 step per 10 ms sample when motors were added (the file is not changed).

    Raises
    ------
    ModelError, ConfigError, FileNotFoundError
        One line naming the joint, actuator, option or file that fails.
    """
    if isinstance(model_or_name, mujoco.MjModel):
        check_model(model_or_name)
        return model_or_name
    path = resolve_model(model_or_name, base)
    model, _ = compile_model(path)
    check_model(model, name=path.name)
    return model


@dataclass(frozen=True)
class JointInfo:
    """One joint of an arm, as :func:`inspect_arm` lists it.

    Attributes
    ----------
    name, kind : str
        The joint's name and type ('hinge' | 'slide').
    range : tuple of float or None
        (low, high) for a limited joint (rad or m), else None.
    armature, damping, frictionloss : float
        Of the joint's degree of freedom.
    actuator : str
        The actuator that drives it ('' when none).
    gear : float
        That actuator's gain x gear (N m per unit of control).
    """

    name: str
    kind: str
    range: tuple | None
    armature: float
    damping: float
    frictionloss: float
    actuator: str
    gear: float


@dataclass(frozen=True)
class ArmInfo:
    """An arm as :func:`inspect_arm` finds it.

    Attributes
    ----------
    path : str
        The MJCF file.
    joints : tuple of JointInfo
    changes : tuple of str
        What compiling changed (motors added, the step); empty when nothing.
    timestep : float
        Option timestep after the changes, s.
    integrator : str
    contact_pairs : tuple of (str, str)
        The geom pairs that can touch.
    """

    path: str
    joints: tuple
    changes: tuple
    timestep: float
    integrator: str
    contact_pairs: tuple = field(default_factory=tuple)

    def lines(self) -> list[str]:
        """The inspection as text lines (what ``lhl-mujoco arm`` prints)."""
        out = [f"{self.path}: {len(self.joints)} joints, timestep {self.timestep:g} s, integrator {self.integrator}"]
        out += [f"  changed (in memory; the file is not): {c}" for c in self.changes] or ["  changed: nothing"]
        out.append(f"  {'joint':<14} {'kind':<6} {'range':<18} {'armature':>8} {'damping':>8} {'friction':>8}  actuator (gear)")
        for j in self.joints:
            rng = "unlimited" if j.range is None else f"[{j.range[0]:.3g}, {j.range[1]:.3g}]"
            out.append(f"  {j.name:<14} {j.kind:<6} {rng:<18} {j.armature:>8.3g} {j.damping:>8.3g} {j.frictionloss:>8.3g}  "
                       f"{j.actuator or '-'} ({j.gear:g})")
        if self.contact_pairs:
            shown = ", ".join(f"{a}/{b}" for a, b in self.contact_pairs[:6])
            more = f" and {len(self.contact_pairs) - 6} more" if len(self.contact_pairs) > 6 else ""
            out.append(f"  contacts: {len(self.contact_pairs)} geom pairs can touch: {shown}{more}")
        else:
            out.append("  contacts: none possible")
        return out


def inspect_arm(model, base=None) -> ArmInfo:
    """Joints, actuators, limits, armature, damping, friction loss and contact pairs of an arm.

    Parameters
    ----------
    model : str or os.PathLike
        A model name, ``package://PKG/PATH`` or a path (:func:`~lhl_mujoco.plants.model.resolve_model`).
    base : str or os.PathLike, optional
        The folder a relative path is read from.

    Returns
    -------
    ArmInfo
    """
    path = resolve_model(model, base)
    m, changes = compile_model(path)
    check_model(m, name=path.name)
    drive = {}
    for i in range(m.nu):
        if int(m.actuator_trntype[i]) in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            drive[int(m.actuator_trnid[i, 0])] = (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"#{i}",
                                                  float(m.actuator_gainprm[i, 0] * m.actuator_gear[i, 0]))
    joints = []
    for j in range(m.njnt):
        dof = int(m.jnt_dofadr[j])
        act, gear = drive.get(j, ("", 0.0))
        rng = tuple(float(v) for v in m.jnt_range[j]) if m.jnt_limited[j] else None
        joints.append(JointInfo(joint_name(m, j), "hinge" if int(m.jnt_type[j]) == _HINGE else "slide", rng,
                                float(m.dof_armature[dof]), float(m.dof_damping[dof]), float(m.dof_frictionloss[dof]), act, gear))
    return ArmInfo(str(path), tuple(joints), changes, float(m.opt.timestep), _INTEGRATOR_NAMES.get(int(m.opt.integrator), "?"),
                   tuple(contact_pairs(m)))


def _poses(model: mujoco.MjModel, poses) -> np.ndarray:
    if poses is None:
        return np.clip(model.qpos0, *joint_ranges(model))[None]
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if poses.shape[1] != model.nq:
        raise ConfigError(f"poses must have {model.nq} entries per pose (one per joint), got shape {poses.shape}")
    return poses


def mass_matrix(model: mujoco.MjModel, q, data: mujoco.MjData | None = None) -> np.ndarray:
    """M(q), the joint-space inertia (armature included), from ``mj_fullM``.

    Parameters
    ----------
    model : mujoco.MjModel
    q : array_like of shape (nq,)
        The pose (rad for hinge joints).
    data : mujoco.MjData, optional
        Scratch data to reuse (its qpos is overwritten); default a new one.

    Returns
    -------
    numpy.ndarray of shape (nv, nv)
        kg m^2 for hinge joints.
    """
    d = mujoco.MjData(model) if data is None else data
    d.qpos[:] = check_vector(q, model.nq, "q")
    mujoco.mj_fwdPosition(model, d)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, M)
    return M


def holding_torques(model: mujoco.MjModel, q, data: mujoco.MjData | None = None) -> np.ndarray:
    """The joint torque that holds pose ``q`` at rest, N m (N on a slide joint): MuJoCo's inverse
    dynamics (``mj_rne``) at zero velocity and acceleration, i.e. gravity (and passive springs).
    Friction loss can hold part of it; it is not counted.

    Parameters
    ----------
    model : mujoco.MjModel
    q : array_like, shape (nq,)
    data : mujoco.MjData, optional
        Scratch data.

    Returns
    -------
    numpy.ndarray, shape (nv,)
    """
    d = mujoco.MjData(model) if data is None else data
    d.qpos[:] = check_vector(q, model.nq, "q")
    d.qvel[:] = 0.0
    mujoco.mj_fwdPosition(model, d)
    mujoco.mj_fwdVelocity(model, d)  # passive forces (springs) at q_dot = 0
    tau = np.zeros(model.nv)
    mujoco.mj_rne(model, d, 0, tau)  # bias forces at q_dot = 0: gravity
    return tau - d.qfrc_passive


@functools.lru_cache(maxsize=8)
def _compiled(path: str) -> mujoco.MjModel:
    return compile_model(path)[0]


@dataclass(frozen=True)
class HoldingTorque:
    """:func:`holding_torques` of the model at ``path``, over many poses at once: ``HoldingTorque(path)(q)``
    with ``q`` of shape (T, nq) gives (T, nv).  A picklable value (the model compiles on first use in
    each process), for the true-gravity line of the feed-forward figure.

    Parameters
    ----------
    path : str
        The MJCF file.
    """

    path: str

    def __call__(self, q) -> np.ndarray:
        model = _compiled(str(self.path))
        q = np.atleast_2d(np.asarray(q, dtype=float))
        d = mujoco.MjData(model)
        return np.array([holding_torques(model, row, d) for row in q])


def inertia_gains(model: mujoco.MjModel, poses=None, dt: float = DT, damping: float = GAIN_DAMPING,
                  ratio: float = GAIN_RATIO) -> tuple[tuple, tuple]:
    """u0's per-joint gains scaled by each joint's apparent inertia (docs/deviations.md, D29).

    kd_j = damping / (max_poses M^-1(q)_jj dt) and kp_j = ratio kd_j: every joint's sampled PD loop
    sits at the same normalised damping kd_j M^-1_jj dt, at the pose where the joint is lightest.

    Parameters
    ----------
    model : mujoco.MjModel
        A fully actuated arm.
    poses : array_like, shape (P, nq) or (nq,), optional
        Where M is evaluated (default: ``qpos0`` clipped into the joint ranges; the packaged arms'
        q = 0, the stretched-out pose).
    dt : float
        Sampling period, s.
    damping, ratio : float
        The rule's constants (D29: 0.5 and 20, chosen by u0 alone's tracking on the three-link arm).

    Returns
    -------
    kp, kd : tuple of float
        One per joint: kd rounded to 3 significant digits, kp = ratio kd.
    """
    d = mujoco.MjData(model)
    minv = np.max([np.diag(np.linalg.inv(mass_matrix(model, q, d))) for q in _poses(model, poses)], axis=0)
    kd = [float(f"{v:.3g}") for v in damping / (minv * dt)]
    return tuple(float(f"{ratio * v:.6g}") for v in kd), tuple(kd)


def noise_scale(model: mujoco.MjModel, poses=None) -> float:
    """The probing noise's scale for this arm: lambda_min(M) / PAPER_LAMBDA_MIN, the smallest
    eigenvalue of M over ``poses`` against the paper arm's at q = 0 (D29: the noise moves every arm
    about as much as 1 N m moves the paper's).  Rounded to 2 significant digits.

    Parameters
    ----------
    model : mujoco.MjModel
    poses : array_like of shape (P, nq), optional
        The poses to take the minimum over; default the model's qpos0 (clipped to the joint ranges).

    Returns
    -------
    float
    """
    d = mujoco.MjData(model)
    lam = min(float(np.linalg.eigvalsh(mass_matrix(model, q, d))[0]) for q in _poses(model, poses))
    return float(f"{lam / PAPER_LAMBDA_MIN:.2g}")


@dataclass(frozen=True)
class GainProposal:
    """u0's gains for an arm, with the check that they keep the sampled loop stable.

    Attributes
    ----------
    kp, kd : tuple of float
        Per joint.
    damping, ratio : float
        The rule's constants as used (damping lowered from GAIN_DAMPING when the check failed).
    check : PDCheck
        The sampled-loop eigenvalue check at the poses (:func:`lhl_mujoco.plants.linear.check_pd`).
    how : str
        One line saying how the gains were chosen.
    """

    kp: tuple
    kd: tuple
    damping: float
    ratio: float
    check: PDCheck
    how: str


def propose_gains(model: mujoco.MjModel, poses=None, dt: float = DT, damping: float = GAIN_DAMPING,
                  ratio: float = GAIN_RATIO, shrink: float = 0.8, tries: int = 20) -> GainProposal:
    """:func:`inertia_gains`, checked by the sampled loop's eigenvalues at ``poses``; where the loop
    is unstable, ``damping`` shrinks by ``shrink`` until it is stable (at most ``tries`` times).

    Parameters
    ----------
    model : mujoco.MjModel
        A fully actuated arm.
    poses : array_like, shape (P, nq), optional
        Where the rule and the check are evaluated (default: ``qpos0`` clipped into the limits).
    dt : float
        Sampling period, s.
    damping, ratio : float
        The rule's constants (D29).
    shrink : float
        Factor on ``damping`` after a failed check.
    tries : int
        Most shrinks.

    Returns
    -------
    GainProposal
    """
    poses = _poses(model, poses)
    c = float(damping)
    for _ in range(tries + 1):
        kp, kd = inertia_gains(model, poses, dt, c, ratio)
        res = check_pd(model, kp, kd, poses, dt)
        if res.stable:
            break
        c *= shrink
    note = "" if c == damping else f" (lowered from {damping:g}: the sampled loop was unstable)"
    how = (f"D29 rule: kd_j = {c:.3g} / (M^-1_jj dt), kp_j = {ratio:g} kd_j, M^-1_jj its largest over {len(poses)} pose(s){note}; "
           f"sampled-loop max |lambda| = {res.rho:.3f} ({'stable' if res.stable else 'UNSTABLE: ' + res.hint})")
    return GainProposal(kp, kd, c, float(ratio), res, how)


def joint_ranges(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every joint; +-inf where a joint is not limited.

    Parameters
    ----------
    model : mujoco.MjModel

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Each of shape (njnt,), in the joints' units (rad for hinges, m for slides).
    """
    lo = np.where(model.jnt_limited, model.jnt_range[:, 0], -np.inf)
    hi = np.where(model.jnt_limited, model.jnt_range[:, 1], np.inf)
    return lo.astype(float), hi.astype(float)


def check_x0(model: mujoco.MjModel, x0, key: str = "x0") -> None:
    """Refuse an initial state whose position lies outside a joint's range.

    Parameters
    ----------
    model : mujoco.MjModel
    x0 : array_like of shape (nq + nv,)
        The initial state [qpos, qvel].
    key : str
        Its name in the message (default 'x0'; a scenario's key, for instance).

    Raises
    ------
    ConfigError
        One line naming the joint, its start and its range.
    """
    q = np.asarray(x0, dtype=float)[: model.nq]
    lo, hi = joint_ranges(model)
    for j in range(model.njnt):
        a = int(model.jnt_qposadr[j])
        if not (lo[j] <= q[a] <= hi[j]):
            raise ConfigError(f"{key}: joint {joint_name(model, j)!r} starts at {q[a]:.4g}, outside its range "
                             f"[{lo[j]:.4g}, {hi[j]:.4g}]; start inside it (lhl-mujoco arm MODEL proposes an x0)")


def _pair_ids(model: mujoco.MjModel) -> list:
    ids = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or f"#{i}": i for i in range(model.ngeom)}
    return [(ids[a], ids[b]) for a, b in contact_pairs(model)]


def min_contact_distance(model: mujoco.MjModel, q, data: mujoco.MjData | None = None, pairs=None, cap: float = 1.0) -> float:
    """The smallest distance between the geom pairs that can touch at pose ``q`` (m; negative when
    they overlap, ``cap`` when none is closer or no pair can touch), from ``mj_geomDistance``.

    Parameters
    ----------
    model : mujoco.MjModel
    q : array_like of shape (nq,)
        The pose.
    data : mujoco.MjData, optional
        Scratch data to reuse (its qpos is overwritten).
    pairs : list of (int, int), optional
        Geom id pairs to measure; default every pair that can touch
        (:func:`~lhl_mujoco.plants.model.contact_pairs`).
    cap : float
        The largest distance measured, m (default 1).

    Returns
    -------
    float
        m.
    """
    pairs = _pair_ids(model) if pairs is None else pairs
    if not pairs:
        return float(cap)
    d = mujoco.MjData(model) if data is None else data
    d.qpos[:] = q
    mujoco.mj_kinematics(model, d)
    return float(min(mujoco.mj_geomDistance(model, d, a, b, cap, None) for a, b in pairs))


@dataclass(frozen=True)
class OperatingPoints:
    """Two operating points of a lifelong suite and why they were chosen.

    Attributes
    ----------
    points : tuple of tuple
        A (tasks 1 and 3) and B (task 2), rad.
    torques : tuple of tuple
        The holding torque at each, N m.
    clearance : float
        The smallest geom distance on the sinusoids around them and on the way between, m.
    how : str
        One line saying how they were chosen.
    """

    points: tuple
    torques: tuple
    clearance: float
    how: str


def operating_points(model: mujoco.MjModel, kind: str = "conflict", amplitude: float = SUITE_AMPLITUDE,
                     candidates: int = 256, limit_margin: float = 0.1, clearance: float = 0.02,
                     max_travel: float = 1.5, seed: int = 0) -> OperatingPoints:
    """Two operating points for a lifelong suite, inside the joint limits and away from self-contact,
    chosen by their holding torques.

    Candidates are ``candidates`` poses of a scrambled Sobol sequence (seeded: the same arm gives the
    same points) over each joint's range shrunk by ``amplitude + limit_margin`` (an unlimited hinge:
    [-pi, pi]).  A candidate is kept when every geom pair that can touch stays ``clearance`` apart
    along the suite's sinusoid around it (q_p + s amplitude, |s| <= 1).  Of the pairs no more than
    ``max_travel`` apart on any joint and clear of contact along the straight line between them:

    * ``kind='conflict'``: the pair whose holding torques differ most, max ||tau(A) - tau(B)||_2
      (opposite gravity where the arm allows it), A the one with the larger ||tau||;
    * ``kind='similar'``: the pair at least ``max_travel / 2`` apart on some joint whose torques
      differ least relative to their size, min ||tau(A) - tau(B)|| / max(||tau(A)||, ||tau(B)||).

    Parameters
    ----------
    model : mujoco.MjModel
        A fully actuated arm.
    kind : {'conflict', 'similar'}
    amplitude : float
        The suite's sinusoid amplitude, rad.
    candidates : int
        Sobol points drawn (a power of two).
    limit_margin, clearance, max_travel : float
        rad, m, rad.
    seed : int
        The Sobol scrambling seed.

    Returns
    -------
    OperatingPoints

    Raises
    ------
    ConfigError
        When no two candidates qualify (the message says which test none passed).
    """
    if kind not in ("conflict", "similar"):
        raise ConfigError(f"kind must be 'conflict' or 'similar', got {kind!r}")
    nq = model.nq
    lo, hi = joint_ranges(model)
    qlo = np.where(np.isfinite(lo), lo + amplitude + limit_margin, -np.pi)
    qhi = np.where(np.isfinite(hi), hi - amplitude - limit_margin, np.pi)
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (np.nan_to_num(lo) + np.nan_to_num(hi)), 0.0)
    narrow = qhi <= qlo
    qlo, qhi = np.where(narrow, mid, qlo), np.where(narrow, mid, qhi)
    u = qmc.Sobol(nq, scramble=True, seed=seed).random(candidates)
    cand = qlo + u * (qhi - qlo)
    d = mujoco.MjData(model)
    pairs = _pair_ids(model)
    s = np.linspace(-1.0, 1.0, 5)

    def clear(q_path) -> float:
        return min(min_contact_distance(model, q, d, pairs) for q in q_path)

    gaps = np.array([clear(q + s[:, None] * amplitude) for q in cand]) if pairs else np.full(len(cand), np.inf)
    ok = gaps > clearance
    if ok.sum() < 2:
        raise ConfigError(f"operating points: fewer than two of {candidates} poses keep {clearance} m clear of self-contact "
                         f"on a {amplitude} rad sinusoid; lower the amplitude or the clearance")
    cand, gaps = cand[ok], gaps[ok]
    tau = np.array([holding_torques(model, q, d) for q in cand])
    diff = np.linalg.norm(tau[:, None] - tau[None], axis=2)
    travel = np.abs(cand[:, None] - cand[None]).max(axis=2)
    size = np.maximum(np.linalg.norm(tau, axis=1)[:, None], np.linalg.norm(tau, axis=1)[None])
    if kind == "conflict":
        score = np.where(travel <= max_travel, diff, -np.inf)
    else:
        score = np.where((travel <= max_travel) & (travel >= max_travel / 2), -diff / np.maximum(size, 1e-9), -np.inf)
    np.fill_diagonal(score, -np.inf)
    line = np.linspace(0.0, 1.0, 11)[:, None]
    for flat in np.argsort(score, axis=None)[::-1][:200]:
        i, j = np.unravel_index(flat, score.shape)
        if not np.isfinite(score[i, j]):
            break
        if np.linalg.norm(tau[j]) > np.linalg.norm(tau[i]):
            i, j = j, i
        way = clear(cand[i] + line * (cand[j] - cand[i])) if pairs else np.inf
        if way > clearance:
            pts = (tuple(float(f"{v:.3f}") for v in cand[i]), tuple(float(f"{v:.3f}") for v in cand[j]))
            torques = tuple(tuple(float(f"{v:.3g}") for v in holding_torques(model, np.array(p), d)) for p in pts)
            gap = float(min(gaps[i], gaps[j], way))
            rule = ("max ||tau(A) - tau(B)||" if kind == "conflict" else "min ||tau(A) - tau(B)|| / max ||tau||, "
                    f">= {max_travel / 2:g} rad apart")
            how = (f"{kind}: of {candidates} Sobol poses (seed {seed}) inside the limits less {amplitude + limit_margin:g} rad, "
                   f"{int(ok.sum())} keep {clearance:g} m clear of self-contact on the sinusoid; the pair at most {max_travel:g} rad "
                   f"apart with {rule} (clearance {gap:.3g} m)" if pairs else
                   f"{kind}: of {candidates} Sobol poses (seed {seed}) inside the limits less {amplitude + limit_margin:g} rad "
                   f"(no contacts possible); the pair at most {max_travel:g} rad apart with {rule}")
            return OperatingPoints(pts, torques, gap, how)
    raise ConfigError(f"operating points: no two of the {int(ok.sum())} contact-free poses within {max_travel} rad of each other "
                     "qualify with a contact-free way between them")

