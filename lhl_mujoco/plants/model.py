"""MJCF models: where the packaged arms live, how a model is named, compiled and checked, and g(x)
from MuJoCo's mass matrix for any fully actuated model.

A model is given as a path, as a name (:data:`MODEL_NAMES`: the packaged arms and ``"jaco"``, the
Kinova Jaco that ships inside dm_control), or as ``package://PKG/PATH``, a file inside an installed
Python package.  Named and packaged models are read where they are installed, so their meshes
resolve without copying.

A model with joints but no actuators is made controllable when it is compiled
(:func:`compile_model`): MuJoCo's model editing API (``mujoco.MjSpec``) adds one unlimited torque
motor to every hinge and slide joint and sets the 10 ms RK4 step; the file itself is never
changed, and :func:`compile_model` says what was changed.
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import mujoco
import numpy as np

from lhl_mujoco.core.checks import check_vector
from lhl_mujoco.core.problem import DT
from lhl_mujoco.errors import ModelError, StateError

__all__ = ["MODELS_DIR", "ARM_XML", "MODEL_NAMES", "INTEGRATORS", "MAX_VALUE", "MAX_SUBSTEPS", "resolve_model", "compile_model",
           "load_model", "check_model", "contact_pairs", "joint_name", "is_paper_arm", "mujoco_input_matrix"]

#: The packaged MJCF models (``models/`` in a checkout, ``lhl_mujoco/models`` in a wheel).
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
if not MODELS_DIR.is_dir():  # source checkout: models/ lives at the top level
    MODELS_DIR = Path(__file__).resolve().parent.parent.parent / "models"
#: The paper's two-link arm of eqs (38)-(40).
ARM_XML = MODELS_DIR / "two_link_arm.xml"

#: Models known by name: the packaged arms, and robots that ship inside installed packages
#: (``package://PKG/PATH``: a file inside the installed Python package PKG).
MODEL_NAMES = {
    "paper": "two_link_arm.xml",
    "two_link_arm": "two_link_arm.xml",
    "three_link_arm": "three_link_arm.xml",
    "two_link_arm_heavy_tip": "two_link_arm_heavy_tip.xml",
    "jaco": "package://dm_control/third_party/kinova/jaco_arm.xml",  # Kinova Jaco arm, 6 hinges, no actuators
}
PACKAGE_PREFIX = "package://"
#: More MuJoCo steps than this per 10 ms sample is refused (option timestep below dt / MAX_SUBSTEPS).
MAX_SUBSTEPS = 1000
#: The step :func:`compile_model` gives a model it adds motors to: one RK4 step per 10 ms sample.
ACTUATED_TIMESTEP = DT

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


def _names_text() -> str:
    return ", ".join(MODEL_NAMES)


def _package_file(text: str) -> Path:
    rest = text[len(PACKAGE_PREFIX):]
    pkg, _, inner = rest.partition("/")
    if not pkg or not inner:
        raise FileNotFoundError(f"MJCF model {text!r}: write package://PACKAGE/PATH/TO/MODEL.xml")
    try:
        spec = importlib.util.find_spec(pkg)
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f"MJCF model {text!r}: no installed Python package {pkg!r}")
    path = Path(list(spec.submodule_search_locations)[0]) / inner
    if not path.is_file():
        raise FileNotFoundError(f"MJCF model file not found: {path} (from {text!r}: the package {pkg!r} is installed, the file is not in it)")
    return path


def resolve_model(model, base=None) -> Path:
    """The MJCF file a model name, ``package://`` path or file path stands for.

    Parameters
    ----------
    model : str or os.PathLike
        A name of :data:`MODEL_NAMES` (``"jaco"``), ``package://PKG/PATH`` (a file inside an
        installed Python package, e.g. ``package://dm_control/third_party/kinova/jaco_arm.xml``), or
        a path.  '' or None: the paper's arm.
    base : str or os.PathLike, optional
        The folder a relative path is read from (a scenario's folder); default the working directory.

    Returns
    -------
    pathlib.Path
        An absolute path to an existing file.

    Raises
    ------
    FileNotFoundError
        One line naming the file looked for, and where a relative path was resolved from.
    """
    if model is None or (isinstance(model, str) and not model):
        return ARM_XML.resolve()
    text = str(model)
    if text in MODEL_NAMES:
        target = MODEL_NAMES[text]
        return _package_file(target) if target.startswith(PACKAGE_PREFIX) else (MODELS_DIR / target).resolve()
    if text.startswith(PACKAGE_PREFIX):
        return _package_file(text)
    path = Path(text).expanduser()
    if not path.is_absolute():
        folder = Path(base) if base is not None else Path.cwd()
        path = folder / path
        if not path.is_file():
            where = f"relative to the scenario file's folder {folder}" if base is not None else f"relative to the working directory {folder}"
            raise FileNotFoundError(f"MJCF model file not found: {path.resolve()} ({text!r} is read {where}; "
                                    f"or name one of {_names_text()}, or package://PKG/PATH)")
    if not path.is_file():
        raise FileNotFoundError(f"MJCF model file not found: {path}" + ("" if path.suffix else f" (model names: {_names_text()})"))
    return path.resolve()


def _joint_label(j, index: int) -> str:
    return j.name or f"#{index}"


def _actuate(spec: mujoco.MjSpec) -> tuple:
    """Add an unlimited torque motor (gear 1) to every hinge/slide joint of ``spec`` and set the
    10 ms RK4 step; free and ball joints get none (:func:`check_model` then names them).  Returns
    what changed, one phrase per change."""
    hinge_slide = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
    taken = {a.name for a in spec.actuators}
    added = []
    for i, j in enumerate(spec.joints):
        if j.type not in hinge_slide:
            continue
        if not j.name:  # the motor targets the joint by name
            j.name = f"joint{i}"
        name = f"{j.name}_motor"
        while name in taken:
            name += "_"
        taken.add(name)
        spec.add_actuator(name=name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0],
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE, forcelimited=mujoco.mjtLimited.mjLIMITED_FALSE)
        added.append(j.name)
    if not added:
        return ()
    changes = [f"added {len(added)} torque motor{'s' if len(added) > 1 else ''} (gear 1, unlimited) on " + ", ".join(added)]
    if spec.option.timestep != ACTUATED_TIMESTEP:
        changes.append(f"timestep {spec.option.timestep:g} -> {ACTUATED_TIMESTEP:g} s")
        spec.option.timestep = ACTUATED_TIMESTEP
    rk4 = mujoco.mjtIntegrator.mjINT_RK4
    if int(spec.option.integrator) != int(rk4):
        changes.append(f"integrator {_INTEGRATOR_NAMES.get(int(spec.option.integrator), spec.option.integrator)} -> rk4")
        spec.option.integrator = rk4
    return tuple(changes)


def compile_model(path, base=None) -> tuple[mujoco.MjModel, tuple]:
    """Compile an MJCF model; one with joints but no actuators gets a torque motor on every joint.

    The file is compiled as it is when it has an actuator.  When it has none, it is read into a
    ``mujoco.MjSpec`` (MuJoCo's model editing API), one unlimited torque motor (gear 1) is added to
    every hinge and slide joint, and the step is set to one RK4 step per 10 ms sample; meshes and
    includes resolve from the file's own folder, and the file is not changed.

    Parameters
    ----------
    path : str or os.PathLike
        A model name, ``package://PKG/PATH`` or a path (:func:`resolve_model`).
    base : str or os.PathLike, optional
        The folder a relative path is read from.

    Returns
    -------
    model : mujoco.MjModel
    changes : tuple of str
        What was changed (empty when nothing was), e.g. ``("added 6 torque motors ...",
        "timestep 0.002 -> 0.01 s", "integrator euler -> rk4")``.

    Raises
    ------
    FileNotFoundError, ModelError
        A missing file, or one MuJoCo cannot parse or compile; the message names the file.
    """
    path = resolve_model(path, base)
    if mujoco.get_mjcb_control() is not None:  # MuJoCo would fail with "Python exception raised"
        raise StateError(f"cannot compile {path} while a MuJoCo control callback is installed; compile before `controlled_by`")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
        if model.nu or not model.njnt:
            return model, ()
        spec = mujoco.MjSpec.from_file(str(path))
        changes = _actuate(spec)
        return spec.compile(), changes
    except ValueError as exc:  # MuJoCo reports parse and compile errors as ValueError
        raise ModelError(f"cannot load MJCF model {path}: {exc}") from exc


def load_model(path) -> mujoco.MjModel:
    """Compile an MJCF model (a name, ``package://PKG/PATH`` or a path), with a torque motor added
    to every joint of a model that has no actuator (:func:`compile_model`).

    Parameters
    ----------
    path : str or os.PathLike
        The MJCF model.

    Returns
    -------
    mujoco.MjModel

    Raises
    ------
    FileNotFoundError, ModelError
        A missing file, or one MuJoCo cannot parse or compile; the message names the file.
    """
    return compile_model(path)[0]


def joint_name(model: mujoco.MjModel, j: int) -> str:
    """Joint ``j``'s name, or ``#j`` when it has none.

    Parameters
    ----------
    model : mujoco.MjModel
    j : int
        The joint's id.

    Returns
    -------
    str
    """
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"


def _dof_joint(model: mujoco.MjModel, dof: int) -> str:
    return joint_name(model, int(model.dof_jntid[dof]))


def _actuator_name(model: mujoco.MjModel, i: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"#{i}"


def _check_drive(model: mujoco.MjModel, name: str) -> None:
    """Every degree of freedom driven by exactly one actuator (joint transmissions), or an actuator
    moment matrix of full rank at qpos0 (other transmissions)."""
    data = mujoco.MjData(model)
    mujoco.mj_fwdPosition(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind)
    joint_trn = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
    if all(int(t) in joint_trn for t in model.actuator_trntype):
        drivers = [[i for i in range(model.nu) if moment[i, d] != 0] for d in range(model.nv)]
        doubled = [(d, a) for d, a in enumerate(drivers) if len(a) > 1]
        missing = [d for d, a in enumerate(drivers) if not a]
        parts = [f"joint {_dof_joint(model, d)!r} is driven by {len(a)} actuators ({', '.join(_actuator_name(model, i) for i in a)})"
                 for d, a in doubled[:1]]
        if missing:
            names = ", ".join(repr(_dof_joint(model, d)) for d in missing[:3]) + (" ..." if len(missing) > 3 else "")
            parts.append(f"joint{'s' if len(missing) > 1 else ''} {names} {'have' if len(missing) > 1 else 'has'} no actuator")
        if parts:
            raise ModelError(f"{name}: {' and '.join(parts)}; every joint needs exactly one actuator (fully actuated)")
        return
    if model.nu >= model.nv and np.linalg.matrix_rank(moment) == model.nv:
        return
    _, _, vt = np.linalg.svd(moment)
    d = int(np.argmax(np.abs(vt[-1])))
    raise ModelError(f"{name}: the actuators cannot drive joint {_dof_joint(model, d)!r} independently (the actuator moment "
                     "matrix at qpos0 is rank deficient); every joint needs its own actuator")


def check_model(model: mujoco.MjModel, expect_joints: int | None = None, name: str = "model", dt: float = DT) -> None:
    """Require a fully actuated chain of hinge/slide joints that MuJoCo can step at ``dt``.

    Checked, in this order, each failure one line naming the joint, actuator or option: only hinge
    and slide joints (nq == nv > 0); a positive, finite ``option timestep`` that divides ``dt`` in at
    most :data:`MAX_SUBSTEPS` steps; actuators whose force is gain * ctrl (no activation dynamics, a
    fixed gain); every joint driven by exactly one actuator (nu == nv).

    Parameters
    ----------
    model : mujoco.MjModel
        The model to check.
    expect_joints : int, optional
        Also require exactly that many joints (the paper arm: 2).
    name : str
        How the error message names the model.
    dt : float
        The sample time the model is stepped at, s.

    Raises
    ------
    ModelError
        Naming the first joint, actuator or option that fails.
    """
    joint_ok = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(model.njnt):
        if int(model.jnt_type[j]) not in joint_ok:
            kind = mujoco.mjtJoint(int(model.jnt_type[j])).name.removeprefix("mjJNT_").lower()
            raise ModelError(f"{name}: joint {joint_name(model, j)!r} is a {kind} joint; only hinge and slide joints are supported")
    if model.nq != model.nv:
        raise ModelError(f"{name}: nq={model.nq} != nv={model.nv}; the state [qpos, qvel] needs nq == nv")
    if model.nv == 0:
        raise ModelError(f"{name}: model has no degrees of freedom")
    ts = float(model.opt.timestep)
    if not (math.isfinite(ts) and ts > 0):
        raise ModelError(f"{name}: option timestep must be a positive number of seconds, got {ts:g}")
    ratio = dt / ts
    if ratio > MAX_SUBSTEPS + 0.5:
        raise ModelError(f"{name}: option timestep {ts:g} s would take {ratio:.3g} MuJoCo steps per {dt:g} s sample "
                         f"(at most {MAX_SUBSTEPS}): use a timestep of at least {dt / MAX_SUBSTEPS:g} s")
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise ModelError(f"{name}: sample time dt={dt:g} is not an integer multiple of the model timestep {ts:g} (option timestep)")
    if model.nu == 0:
        raise ModelError(f"{name}: model has no actuators")
    _check_actuators_affine(model, name)
    _check_drive(model, name)
    if model.nu != model.nv:
        raise ModelError(
            f"{name}: model is not fully actuated: {model.nu} actuator(s) for {model.nv} degree(s) of freedom (need nu == nv)"
        )
    if expect_joints is not None and model.njnt != expect_joints:
        raise ModelError(f"{name}: expected {expect_joints} joints, got {model.njnt}")


def contact_pairs(model: mujoco.MjModel) -> list:
    """The geom pairs MuJoCo may put in contact, by name: the explicit ``<pair>``s, and every two
    geoms of bodies that are neither the same nor parent and child, whose contype / conaffinity
    match and that no ``<exclude>`` removes; empty when contact is disabled.

    Parameters
    ----------
    model : mujoco.MjModel

    Returns
    -------
    list of (str, str)
    """
    if model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT):
        return []
    def gname(i):
        return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or f"#{i}"
    out = [(gname(int(a)), gname(int(b))) for a, b in zip(model.pair_geom1, model.pair_geom2)]
    weld, parent = model.body_weldid, model.body_parentid
    excluded = {(int(sig) >> 16, int(sig) & 0xFFFF) for sig in model.exclude_signature}
    filterparent = not (model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT))
    for i in range(model.ngeom):
        for j in range(i + 1, model.ngeom):
            bi, bj = int(model.geom_bodyid[i]), int(model.geom_bodyid[j])
            wi, wj = int(weld[bi]), int(weld[bj])
            if wi == wj:  # one rigid body: never in contact
                continue
            if filterparent and wi and wj and (int(weld[parent[wi]]) == wj or int(weld[parent[wj]]) == wi):
                continue
            if (bi, bj) in excluded or (bj, bi) in excluded:
                continue
            if (model.geom_contype[i] & model.geom_conaffinity[j]) or (model.geom_contype[j] & model.geom_conaffinity[i]):
                out.append((gname(i), gname(j)))
    return out


def _check_actuators_affine(model: mujoco.MjModel, name: str = "") -> None:
    where = f"{name}: " if name else ""
    none, fixed = int(mujoco.mjtDyn.mjDYN_NONE), int(mujoco.mjtGain.mjGAIN_FIXED)
    if all(int(d) == none for d in model.actuator_dyntype) and all(int(g) == fixed for g in model.actuator_gaintype):
        return  # the per-sample case (mujoco_input_matrix): no names looked up
    for i in range(model.nu):
        aname = _actuator_name(model, i)
        if int(model.actuator_dyntype[i]) != none:
            raise ModelError(f"{where}actuator {aname!r} has activation dynamics; g(x) needs force = gain * ctrl (dyntype none)")
        if int(model.actuator_gaintype[i]) != fixed:
            raise ModelError(f"{where}actuator {aname!r} has a state-dependent gain; g(x) needs a fixed gain")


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
        raise ModelError(f"mujoco_input_matrix needs nq == nv, got nq={model.nq}, nv={model.nv}")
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
    """Whether ``path`` is the packaged paper arm (models/two_link_arm.xml).

    Parameters
    ----------
    path : str or path-like
        A path or a packaged model name.

    Returns
    -------
    bool
    """
    try:
        target = MODEL_NAMES.get(str(path), path)
        if target == MODEL_NAMES.get("paper"):
            target = ARM_XML
        return Path(target).resolve() == Path(ARM_XML).resolve()
    except OSError:
        return False
