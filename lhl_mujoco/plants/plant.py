"""Plants: the arm of eqs (38)-(40) as a discrete-time system x(k+1) = f(x(k)) + g(x(k)) u(k), eq (1).

One interface, :class:`Plant`, two engines:

* :class:`AnalyticPlant` steps the closed-form model of :mod:`lhl_mujoco.plants.dynamics`.
* :class:`MujocoPlant` steps an MJCF model with ``mj_step`` (the paper arm by default).

Every plant samples at ``dt`` (10 ms) and holds ``u`` over the sample (zero-order hold).
The state is ``x = [qpos, qvel]`` (for the arm ``[q1, q2, q1_dot, q2_dot]``, the paper's
x1..x4).  ``input_matrix(x)`` is the *known* g(x) of (1) that the controller uses:
``[dt^2 M^-1 B; dt M^-1 B]`` (B = I for the arm), exact for semi-implicit Euler and
first-order for RK4 (see :func:`lhl_mujoco.plants.dynamics.input_matrix`).

A plant never returns a non-finite or runaway state: if the physics diverges (NaN/inf, or a
value beyond MuJoCo's ``mjMAXVAL`` = 1e10, where MuJoCo itself would silently reset the
data), the plant is put back to the pre-step state and :class:`PlantDiverged` is raised.
"""
from __future__ import annotations

import abc
import contextlib
import math
import warnings
from typing import Callable

import mujoco
import numpy as np

from lhl_mujoco.core.checks import check_vector
from lhl_mujoco.errors import ConfigError, PlantDiverged, StateError
from lhl_mujoco.plants import dynamics
from lhl_mujoco.plants.callback import control_callback, is_finite_vector
from lhl_mujoco.plants.model import (
    _INTEGRATOR_NAMES,
    ARM_XML,
    INTEGRATORS,
    MAX_VALUE,
    _check_actuators_affine,
    check_model,
    contact_pairs,
    is_paper_arm,
    load_model,
    mujoco_input_matrix,
    resolve_model,
)
from lhl_mujoco.plants.native import mj_step_address

__all__ = ["Plant", "AnalyticPlant", "MujocoPlant", "control_limits", "has_contacts", "contact_warning", "make_plant"]

_BAD_WARNINGS = {
    "BADQPOS": int(mujoco.mjtWarning.mjWARN_BADQPOS),
    "BADQVEL": int(mujoco.mjtWarning.mjWARN_BADQVEL),
    "BADQACC": int(mujoco.mjtWarning.mjWARN_BADQACC),
    "BADCTRL": int(mujoco.mjtWarning.mjWARN_BADCTRL),
}


def _bounded(v: list) -> bool:
    """A sufficient test that the plain floats ``v`` (non-empty) are finite and within mjMAXVAL,
    ~0.3 us against ~3 us for the numpy reductions of :func:`_runaway` on a 4-vector: a finite
    sum has no NaN/inf term, and then max / min bound every entry."""
    return math.isfinite(sum(v)) and max(v) <= MAX_VALUE and min(v) >= -MAX_VALUE


def _runaway(x: np.ndarray) -> bool:
    """Whether ``x`` holds a NaN/inf or a value beyond MuJoCo's ``mjMAXVAL``."""
    if isinstance(x, np.ndarray) and x.ndim == 1 and x.size and _bounded(x.tolist()):
        return False
    return not np.all(np.isfinite(x)) or bool(np.any(np.abs(x) > MAX_VALUE))


def control_limits(model: mujoco.MjModel):
    """The control range MuJoCo applies, per actuator, in control units.

    ``ctrlrange`` where ctrl-limited, intersected with ``forcerange / gain`` where force-limited
    (an affine motor's force is gain * ctrl).

    Parameters
    ----------
    model : mujoco.MjModel

    Returns
    -------
    tuple of numpy.ndarray or None
        (low, high), each of shape (nu,), with infinities where unlimited; None when nothing is limited.
    """
    nu = model.nu
    lo, hi = np.full(nu, -np.inf), np.full(nu, np.inf)
    for k in range(nu):
        if model.actuator_ctrllimited[k]:
            lo[k], hi[k] = model.actuator_ctrlrange[k]
        gain = float(model.actuator_gainprm[k, 0])
        if model.actuator_forcelimited[k] and gain > 0:
            flo, fhi = model.actuator_forcerange[k] / gain
            lo[k], hi[k] = max(lo[k], flo), min(hi[k], fhi)
    if np.all(np.isinf(lo)) and np.all(np.isinf(hi)):
        return None
    return lo, hi


