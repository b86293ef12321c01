"""MuJoCo's C ``mj_step`` as an address, for compiled loops that step a plant without Python between
the samples (the continual-learning probes' frozen rollouts, :mod:`lhl_mujoco.runs.probes`).

:func:`mj_step_address` is the address of ``mj_step`` in the very library the ``mujoco`` bindings
use (checked: the library's ``mjcb_control`` follows :func:`mujoco.set_mjcb_control`), or None where
that cannot be established (then callers keep the Python loop).  :func:`native_ready` says whether
the raw step may be called now: no MuJoCo callback of any kind is installed, so the step runs no
Python and raises nothing that the bindings would have had to catch.
"""
from __future__ import annotations

import contextlib
import ctypes
import functools
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["COMPILED_STEP", "mj_address", "mj_step_address", "native_ready", "python_route"]

#: Whether compiled loops may step MuJoCo themselves; False (:func:`python_route`): every
#: ``mj_step`` goes through the bindings.
COMPILED_STEP = True

_GETTERS = tuple(getattr(mujoco, n) for n in dir(mujoco) if n.startswith("get_mjcb_"))


def _library() -> ctypes.CDLL | None:
    folder = Path(mujoco.__file__).parent
    names = sorted(folder.glob(f"libmujoco.so.{mujoco.__version__}")) + sorted(folder.glob("libmujoco*.so*")) \
        + sorted(folder.glob("libmujoco*.dylib")) + sorted(folder.glob("mujoco.dll"))
    for path in names:
        try:
            return ctypes.CDLL(str(path))
        except OSError:  # pragma: no cover - an unloadable file: try the next
            continue
    return None  # pragma: no cover - a build without a shared library beside the bindings


def _same_instance(lib: ctypes.CDLL) -> bool:
    """Whether ``lib`` is the library instance the bindings call (its global control callback is theirs)."""
    try:
        cb = ctypes.c_void_p.in_dll(lib, "mjcb_control")
    except ValueError:  # pragma: no cover - no such symbol
        return False
    if mujoco.get_mjcb_control() is not None:
        return cb.value is not None
    mujoco.set_mjcb_control(lambda m, d: None)
    try:
        seen = cb.value is not None
    finally:
        mujoco.set_mjcb_control(None)
    return seen and cb.value is None


@functools.cache
def mj_step_address() -> int | None:
    """The address of ``mj_step(const mjModel*, mjData*)`` in the bindings' own libmujoco, or None.

    Returns
    -------
    int or None
    """
    return mj_address("mj_step")


@functools.cache
def _checked_library() -> ctypes.CDLL | None:
    lib = _library()
    if lib is None or not _same_instance(lib):
        return None  # pragma: no cover - the Python loop then runs
    return lib


def mj_address(name: str) -> int | None:
    """The address of MuJoCo's C function ``name`` (e.g. ``'mj_getState'``) in the bindings' own
    libmujoco, or None where that library cannot be established or has no such function.

    Parameters
    ----------
    name : str
        A function of MuJoCo's C API.

    Returns
    -------
    int or None
    """
    lib = _checked_library()
    if lib is None:
        return None  # pragma: no cover - the Python loop then runs
    try:
        return int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)
    except AttributeError:  # pragma: no cover - a MuJoCo without it
        return None


def native_ready() -> bool:
    """Whether a compiled loop may call ``mj_step`` itself now: its address is known and no MuJoCo
    callback (control, passive, sensor, actuator, time, contact filter) is installed.

    Returns
    -------
    bool
    """
    return COMPILED_STEP and mj_step_address() is not None and all(get() is None for get in _GETTERS)


@contextlib.contextmanager
def python_route():
    """Inside the block no compiled loop steps MuJoCo (:func:`native_ready` is False): every
    rollout and probe runs sample by sample in Python, the same record up to rounding, and a
    MuJoCo fatal error is raised by the bindings as ``mujoco.FatalError`` (which a rollout records
    as its divergence) instead of ending the process (:mod:`lhl_mujoco.plants.mjlog`)."""
    global COMPILED_STEP
    before, COMPILED_STEP = COMPILED_STEP, False
    try:
        yield
    finally:
        COMPILED_STEP = before


def loop_handles(plant, controller=None) -> tuple[dict | None, str]:
    """What :class:`lhl_mujoco.backends.numba_loop.NativeLoop` needs to run ``controller`` on ``plant``
    as one compiled loop, or (None, the one-line reason it cannot).

    Parameters
    ----------
    plant : Plant
        The plant of the closed loop.
    controller : LHLController, optional
        Its controller (its ``input_matrix`` decides how g(x) is computed); None: a policy that needs no g(x).

    Returns
    -------
    tuple of (dict or None, str)
        The handles and '' , or None and why not.
    """
    cls = type(plant)
    if (cls.__module__, cls.__qualname__) != ("lhl_mujoco.plants.plant", "MujocoPlant"):  # plant.py imports this module
        return None, f"the plant is a {cls.__name__}, not lhl-mujoco's MujocoPlant"
    native = plant.native()
    names = ("mj_getState", "mj_setState", "mj_fwdPosition", "mj_solveM")
    extra = [mj_address(n) for n in names]
    if native is None or any(a is None for a in extra):
        return None, "MuJoCo's C functions are not reachable from compiled code here"  # pragma: no cover
    g_dt = getattr(controller, "_g_dt", 0.0)
    im = getattr(controller, "input_matrix", None)
    plant_g = getattr(im, "__self__", None) is plant and getattr(im, "__func__", None) is cls.input_matrix
    if g_dt > 0.0 or controller is None:
        g_mujoco = False
    elif plant_g and plant.g_source == "mujoco":
        g_mujoco = True
    else:
        return None, "g(x) is computed in Python (not the paper arm's, nor this plant's MuJoCo g_source)"
    qpos, qvel, ctrl, warn, bad, clip, lo, hi, substeps, fn, model, data = native
    s = plant._scratch
    m = plant.model
    handles = dict(qpos=qpos, qvel=qvel, ctrl=ctrl, warn=warn, bad=bad, clip=bool(clip), lo=lo, hi=hi, substeps=int(substeps),
                   fns=np.array([int(fn)] + extra, np.uint64), model=model, data=data, saved=plant._saved,
                   spec=int(plant._spec_int), g_mujoco=g_mujoco, scratch=np.uint64(s._address), s_qpos=s.qpos, s_qvel=s.qvel,
                   moment=s.actuator_moment, rownnz=s.moment_rownnz, rowadr=s.moment_rowadr, colind=s.moment_colind,
                   gain=np.ascontiguousarray(m.actuator_gainprm[:, 0], float), Bt=np.zeros((m.nu, m.nv)),
                   MinvBt=np.zeros((m.nu, m.nv)), dt=float(plant.dt), plant=plant)
    return handles, ""
