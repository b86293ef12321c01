"""Deprecated names: old spellings that keep working, with a ``DeprecationWarning``.

A module lists its renames and delegates its module-level ``__getattr__`` here::

    _RENAMED = {"old_name": "new_name"}

    def __getattr__(name):
        return deprecated_attribute(__name__, name, _RENAMED)

The old name resolves to the very object of the new one; the warning is issued the first time each
old name of each module is used in a process (``from module import old_name`` counts as a use).
"""
from __future__ import annotations

import importlib
import warnings

__all__ = ["deprecated_attribute", "WARNED"]

#: (module, old name) pairs that have warned in this process.
WARNED: set[tuple[str, str]] = set()


def deprecated_attribute(module: str, name: str, renamed: dict, *, stacklevel: int = 3):
    """Resolve a deprecated attribute of ``module``, warning once, or raise AttributeError.

    Parameters
    ----------
    module : str
        The module's ``__name__`` (whose ``__getattr__`` calls this).
    name : str
        The attribute asked for.
    renamed : dict
        Old name -> new name, or -> ``(defining module, new name)`` where ``module`` re-exports
        the new name from another module (the package root).
    stacklevel : int
        Passed to :func:`warnings.warn`; the default points at the user's line that named it.

    Returns
    -------
    object
        The object the new name refers to.

    Raises
    ------
    AttributeError
        ``name`` is neither an attribute nor a deprecated one.
    """
    if name not in renamed:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    target = renamed[name]
    where, new = target if isinstance(target, tuple) else (module, target)
    if (module, name) not in WARNED:
        WARNED.add((module, name))
        warnings.warn(f"{module}.{name} is deprecated; use {module}.{new} (the same object)", DeprecationWarning,
                      stacklevel=stacklevel)
    return getattr(importlib.import_module(where), new)
