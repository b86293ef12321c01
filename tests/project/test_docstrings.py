"""Meta-test of the public API's documentation, python-control style (its ``docstrings_test.py``).

It walks every name in ``lhl_mujoco.__all__`` and in the ``__all__`` of every module of the package
that has one (a module's ``__all__`` is its public API), and checks numpydoc docstrings:

* every object has a docstring whose first line is a summary sentence;
* for a function, a class (its constructor's signature) and each public method a class defines,
  every parameter of the signature is listed in the ``Parameters`` section, and nothing is listed
  there that the signature lacks (``self``/``cls`` excepted; ``*args`` / ``**kwargs`` are listed
  as written, with their stars).

A method that overrides one of an outside base class (dm_control's ``base.Task`` hooks,
Gymnasium's ``reset`` / ``step``) follows that API's documentation; it needs only a docstring (its
own or the inherited one).  Grouped entries (``kp, kd : float``) count for each name.  A name documented in a class's
``Parameters`` need not be repeated in ``__init__``.  The fields of a record (a dataclass, a
NamedTuple, a pydantic model) may be documented under ``Attributes`` instead.
"""
from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
import types

import pytest

import lhl_mujoco

#: Subpackages whose gaps are reported as expected failures for now, and why.  Their names are
#: still checked (a complete one passes), and test_deferred_folders_still_have_gaps fails once a
#: folder has none left, so the entry cannot outlive its reason.
DEFERRED: dict[str, str] = {}

_SECTION = re.compile(r"^([A-Z][A-Za-z ]+)\n-{3,}\s*$", re.M)
_ENTRY = re.compile(r"^(\*{0,2}[A-Za-z_][\w]*(?:\s*,\s*\*{0,2}[A-Za-z_][\w]*)*)\s*(?::.*)?$")


def sections(doc: str) -> dict[str, str]:
    """The numpydoc sections of a cleaned docstring, by header."""
    marks = list(_SECTION.finditer(doc))
    return {m.group(1).strip(): doc[m.end():(marks[i + 1].start() if i + 1 < len(marks) else len(doc))]
            for i, m in enumerate(marks)}


def _is_record(cls) -> bool:
    """A dataclass, NamedTuple or pydantic model: its constructor's parameters are its fields."""
    return dataclasses.is_dataclass(cls) or hasattr(cls, "_fields") or hasattr(cls, "model_fields")


def documented_parameters(doc: str, section: str = "Parameters") -> list[str]:
    """The names a numpydoc section lists (grouped entries split), in order."""
    body = sections(doc).get(section, "")
    names = []
    for line in body.splitlines():
        if not line.strip() or line[:1].isspace():
            continue
        m = _ENTRY.match(line.strip())
        if m:
            names += [n.strip() for n in m.group(1).split(",")]
    return names


