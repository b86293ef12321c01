"""Controller backends: who runs :meth:`LHLController.act` / :meth:`LHLController.learn`.

The step is written once, as kernels in :mod:`lhl_mujoco.core` (:mod:`lhl_mujoco.core.step`):

* ``numba``  compiles them (:mod:`lhl_mujoco.backends.numba_step`): the default everywhere, the
  public constructor included (``LHLController(config, plant)``);
* ``numpy``  runs the same kernels as Python: the readable reference, the same arithmetic up to
  rounding (tests/backends/test_fast.py).

On a MuJoCo plant's callback route the rollout runs the samples between its Python events (switches,
probes) as one compiled loop, :mod:`lhl_mujoco.backends.numba_loop` (the same record up to rounding;
``Record.meta['native_loop']`` says whether it ran, or why not).

Every option of every configuration runs compiled (:func:`unsupported` is empty); the backend is a
run option, not part of the (science) ControllerConfig, and ``controller.backend`` says which one
runs (recorded in ``Record.meta['backend']``).
"""
from __future__ import annotations

from lhl_mujoco.backends import numba_step
from lhl_mujoco.core.controller import BACKENDS as _NAMES
from lhl_mujoco.core.controller import DEFAULT_BACKEND
from lhl_mujoco.errors import ConfigError

#: name -> module with ``unsupported(config)``; None: the numpy reference
BACKENDS = {"numba": numba_step, "numpy": None}
assert set(BACKENDS) == set(_NAMES)

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "attach", "check_backend", "compiled_step", "unsupported"]


def check_backend(name: str) -> str:
    """``name`` if it names a backend, else a one-line error listing them.

    Parameters
    ----------
    name : str

    Returns
    -------
    str

    Raises
    ------
    ConfigError
        An unknown backend.
    """
    if name not in BACKENDS:
        raise ConfigError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}")
    return name


def unsupported(name: str, config) -> list[str]:
    """The options of ``config`` that backend ``name`` does not cover: none, for every backend.

    Parameters
    ----------
    name : {'numba', 'numpy'}
        The backend.
    config : ControllerConfig

    Returns
    -------
    list of str
    """
    mod = BACKENDS[check_backend(name)]
    return [] if mod is None else mod.unsupported(config)


def compiled_step(name: str):
    """The compiled step of backend ``name`` (``bind(context) -> (context, act, learn)``), for
    :meth:`LHLController.use_backend`.

    Parameters
    ----------
    name : {'numba'}
        A compiling backend.

    Returns
    -------
    callable
    """
    if check_backend(name) == "numpy":
        raise ConfigError("the numpy backend runs the kernels as Python; nothing to compile")
    return BACKENDS[name].compiled


def attach(controller, name: str = DEFAULT_BACKEND):
    """Let backend ``name`` run ``controller``'s act() / learn() from its current state on (the same
    as ``controller.use_backend(name)``).  Returns the controller.

    Parameters
    ----------
    controller : LHLController
    name : {'numba', 'numpy'}
        The backend (default 'numba').

    Returns
    -------
    LHLController
    """
    return controller.use_backend(check_backend(name))
