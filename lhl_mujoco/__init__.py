"""lhl-mujoco: lifelong hybrid learning optimal adaptive tracking (LHL-OAT) on MuJoCo arms."""
from __future__ import annotations

import os as _os

# Off-screen rendering: EGL unless the user chose otherwise.  Must precede `import mujoco`.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

from pathlib import Path as _Path

MODELS_DIR = _Path(__file__).resolve().parent / "models"
if not MODELS_DIR.is_dir():  # source checkout: models/ lives at the top level
    MODELS_DIR = _Path(__file__).resolve().parent.parent / "models"
ARM_XML = MODELS_DIR / "two_link_arm.xml"

__all__ = ["__version__", "MODELS_DIR", "ARM_XML"]
