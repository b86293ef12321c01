"""MJCF models: where the packaged arms live, how a model is compiled and checked, and g(x) from
MuJoCo's mass matrix for any fully actuated model."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from lhl_mujoco.core.checks import check_vector

__all__ = ["MODELS_DIR", "ARM_XML", "INTEGRATORS", "MAX_VALUE", "load_model", "check_model", "is_paper_arm",
           "mujoco_input_matrix"]

#: The packaged MJCF models (``models/`` in a checkout, ``lhl_mujoco/models`` in a wheel).
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
if not MODELS_DIR.is_dir():  # source checkout: models/ lives at the top level
    MODELS_DIR = Path(__file__).resolve().parent.parent.parent / "models"
#: The paper's two-link arm of eqs (38)-(40).
ARM_XML = MODELS_DIR / "two_link_arm.xml"

#: MuJoCo integrators by name (``MujocoPlant(integrator=...)``).
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_INTEGRATOR_NAMES = {int(v): k for k, v in INTEGRATORS.items()}

#: Beyond this magnitude MuJoCo declares qpos/qvel/qacc/ctrl "bad" (mjMAXVAL).
MAX_VALUE = float(mujoco.mjMAXVAL)


def load_model(path) -> mujoco.MjModel:
    """Compile an MJCF file.

    Parameters
    ----------
    path : str or os.PathLike
        The MJCF file.

    Returns
    -------
    mujoco.MjModel

    Raises
    ------
    FileNotFoundError, ValueError
        A missing file, or one MuJoCo cannot parse or compile; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"MJCF model file not found: {path}")
    if mujoco.get_mjcb_control() is not None:  # MuJoCo would fail with "Python exception raised"
        raise RuntimeError(f"cannot compile {path} while a MuJoCo control callback is installed; compile before `controlled_by`")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo reports parse and compile errors as ValueError
        raise ValueError(f"cannot load MJCF model {path}: {exc}") from exc


def check_model(model: mujoco.MjModel, expect_joints: int | None = None, name: str = "model") -> None:
    """Require a fully actuated chain of hinge/slide joints (nq == nv == nu).

    Parameters
    ----------
    model : mujoco.MjModel
        The model to check.
    expect_joints : int, optional
        Also require exactly that many joints (the paper arm: 2).
    name : str
        How the error message names the model.

    Raises
    ------
    ValueError
        Naming the first joint or count that fails.
    """
    joint_ok = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(model.njnt):
        if int(model.jnt_type[j]) not in joint_ok:
            jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
            kind = mujoco.mjtJoint(int(model.jnt_type[j])).name.removeprefix("mjJNT_").lower()
            raise ValueError(f"{name}: joint {jname!r} is a {kind} joint; only hinge and slide joints are supported")
    if model.nq != model.nv:
        raise ValueError(f"{name}: nq={model.nq} != nv={model.nv}; the state [qpos, qvel] needs nq == nv")
    if model.nv == 0:
        raise ValueError(f"{name}: model has no degrees of freedom")
    if model.nu != model.nv:
        raise ValueError(
            f"{name}: model is not fully actuated: {model.nu} actuator(s) for {model.nv} degree(s) of freedom (need nu == nv)"
        )
    if expect_joints is not None and model.njnt != expect_joints:
        raise ValueError(f"{name}: expected {expect_joints} joints, got {model.njnt}")


def _check_actuators_affine(model: mujoco.MjModel) -> None:
    for i in range(model.nu):
        aname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"#{i}"
        if int(model.actuator_dyntype[i]) != int(mujoco.mjtDyn.mjDYN_NONE):
            raise ValueError(f"actuator {aname!r} has activation dynamics; g(x) needs force = gain * ctrl (dyntype none)")
        if int(model.actuator_gaintype[i]) != int(mujoco.mjtGain.mjGAIN_FIXED):
            raise ValueError(f"actuator {aname!r} has a state-dependent gain; g(x) needs a fixed gain")


def mujoco_input_matrix(model: mujoco.MjModel, data: mujoco.MjData | None, x, dt: float) -> np.ndarray:
    """g(x) = [dt^2 M^-1 B; dt M^-1 B] (shape (2 nv, nu)) for any fully actuated MJCF, from MuJoCo.

    ``data`` is scratch: its qpos/qvel are overwritten (None: a fresh MjData).  B = moment^T
    diag(gain) maps ctrl to joint torques (it carries the actuator gear).  Only position
    stages run (``mj_fwdPosition``), so no control callback fires and the call is safe from
    inside one.  Control clamping (ctrlrange/forcerange) is ignored: g is the unclamped slope.

    Parameters
    ----------
    model : mujoco.MjModel
        A fully actuated model with nq == nv and affine actuators.
    data : mujoco.MjData or None
        Scratch data.
    x : array_like, shape (2 nv,)
        The state [qpos, qvel].
    dt : float
        Sampling period, s.

    Returns
    -------
    numpy.ndarray, shape (2 nv, nu)
    """
    if model.nq != model.nv:
        raise ValueError(f"mujoco_input_matrix needs nq == nv, got nq={model.nq}, nv={model.nv}")
    _check_actuators_affine(model)
    nv, nu = model.nv, model.nu
    x = check_vector(x, 2 * nv, "state")
    if data is None:
        data = mujoco.MjData(model)
    data.qpos[:] = x[:nv]
    data.qvel[:] = x[nv:]
    mujoco.mj_fwdPosition(model, data)  # kinematics, M, its factorisation, actuator moments
    moment = np.zeros((nu, nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    Bt = np.ascontiguousarray(moment * model.actuator_gainprm[:, :1])  # rows: dqfrc/dctrl_i
    MinvB_t = np.zeros((nu, nv))
    mujoco.mj_solveM(model, data, MinvB_t, Bt)  # rows of (M^-1 B)^T (M is symmetric)
    MinvB = MinvB_t.T
    return np.vstack([dt * dt * MinvB, dt * MinvB])


def is_paper_arm(path) -> bool:
    """Whether ``path`` is the packaged paper arm (models/two_link_arm.xml)."""
    try:
        return Path(path).resolve() == Path(ARM_XML).resolve()
    except OSError:
        return False