def has_contacts(model: mujoco.MjModel) -> bool:
    """Whether MuJoCo may generate contacts in ``model``.

    Contact not disabled, and an explicit pair or two geoms of different, non-parent-child bodies
    whose contype / conaffinity match (:func:`~lhl_mujoco.plants.model.contact_pairs`).

    Parameters
    ----------
    model : mujoco.MjModel

    Returns
    -------
    bool
    """
    return bool(contact_pairs(model))


def contact_warning(model: mujoco.MjModel, name: str) -> str | None:
    """The one-line warning for a model whose geoms can touch, naming the pairs.

    Parameters
    ----------
    model : mujoco.MjModel
    name : str
        The model's name in the message (its file name).

    Returns
    -------
    str or None
        The warning; None when no geoms can touch.
    """
    pairs = contact_pairs(model)
    if not pairs:
        return None
    world = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}" for g in range(model.ngeom) if model.geom_bodyid[g] == 0}
    own = not any(a in world or b in world for a, b in pairs)  # between the arm's own bodies only: self-contact
    shown = ", ".join(f"{a}/{b}" for a, b in pairs[:4]) + (f" and {len(pairs) - 4} more" if len(pairs) > 4 else "")
    what = "self-contact between its own links" if own else "contacts"
    return (f"{name} can make {what} ({len(pairs)} geom pair{'s' if len(pairs) > 1 else ''}: {shown}); the controller's g(x) "
            "and the analytic model ignore them (disable them with <flag contact=\"disable\"/>)")


