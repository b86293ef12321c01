"""MuJoCo's C ``mj_step`` as an address, for compiled loops that step a plant without Python between
the samples (the continual-learning probes' frozen rollouts, :mod:`lhl_mujoco.runs.probes`).

:func:`mj_step_address` is the address of ``mj_step`` in the very library the ``mujoco`` bindings
use (checked: the library's ``mjcb_control`` follows :func:`mujoco.set_mjcb_control`), or None where
that cannot be established (then callers keep the Python loop).  :func:`native_ready` says whether
the raw step may be called now: no MuJoCo callback of any kind is installed, so the step runs no
Python and raises nothing that the bindings would have had to catch.
"""
from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco

__all__ = ["mj_step_address", "native_ready"]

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
    lib = _library()
    if lib is None or not _same_instance(lib):
        return None  # pragma: no cover - the Python loop then runs
    return int(ctypes.cast(lib.mj_step, ctypes.c_void_p).value)


def native_ready() -> bool:
    """Whether a compiled loop may call ``mj_step`` itself now: its address is known and no MuJoCo
    callback (control, passive, sensor, actuator, time, contact filter) is installed.

    Returns
    -------
    bool
    """
    return mj_step_address() is not None and all(get() is None for get in _GETTERS)
