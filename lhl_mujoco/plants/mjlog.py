"""MuJoCo's warnings and fatal errors during a rollout: kept with the run, never in the user's cwd.

MuJoCo reports through two global handlers. Left unset, a warning is printed and appended to
``MUJOCO_LOG.TXT`` in the current directory, and a fatal error (an arena too small for the
contacts, ``mj_stackAlloc: out of memory``) is printed, logged there too, and ends the process
with ``exit(1)``.  The Python bindings turn a fatal error inside *their* calls into
``mujoco.FatalError``, but the compiled loops (:mod:`lhl_mujoco.backends.numba_loop`,
:mod:`lhl_mujoco.backends.numba_rollout`) call ``mj_step`` directly, where only the global
handler sees it.

* :func:`capture_warnings`: a rollout's warnings are collected (count and the first messages,
  for ``record.meta["mujoco_warnings"]``) instead of logged; the handler before is put back.
* :func:`fatal_errors`: while a compiled loop runs, a fatal error writes one line to stderr,
  calls the ``last_words`` hooks (a pool's worker sends the message to its parent, which reruns
  the item on the Python route; :mod:`lhl_mujoco.runs.executor`), and ends the process with
  :data:`FATAL_EXIT`.  The handler cannot return: MuJoCo would go on with a failed allocation.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys

import mujoco

from lhl_mujoco.plants.native import _checked_library

__all__ = ["FATAL_EXIT", "MujocoWarnings", "capture_warnings", "fatal_errors", "last_words"]

#: The exit status of a process that a MuJoCo fatal error inside compiled code ended.
FATAL_EXIT = 86
#: Warning messages kept per rollout (every one is counted).
KEEP = 5

_ERROR_FN = ctypes.CFUNCTYPE(None, ctypes.c_char_p)
_hooks: list = []


class MujocoWarnings:
    """The warnings MuJoCo gave while :func:`capture_warnings` was active.

    Attributes
    ----------
    count : int
        How many.
    first : list of str
        The first :data:`KEEP` messages.
    """

    def __init__(self):
        self.count = 0
        self.first: list[str] = []

    def __call__(self, msg: str) -> None:
        self.count += 1
        if len(self.first) < KEEP:
            self.first.append(str(msg).strip())

    def meta(self) -> dict | None:
        """``{"count", "first"}``, or None when there was none."""
        return {"count": self.count, "first": list(self.first)} if self.count else None


@contextlib.contextmanager
def capture_warnings():
    """Collect MuJoCo's warnings in a :class:`MujocoWarnings` (yielded) instead of printing them
    and appending them to ``MUJOCO_LOG.TXT``; the handler set before is restored on exit."""
    sink = MujocoWarnings()
    before = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(sink)
    try:
        yield sink
    finally:
        mujoco.set_mju_user_warning(before)


@contextlib.contextmanager
def last_words(hook):
    """Register ``hook(message)``, called with a fatal error's message before the process ends
    (:func:`fatal_errors`), while the block runs.

    Parameters
    ----------
    hook : callable
        Must not raise; it runs inside MuJoCo's error handler.  It is this process's own: a
        process forked inside the block does not call it.
    """
    entry = (os.getpid(), hook)
    _hooks.append(entry)
    try:
        yield
    finally:
        _hooks.remove(entry)


def _on_fatal(raw: bytes) -> None:
    msg = (raw or b"").decode(errors="replace").strip()
    with contextlib.suppress(BaseException):
        first = msg.splitlines()[0] if msg else "(no message)"
        print(f"lhl-mujoco: error: MuJoCo fatal error inside the compiled loop: {first}", file=sys.stderr, flush=True)
    pid = os.getpid()
    for owner, hook in list(_hooks):
        if owner == pid:
            with contextlib.suppress(BaseException):
                hook(msg)
    os._exit(FATAL_EXIT)


_HANDLER = _ERROR_FN(_on_fatal)


@contextlib.contextmanager
def fatal_errors():
    """While the block runs, a MuJoCo fatal error outside the bindings' own calls (in compiled
    code) ends the process through the ``last_words`` hooks and :data:`FATAL_EXIT` instead of
    MuJoCo's ``exit(1)`` and log file.  Errors in the bindings' calls still raise
    ``mujoco.FatalError``.  Where the library's handler cannot be reached, nothing changes."""
    lib = _checked_library()
    if lib is None:  # pragma: no cover - no shared library beside the bindings
        yield
        return
    ptr = ctypes.c_void_p.in_dll(lib, "mju_user_error")
    before = ptr.value
    ptr.value = ctypes.cast(_HANDLER, ctypes.c_void_p).value
    try:
        yield
    finally:
        ptr.value = before