class Plant(abc.ABC):
    """A sampled plant of eq (1): ``x(k+1) = f(x(k)) + g(x(k)) u(k)`` with ``u`` held over ``dt``.

    Attributes ``n`` (state size), ``m`` (input size) and ``dt`` (sample time, s).
    """

    n: int
    m: int
    dt: float

    @abc.abstractmethod
    def reset(self, x0=None) -> np.ndarray:
        """Set the state to ``x0`` and the time to 0.

        Parameters
        ----------
        x0 : array_like of shape (n,), optional
            The state [qpos, qvel] (rad, rad/s for hinge joints); default zeros (MuJoCo: the
            model's qpos0 and zero velocity).

        Returns
        -------
        numpy.ndarray of shape (n,)
            The state after the reset.
        """

    @abc.abstractmethod
    def step(self, u) -> np.ndarray:
        """Hold ``u`` over one sample of ``dt`` seconds (zero-order hold).

        Parameters
        ----------
        u : array_like of shape (m,)
            The control, in actuator units (N m for the paper arm's motors); it must be finite.

        Returns
        -------
        numpy.ndarray of shape (n,)
            The state at the end of the sample.

        Raises
        ------
        PlantDiverged
            The physics left the finite range; the plant is back at the pre-step state.
        """

    @property
    @abc.abstractmethod
    def state(self) -> np.ndarray:
        """A copy of the current state [qpos, qvel], shape (n,)."""

    @property
    @abc.abstractmethod
    def time(self) -> float:
        """Simulated time, s (accumulated as ``time += dt`` by both engines)."""

    @abc.abstractmethod
    def input_matrix(self, x=None) -> np.ndarray:
        """The known discrete input matrix g(x) of eq (1).

        Parameters
        ----------
        x : array_like of shape (n,), optional
            The state at which to evaluate it; default the current state.

        Returns
        -------
        numpy.ndarray of shape (n, m)
        """

    def paper_arm_input_dt(self) -> float | None:
        """dt when :meth:`input_matrix` is the paper arm's analytic g(x) = [dt^2 M^-1; dt M^-1]
        (M of eq (39), :func:`lhl_mujoco.plants.dynamics.input_matrix`), else None: a compiled
        controller (backend='numba') then evaluates g(x) itself instead of calling back."""
        return None

    def _state_arg(self, x) -> np.ndarray:
        return self.state if x is None else check_vector(x, self.n, "state")

    def rollout(self, policy: Callable[[float, np.ndarray], np.ndarray], steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Run ``steps`` samples of ``u = policy(time, x)`` from the current state.

        Parameters
        ----------
        policy : callable
            ``policy(time, x) -> u``: time in s, the state (n,), the control (m,).
        steps : int
            Samples to run.

        Returns
        -------
        xs : numpy.ndarray of shape (steps + 1, n)
            The states, the current one first.
        us : numpy.ndarray of shape (steps, m)
            The controls applied.
        """
        xs = np.empty((steps + 1, self.n))
        us = np.empty((steps, self.m))
        xs[0] = self.state
        for k in range(steps):
            us[k] = check_vector(policy(self.time, xs[k]), self.m, "control")
            xs[k + 1] = self.step(us[k])
        return xs, us


class AnalyticPlant(Plant):
    """The closed-form arm of eqs (38)-(40), stepped by :func:`lhl_mujoco.plants.dynamics.step`.

    ``integrator='rk4'`` reproduces MuJoCo's RK4 (one step per sample); ``'euler'`` is
    semi-implicit Euler, what MuJoCo's Euler and implicitfast compute for this arm.

    Parameters
    ----------
    integrator : {'rk4', 'euler'}
        How one sample is integrated (default 'rk4', as the paper arm's XML).
    dt : float
        Sample time, s (default 0.01, the paper's 10 ms).
    x0 : array_like of shape (4,), optional
        Initial state [q1, q2, q1_dot, q2_dot] (rad, rad/s); default zeros.
    """

    n = dynamics.N_STATE
    m = dynamics.N_INPUT

    def __init__(self, integrator: str = "rk4", dt: float = dynamics.DT, x0=None):
        if integrator not in dynamics.INTEGRATORS:
            raise ConfigError(f"unknown analytic integrator {integrator!r}; expected one of {dynamics.INTEGRATORS}")
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt must be positive and finite, got {dt}")
        self.integrator = integrator
        self.dt = float(dt)
        self.reset(x0)

    def reset(self, x0=None) -> np.ndarray:
        self._x = np.zeros(self.n) if x0 is None else check_vector(x0, self.n, "state")
        self._time = 0.0
        return self.state

    def step(self, u) -> np.ndarray:
        u = check_vector(u, self.m, "control")
        with np.errstate(all="ignore"):
            x = dynamics.step(self._x, u, self.dt, self.integrator)
        if _runaway(x):
            raise PlantDiverged(
                f"analytic {self.integrator} step diverged at t={self._time:.4f} s (u={u}): next state {x}",
                self._x, self._time,
            )
        self._x = x
        self._time += self.dt
        return self.state

    @property
    def state(self) -> np.ndarray:
        return self._x.copy()

    @property
    def time(self) -> float:
        return self._time

    def input_matrix(self, x=None) -> np.ndarray:
        return dynamics.input_matrix(self._state_arg(x), self.dt, method="euler")

    def paper_arm_input_dt(self) -> float | None:
        return float(self.dt) if type(self).input_matrix is AnalyticPlant.input_matrix else None

    def __repr__(self) -> str:
        return f"AnalyticPlant(integrator={self.integrator!r}, dt={self.dt})"


# ----------------------------------------------------------------------------- MuJoCo


class MujocoPlant(Plant):
    """An MJCF model stepped by MuJoCo; by default the paper arm of (38)-(40) under its XML's RK4.

    Sampling: the model's ``opt.timestep`` must divide ``dt``; each :meth:`step` runs
    ``substeps = dt / timestep`` ``mj_step`` calls with the control held (the paper arm has
    timestep = dt = 0.01, so one ``mj_step`` per sample -- what the analytic model matches).

    Parameters
    ----------
    model_path : str or path-like
        The MJCF model: a file path, a packaged model name (``"jaco"``) or ``package://PKG/PATH``;
        default the paper arm (``ARM_XML``).
    integrator : {None, 'rk4', 'euler', 'implicitfast', 'implicit'}
        None (default) keeps the XML's integrator.
    g_source : {'analytic', 'mujoco'}
        Where the controller's g(x) comes from: 'analytic' (default; eq (39), the paper arm only)
        or 'mujoco' (:func:`~lhl_mujoco.plants.model.mujoco_input_matrix`, any fully actuated arm).
    dt : float
        Sample time, s (default 0.01); a positive integer multiple of the model's timestep.
    expect_joints : int, optional
        Require exactly this many joints; default 2 for the paper arm, no check otherwise.
    x0 : array_like of shape (n,), optional
        Initial state [qpos, qvel]; default the model's qpos0 at rest.

    Raises
    ------
    FileNotFoundError, ModelError
        The model is missing, or one the controller cannot drive (the message says why).
    ConfigError
        A bad integrator, g_source or dt.
    """

    def __init__(
        self,
        model_path=ARM_XML,
        integrator: str | None = None,
        g_source: str = "analytic",
        dt: float = dynamics.DT,
        expect_joints: int | None = None,
        x0=None,
    ):
        self.model_path = resolve_model(model_path)  # a name ("jaco"), package://PKG/PATH or a path
        model = load_model(self.model_path)
        if expect_joints is None and is_paper_arm(self.model_path):
            expect_joints = 2
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt must be positive and finite, got {dt}")
        check_model(model, expect_joints, name=str(self.model_path), dt=dt)
        if integrator is not None:
            if integrator not in INTEGRATORS:
                raise ConfigError(f"unknown MuJoCo integrator {integrator!r}; expected None or one of {tuple(INTEGRATORS)}")
            model.opt.integrator = INTEGRATORS[integrator]
        if g_source not in ("analytic", "mujoco"):
            raise ConfigError(f"unknown g_source {g_source!r}; expected 'analytic' or 'mujoco'")
        if g_source == "analytic" and model.nv != dynamics.N_INPUT:
            raise ConfigError(f"g_source='analytic' is the paper's two-link arm; {self.model_path} has nv={model.nv}: use g_source='mujoco'")
        if g_source == "mujoco":
            _check_actuators_affine(model)
        ratio = dt / model.opt.timestep
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ConfigError(
                f"sample time dt={dt} is not an integer multiple of the model timestep {model.opt.timestep} in {self.model_path}"
            )
        self.substeps = int(round(ratio))
        self.dt = float(dt)
        self.g_source = g_source
        self.n = model.nq + model.nv
        self.m = model.nu
        self._model = model
        self._data = mujoco.MjData(model)
        self._scratch = mujoco.MjData(model)
        self._snapshot_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._controller = None
        self._shape_m = (self.m,)
        self._bad_idx = tuple(_BAD_WARNINGS.values())
        # actuator limits: the record and the cost hold the control MuJoCo applies (clipped), and
        # ``clipped`` counts the samples in which a control was clipped
        self._limits = control_limits(model)
        self.clipped = 0
        if warning := contact_warning(model, self.model_path.name):
            warnings.warn(warning, stacklevel=2)
        self._bind_views()
        self.reset(x0)

    @property
    def control_limits(self):
        """(low, high) of the applied control per actuator, or None when unlimited (:func:`control_limits`)."""
        return self._limits

    def clip_control(self, u) -> np.ndarray:
        """``u`` as MuJoCo applies it (within ctrlrange / forcerange), counting clipped samples.

        Parameters
        ----------
        u : numpy.ndarray of shape (m,)
            The commanded control.

        Returns
        -------
        numpy.ndarray of shape (m,)
            The applied control (``u`` itself when the actuators are unlimited).
        """
        if self._limits is None:
            return u
        c = np.minimum(np.maximum(u, self._limits[0]), self._limits[1])
        if not np.array_equal(c, u):
            self.clipped += 1
        return c

    def limit_policy(self, act):
        """A policy that returns the applied (clipped) control of ``act``.

        Parameters
        ----------
        act : callable
            A policy returning the commanded control u.

        Returns
        -------
        callable
            ``act`` wrapped by :meth:`clip_control`; ``act`` itself when the actuators are unlimited.
        """
        if self._limits is None:
            return act
        clip = self.clip_control
        return lambda *a: clip(act(*a))

    def _bind_views(self) -> None:
        """Per-step handles, fetched once: ``d.warning.number`` builds a new array view on every
        access (~0.8 us) and the pre-step snapshot has a fixed size.  The warning view aliases
        this plant's MjData, so it is dropped from pickles / deep copies and bound again."""
        m, d, spec = self._model, self._data, int(self._snapshot_spec)
        self._spec_int = spec  # mj_getState takes ~0.35 us less with an int than with the enum
        self._qpos, self._qvel, self._ctrl, self._warnings = d.qpos, d.qvel, d.ctrl, d.warning.number
        self._saved = np.empty(mujoco.mj_stateSize(m, spec))
        # where [qpos, qvel] sits in a snapshot: the components are stored in the order of their bits
        start = mujoco.mj_stateSize(m, spec & (int(mujoco.mjtState.mjSTATE_QPOS) - 1))
        self._x_in_snapshot = slice(start, start + self.n)

    _VIEWS = ("_qpos", "_qvel", "_ctrl", "_warnings", "_saved", "_x_in_snapshot", "_spec_int")

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind_views()

    # -- views
    @property
    def model(self) -> mujoco.MjModel:
        """The compiled ``mujoco.MjModel`` (the plant's own; edit it only between rollouts)."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The ``mujoco.MjData`` the plant steps."""
        return self._data

    @property
    def integrator(self) -> str:
        """The model's integrator: 'rk4', 'euler', 'implicitfast' or 'implicit'."""
        return _INTEGRATOR_NAMES[int(self._model.opt.integrator)]

    @property
    def state(self) -> np.ndarray:
        return np.concatenate((self._qpos, self._qvel))

    @property
    def time(self) -> float:
        return float(self._data.time)

    # -- dynamics
    def reset(self, x0=None) -> np.ndarray:
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        if x0 is not None:
            x0 = check_vector(x0, self.n, "state")
            d.qpos[:] = x0[: m.nq]
            d.qvel[:] = x0[m.nq :]
        mujoco.mj_forward(m, d)
        return self.state

    def step(self, u=None) -> np.ndarray:
        """Hold ``u`` over one sample (``substeps`` mj_step calls).

        Parameters
        ----------
        u : array_like of shape (m,), optional
            The control, in actuator units; clipped to the actuator limits as MuJoCo applies them.
            ``None`` inside :meth:`controlled_by`: the control callback computes it (one policy call
            per sample).

        Returns
        -------
        numpy.ndarray of shape (n,)
            The state [qpos, qvel] at the end of the sample.

        Raises
        ------
        PlantDiverged
            The physics diverged; the data is back at the pre-step state.
        """
        if u is None:
            if self._controller is None:
                raise ConfigError("control is required (or step inside `with plant.controlled_by(policy)`)")
            return self._controller.step()
        if not is_finite_vector(u, self._shape_m):
            u = check_vector(u, self.m, "control")
        saved = self._saved
        mujoco.mj_getState(self._model, self._data, saved, self._spec_int)  # = self.snapshot(), into a reused buffer
        if self._limits is not None:
            u = self.clip_control(u)
        self._ctrl[:] = u
        try:
            return self._advance(saved)
        except PlantDiverged:
            self.restore(saved)
            raise

    def advance(self) -> None:
        """Run one sample (``substeps`` mj_step calls) with the current ctrl; PlantDiverged on blow-up.

        On divergence the data is left as MuJoCo left it; :meth:`step` restores it."""
        self._advance()

    def _advance(self, pre: np.ndarray | None = None) -> np.ndarray:
        """:meth:`advance`, returning the new state [qpos, qvel] (a new array).  ``pre``: a snapshot
        of the data taken just before (where the error reads the pre-step state from), or None."""
        m, d, w = self._model, self._data, self._warnings
        t0 = d.time
        x0 = self.state if pre is None else None
        before = w.tolist()
        if self.substeps == 1:
            mujoco.mj_step(m, d)
        else:
            for _ in range(self.substeps):
                mujoco.mj_step(m, d)
        after = w.tolist()
        v = self._qpos.tolist() + self._qvel.tolist()  # plain floats: the test, then the state (exact)
        x = np.array(v)
        if after != before or not (v and _bounded(v)):
            flagged = [name for name, i in zip(_BAD_WARNINGS, self._bad_idx) if after[i] > before[i]]
            if flagged or _runaway(x):
                why = f"MuJoCo flagged {', '.join(flagged)} (and reset the data)" if flagged else f"state {x}"
                x0 = pre[self._x_in_snapshot].copy() if x0 is None else x0
                raise PlantDiverged(f"MuJoCo step diverged at t={float(t0):.4f} s (ctrl={np.array(d.ctrl)}): {why}", x0, float(t0))
        return x

    def native(self):
        """Handles for a compiled loop that steps this plant itself, without Python between the samples
        (:mod:`lhl_mujoco.backends.numba_rollout`): ``(qpos, qvel, ctrl, warning counts, the bad-state
        warnings' indices, clip, low, high, substeps, mj_step's address, the model's address, the
        data's address)``; None where mj_step's address is unknown.  ``clip``: whether the actuators
        are limited (low / high then bound the control, :meth:`clip_control`).

        Returns
        -------
        tuple or None
        """
        fn = mj_step_address()
        if fn is None:
            return None  # pragma: no cover - no shared library beside the bindings
        lo, hi = self._limits if self._limits is not None else (np.zeros(self.m), np.zeros(self.m))
        return (self._qpos, self._qvel, self._ctrl, self._warnings, np.array(self._bad_idx, np.int64), self._limits is not None,
                np.ascontiguousarray(lo, float), np.ascontiguousarray(hi, float), self.substeps, np.uint64(fn),
                np.uint64(self._model._address), np.uint64(self._data._address))

    def snapshot(self) -> np.ndarray:
        """The full integration state (qpos, qvel, act, time, ctrl, warmstart, ...)."""
        s = np.empty(mujoco.mj_stateSize(self._model, self._snapshot_spec))
        mujoco.mj_getState(self._model, self._data, s, self._snapshot_spec)
        return s

    def restore(self, snapshot: np.ndarray) -> None:
        """Put the data back to a :meth:`snapshot`.

        Parameters
        ----------
        snapshot : numpy.ndarray
            What :meth:`snapshot` returned on this plant.
        """
        mujoco.mj_setState(self._model, self._data, snapshot, self._snapshot_spec)

    def input_matrix(self, x=None) -> np.ndarray:
        x = self._state_arg(x)
        if self.g_source == "analytic":
            return dynamics.input_matrix(x, self.dt, method="euler")
        return mujoco_input_matrix(self._model, self._scratch, x, self.dt)

    def paper_arm_input_dt(self) -> float | None:
        ok = self.g_source == "analytic" and type(self).input_matrix is MujocoPlant.input_matrix
        return float(self.dt) if ok else None

    # -- control callback route
    @contextlib.contextmanager
    def controlled_by(self, policy: Callable[[float, np.ndarray], np.ndarray]):
        """Run ``policy(time, x) -> u`` as MuJoCo's control callback (see :mod:`lhl_mujoco.plants.callback`).

        ``with plant.controlled_by(policy) as cb: cb.step()`` (or ``plant.step()``) does one
        sample with ``u`` computed once from the state at its start and held.  Divergence
        raises PlantDiverged with the data restored to the pre-step state.

        Parameters
        ----------
        policy : callable
            ``policy(time, x) -> u``: time in s, the state (n,), the control (m,).

        Yields
        ------
        ControlCallback
            The installed callback (removed when the block ends).
        """
        if self._controller is not None:
            raise StateError("this plant is already controlled by a callback")
        saved = self._saved  # the callback saves the pre-step state here; _advance reads it on an error
        policy = self.limit_policy(policy)  # last_control: the applied (clipped) u
        with control_callback(self._model, self._data, policy, advance=lambda: self._advance(saved), state_buffer=saved) as cb:
            self._controller = cb
            try:
                yield cb
            finally:
                self._controller = None

    def __repr__(self) -> str:
        return f"MujocoPlant({str(self.model_path)!r}, integrator={self.integrator!r}, g_source={self.g_source!r}, dt={self.dt})"


def make_plant(engine: str = "mujoco", **kw) -> Plant:
    """A plant by engine name: ``make_plant('mujoco', integrator='rk4')``, ``make_plant('analytic')``.

    Parameters
    ----------
    engine : {'mujoco', 'analytic'}
        :class:`MujocoPlant` (default) or :class:`AnalyticPlant`.
    **kw
        Passed to the plant's constructor.

    Returns
    -------
    Plant
    """
    engines = {"mujoco": MujocoPlant, "analytic": AnalyticPlant}
    if engine not in engines:
        raise ConfigError(f"unknown plant engine {engine!r}; expected one of {tuple(engines)}")
    return engines[engine](**kw)
