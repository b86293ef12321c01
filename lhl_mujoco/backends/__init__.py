"""Controller backends: who runs :meth:`LHLController.act` / :meth:`LHLController.learn`.

* ``numpy``  the reference step in :mod:`lhl_mujoco.core.controller`: every option, readable;
* ``numba``  the compiled step of :mod:`lhl_mujoco.backends.numba_step`: the same arithmetic up to
  rounding (tests/backends/test_fast.py), the default for runs (RunSpec, CLI, studies, scenarios).

The contract: a backend's step object reads and writes the controller's
:class:`~lhl_mujoco.core.controller.ControllerState` (``controller.state``) through its public
attributes and is handed act() / learn() by ``controller.attach_step``.  What a backend does not
cover is declared by its module's ``unsupported(config) -> list[str]`` (the one place); for such a
configuration :func:`attach` keeps the numpy step and warns once, naming the options.  The backend
is a run option: it is not part of the (science) ControllerConfig, and ``controller.backend`` says
which one actually runs (recorded in ``Record.meta['backend']``).
"""
from __future__ import annotations

import warnings

from lhl_mujoco.backends import numba_step

#: name -> module with ``unsupported(config)`` and ``FastStep(controller)``; None: the numpy reference
BACKENDS = {"numpy": None, "numba": numba_step}
DEFAULT_BACKEND = "numba"
_WARNED: set = set()

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "attach", "check_backend", "unsupported"]


def check_backend(name: str) -> str:
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}")
    return name


def unsupported(name: str, config) -> list[str]:
    """The options of ``config`` that backend ``name`` does not cover (empty: all covered)."""
    mod = BACKENDS[check_backend(name)]
    return [] if mod is None else mod.unsupported(config)


def attach(controller, name: str = DEFAULT_BACKEND):
    """Let backend ``name`` run ``controller``'s act() / learn() from its current state on; where it
    does not cover the configuration, the numpy step stays (one RuntimeWarning per reason).
    Returns the controller; ``controller.backend`` is the backend that runs."""
    why = unsupported(name, controller.config)
    if name == "numpy" or why:
        if why:
            key = (name, tuple(why))
            if key not in _WARNED:
                _WARNED.add(key)
                warnings.warn(f"backend {name!r} does not cover {', '.join(why)}; this controller runs the numpy path",
                              RuntimeWarning, stacklevel=2)
        return controller.attach_step(None, "numpy")
    return controller.attach_step(BACKENDS[name].FastStep(controller), name)
