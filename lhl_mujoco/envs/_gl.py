"""Import dm_control with its EGL context deferred to its first render.

dm_control picks its OpenGL backend when first imported and, for ``MUJOCO_GL=egl``, opens an EGL
display at once.  On Mesa that loads llvmpipe and its LLVM, and a later ``import triton`` (which
torch, and so stable-baselines3, imports) loads triton's own LLVM beside it and dies with a
segmentation fault: ``python -c "import lhl_mujoco.envs; import triton"`` exited 139 (issue 20;
``import triton`` first, or ``MUJOCO_GL=osmesa``, did not).  Nothing in :mod:`lhl_mujoco.envs`
renders through dm_control (the Gymnasium renderer is MuJoCo's own ``mujoco.Renderer``), so
dm_control is imported here with no renderer, then given back its EGL backend as a factory that
opens the display when a dm_control physics first renders (``physics.render()`` still works).

:mod:`lhl_mujoco.envs` imports this module before :mod:`~lhl_mujoco.envs.dmc`.  Where
dm_control was imported before lhl_mujoco, its own choice stands.
"""
from __future__ import annotations

import os
import sys

import mujoco  # noqa: F401 - MuJoCo reads MUJOCO_GL when first imported: before it is changed below

__all__ = ["deferred"]

#: Whether dm_control's EGL context is deferred (dm_control was first imported here, with MUJOCO_GL=egl).
deferred = False

if "dm_control._render" not in sys.modules and os.environ.get("MUJOCO_GL") == "egl":
    os.environ["MUJOCO_GL"] = "disable"
    try:
        from dm_control import _render
    finally:
        os.environ["MUJOCO_GL"] = "egl"

    def _egl_renderer(*args, **kwargs):
        """dm_control's EGL context class, imported (and its display opened) on first use."""
        _render.Renderer = _render._import_egl()
        return _render.Renderer(*args, **kwargs)

    _render.BACKEND = "egl"
    _render.Renderer = _egl_renderer
    deferred = True
