"""The marks that let one source serve both backends (core imports no compiler).

The controller's maths (the laws, feature maps, replay sums, consolidation steps and the step of
:mod:`lhl_mujoco.core.step`) is written once, as plain functions in the subset of numpy that numba
compiles.  Called from Python they are the readable reference; the compiled backend
(:mod:`lhl_mujoco.backends.numba_step`) compiles the very same functions.

* :func:`kernel` marks a function of that subset: the backend hands every entry of :data:`KERNELS`
  to ``numba.extending.register_jitable``, so compiled code that calls it runs it compiled;
* :func:`primitive` marks a linear-algebra primitive of :mod:`lhl_mujoco.core.linalg`, written here
  with numpy / scipy; the backend supplies its own hand-written loop for each name in
  :data:`PRIMITIVES` (only where ``lhl-mujoco bench`` measures that it pays: BLAS and LAPACK calls
  cost ~0.5 us each at these sizes, more than the arithmetic).

Rules for a kernel (checked by the backend's compile, and by the parity tests): arguments are
arrays, numbers and tuples of arrays, or the parameter / state bags of ``core.step`` (plain
objects here, numba structrefs with the same fields there); no keyword-only arguments, no
f-strings or exceptions with computed messages (a kernel returns a status code and its Python
caller words the error); an output argument is written in place.
"""
from __future__ import annotations

__all__ = ["KERNELS", "PRIMITIVES", "kernel", "primitive"]

#: every function marked :func:`kernel`, in definition order
KERNELS: list = []
#: name -> reference implementation of every :func:`primitive`
PRIMITIVES: dict = {}


def kernel(fn):
    """Mark ``fn`` as written in the compiled subset (returns ``fn`` unchanged).

    Parameters
    ----------
    fn : function

    Returns
    -------
    function
        ``fn``.
    """
    KERNELS.append(fn)
    return fn


def primitive(fn):
    """Mark ``fn`` as a linear-algebra primitive that a compiled backend replaces by its own loop
    (returns ``fn`` unchanged; the reference keeps numpy / scipy).

    Parameters
    ----------
    fn : function

    Returns
    -------
    function
        ``fn``.
    """
    PRIMITIVES[fn.__name__] = fn
    return fn