def signature_parameters(obj) -> list[str] | None:
    """The parameters a docstring must list, with stars for *args / **kwargs; None: no signature."""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return None
    out = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls"):
            continue
        out.append({p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name)
    return out


def _module_names():
    """(module, name) of every public function and class: the root's __all__, then each module's __all__."""
    seen = set()
    pairs = [("lhl_mujoco", n) for n in lhl_mujoco.__all__ if n != "__version__"]
    for info in pkgutil.walk_packages(lhl_mujoco.__path__, "lhl_mujoco."):
        if info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        pairs += [(info.name, n) for n in getattr(mod, "__all__", ())]
    for module, name in pairs:
        obj = getattr(importlib.import_module(module), name)
        if not callable(obj):  # a constant: documented by a #: comment or the module docstring
            continue
        key = id(obj) if isinstance(obj, (type, types.FunctionType)) else (module, name)
        if key not in seen:
            seen.add(key)
            yield module, name


def _own_methods(cls):
    """Public methods (and properties) a package class defines itself."""
    for name, attr in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(attr, (staticmethod, classmethod)):
            attr = attr.__func__
        if isinstance(attr, (types.FunctionType, property)):
            yield name, attr


def problems(qualname: str, obj) -> list[str]:
    """What is missing or stale in ``obj``'s docstring (empty: complete)."""
    out = []
    doc = inspect.getdoc(obj)  # a method or property that overrides a documented one inherits its docstring
    if not (doc or "").strip():
        return [f"{qualname}: no docstring"]
    if not doc.splitlines()[0].strip():
        out.append(f"{qualname}: the docstring does not open with a summary line")
    if isinstance(obj, property) or not callable(obj):
        return out
    if isinstance(obj, type):
        if issubclass(obj, BaseException):
            init = obj.__init__ if "__init__" in vars(obj) else None
            params = [] if init is None else signature_parameters(init)
        elif (_is_record(obj) or documented_parameters(doc)
              or any("__init__" in vars(c) for c in obj.__mro__[:-1] if c.__module__.startswith("lhl_mujoco"))):
            params = signature_parameters(obj)
        else:
            params = []
        listed = documented_parameters(doc)
        stale_ok = []
        if _is_record(obj):  # a record's fields may be documented as its Attributes
            stale_ok = documented_parameters(doc, "Attributes")
        if "__init__" in vars(obj) and inspect.getdoc(obj.__init__) and obj.__init__.__doc__:
            listed += documented_parameters(inspect.getdoc(obj.__init__))
    else:
        params, listed, stale_ok = signature_parameters(obj), documented_parameters(doc), []
    if params is None:
        return out
    missing = [p for p in params if p not in listed + stale_ok and p.lstrip("*") not in listed]
    stale = [p for p in listed if p not in params and f"*{p}" not in params and f"**{p}" not in params]
    if missing:
        out.append(f"{qualname}: Parameters lacks {', '.join(missing)}")
    if stale:
        out.append(f"{qualname}: Parameters lists {', '.join(stale)}, which the signature lacks")
    if isinstance(obj, type) and obj.__module__.startswith("lhl_mujoco"):
        for name, meth in _own_methods(obj):
            if _external_override(obj, name):  # dm_control's / Gymnasium's hook: their API documents it
                found = problems(f"{qualname}.{name}", meth)
                out += [f for f in found if f.endswith(": no docstring")]
            else:
                out += problems(f"{qualname}.{name}", meth)
    return out


def _external_override(cls, name: str) -> bool:
    """Whether ``cls.name`` overrides a method of a base class from outside the package."""
    return any(name in vars(base) for base in cls.__mro__[1:] if not base.__module__.startswith("lhl_mujoco") and base is not object)


PUBLIC = list(_module_names())


def _object(module, name):
    return getattr(importlib.import_module(module), name)


@pytest.mark.parametrize("module,name", PUBLIC, ids=[f"{m}.{n}" for m, n in PUBLIC])
def test_numpydoc(module, name):
    obj = _object(module, name)
    found = problems(f"{module}.{name}", obj)
    folder = _deferred(obj)
    if found and folder:
        pytest.xfail(f"{DEFERRED[folder]}: " + "; ".join(found))
    assert not found, "\n".join(found)


def _deferred(obj) -> str | None:
    home = getattr(obj, "__module__", "") or ""
    return next((f for f in DEFERRED if home == f or home.startswith(f + ".")), None)


def test_deferred_folders_still_have_gaps():
    gaps = {folder: 0 for folder in DEFERRED}
    for module, name in PUBLIC:
        obj = _object(module, name)
        if callable(obj) and (folder := _deferred(obj)) and problems(f"{module}.{name}", obj):
            gaps[folder] += 1
    done = [f for f, n in gaps.items() if n == 0]
    assert not done, f"{done} have no docstring gaps left: remove them from DEFERRED"


def test_the_checker_reads_numpydoc():
    def f(a, b, *args, c=1, **kw):
        """Summary.

        Parameters
        ----------
        a, b : int
            Two.
        *args
            More.
        c : int
            One.
        **kw
            Options.
        """
    assert problems("f", f) == []

    def g(a, b):
        """Summary.

        Parameters
        ----------
        a : int
        z : int
        """
    assert problems("g", g) == ["g: Parameters lacks b", "g: Parameters lists z, which the signature lacks"]
    assert problems("h", lambda x: x) == ["h: no docstring"]
