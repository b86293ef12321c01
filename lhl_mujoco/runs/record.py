"""The record of one closed-loop rollout: the only thing metrics, figures and reports read.

Indexing (K = number of control steps):

* ``x``, ``xd``: states and references at samples 0..K, shape (K+1, n).  ``x[K]`` is the
  state after the last control; it has a reference too.
* ``u``, ``cost``, ``task`` and every diagnostic trace: steps 0..K-1.  Step k applies
  ``u[k]`` at ``x[k]``; ``cost[k] = e(k)' Q e(k) + u(k)' R u(k)`` with ``e(k) = x[k] - xd[k]``
  (the utility of eq (7): the augmented Q-bar is zero on the x_d block, so only e counts).
* ``task[k]``: the task index in force at step k.  A *switch step* is a k with
  ``task[k] != task[k-1]``; ``task_bounds`` are the [start, stop) ranges between switches.

Diagnostic traces are optional: ``None`` means "not recorded", NaN entries mean "not
available at that step" (e.g. a controller that does no critic update at some step).

Divergence: if a run was stopped at step ``diverged_at = d`` (0 <= d <= K), steps k >= d
are not valid: the arrays keep their full length and are NaN-padded there (``x`` and ``xd``
may or may not hold the exploding state at index d; metrics never look at steps >= d).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lhl_mujoco.errors import ConfigError

__all__ = [
    "Probes",
    "Record",
    "SCALAR_TRACES",
    "VECTOR_TRACES",
    "OPTIONAL_TRACES",
    "jsonable",
    "pad_nan",
]

#: Optional per-step diagnostics of shape (K,).
SCALAR_TRACES = ("td", "critic_norm", "actor_norm", "replay_rank", "replay_sigma_min", "inner_iterations")
#: Optional per-step diagnostics of shape (K, m) (one column per control input).
VECTOR_TRACES = ("u_tilde", "feedforward")
OPTIONAL_TRACES = SCALAR_TRACES + VECTOR_TRACES

_REQUIRED_ARRAYS = ("x", "xd", "u", "cost", "task")
_FORMAT_VERSION = 1


def jsonable(obj: Any) -> Any:
    """Recursively turn ``obj`` into plain JSON types.

    numpy scalars -> int/float/bool, arrays and tuples -> lists, Paths -> str, and every
    non-finite float (NaN, +-inf) -> None, so ``json.dumps(jsonable(obj))`` always works and
    emits strict JSON.

    Parameters
    ----------
    obj : object
        Anything; objects of no JSON type (and no dataclass) become their ``str``.

    Returns
    -------
    object
        ``obj`` in dicts, lists, str, int, float, bool and None.
    """
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "__dict__") and hasattr(obj, "__dataclass_fields__"):
        return jsonable({k: getattr(obj, k) for k in obj.__dataclass_fields__})
    return str(obj)


def pad_nan(a, length: int) -> np.ndarray:
    """``a`` (float) extended along axis 0 to ``length`` rows with NaN (for stopped runs).

    Parameters
    ----------
    a : array_like
        At most ``length`` rows.
    length : int
        Rows of the result.

    Returns
    -------
    numpy.ndarray
        Shape ``(length,) + a.shape[1:]``.
    """
    a = np.asarray(a, dtype=float)
    if a.shape[0] > length:
        raise ConfigError(f"cannot pad an array of {a.shape[0]} rows to {length}")
    out = np.full((length,) + a.shape[1:], np.nan)
    out[: a.shape[0]] = a
    return out


def _as_float(a):
    return None if a is None else np.asarray(a, dtype=float)


#: The arrays of :class:`Probes` and their dtype kind ('i' int, 'f' float), in npz order.
_PROBE_ARRAYS = (("steps", "i"), ("tasks", "i"), ("same_as", "i"), ("window", "i"), ("rms", "f"), ("ff_steps", "i"),
                 ("ff_s", "f"), ("ff_q", "f"), ("ff_points", "f"), ("ff", "f"), ("gravity", "f"))


@dataclass
class Probes:
    """Continual-learning probes of one run (:mod:`lhl_mujoco.runs.probes`; C checkpoints, P probed
    tasks, S feed-forward snapshots, G poses, m inputs).

    * ``steps`` (C,): the step k of each checkpoint (the controller's weights before step k);
    * ``tasks`` (P,) and ``names``: the schedule index and name of each probed (distinct) task;
      ``same_as`` (T,): the probe column of each schedule task (task 3 = task 1 shares one);
    * ``window`` (2,): the task-local steps [start, stop) each probe tracks;
    * ``rms`` (C, P): RMS ||e|| of the frozen controller over each window (NaN: that probe diverged);
    * ``ff_steps`` (S,): the steps at which the feed-forward was snapshot (each task's end);
    * ``ff_s`` (G,), ``ff_q`` (G, nq), ``ff_points`` (2, nq): the poses q = A + s (B - A);
    * ``ff`` (S, G, m): u_hat at e = 0, q_d' = 0 there; ``gravity`` (G, m): the torque that holds the
      plant at rest there.

    Parameters
    ----------
    steps, tasks, names, same_as, window, rms, ff_steps, ff_s, ff_q, ff_points, ff, gravity
        The arrays listed above (``names``: a list of str).
    """

    steps: np.ndarray
    tasks: np.ndarray
    names: list
    same_as: np.ndarray
    window: np.ndarray
    rms: np.ndarray
    ff_steps: np.ndarray
    ff_s: np.ndarray
    ff_q: np.ndarray
    ff_points: np.ndarray
    ff: np.ndarray
    gravity: np.ndarray

    def __post_init__(self):
        for name, kind in _PROBE_ARRAYS:
            setattr(self, name, np.asarray(getattr(self, name), dtype=int if kind == "i" else float))
        self.names = [str(v) for v in self.names]

    def validate(self) -> Probes:
        """Check the shapes against each other; raise ConfigError naming the field.  Returns self."""
        C, P, S, G = self.steps.size, self.tasks.size, self.ff_steps.size, self.ff_s.size
        want = {"steps": (C,), "tasks": (P,), "window": (2,), "rms": (C, P), "ff_steps": (S,), "ff_s": (G,)}
        for name, shape in want.items():
            if getattr(self, name).shape != shape:
                raise ConfigError(f"probes.{name} must have shape {shape}, got {getattr(self, name).shape}")
        if len(self.names) != P:
            raise ConfigError(f"probes.names must have {P} entries, got {len(self.names)}")
        if self.same_as.ndim != 1 or (self.same_as.size and not (0 <= self.same_as.min() and self.same_as.max() < P)):
            raise ConfigError(f"probes.same_as must map each task to a probe column in [0, {P}), got {self.same_as}")
        if self.ff_q.ndim != 2 or self.ff_q.shape[0] != G or self.ff_points.shape != (2, self.ff_q.shape[1]):
            raise ConfigError(f"probes.ff_q must be (G, nq) = ({G}, nq) and ff_points (2, nq), got {self.ff_q.shape}, "
                             f"{self.ff_points.shape}")
        if self.ff.ndim != 3 or self.ff.shape[:2] != (S, G) or self.gravity.shape != (G, self.ff.shape[2]):
            raise ConfigError(f"probes.ff must be (S, G, m) = ({S}, {G}, m) and gravity (G, m), got {self.ff.shape}, "
                             f"{self.gravity.shape}")
        return self

    def arrays(self) -> dict:
        """The npz entries (``probes/<field>``; the names as a string array)."""
        out = {f"probes/{name}": getattr(self, name) for name, _ in _PROBE_ARRAYS}
        out["probes/names"] = np.asarray(self.names, dtype=str)
        return out

    @classmethod
    def from_arrays(cls, z) -> Probes | None:
        """The probes in an npz mapping written from :meth:`arrays`.

        Parameters
        ----------
        z : mapping
            An open ``numpy.load`` result (or a dict) holding the ``probes/<field>`` entries.

        Returns
        -------
        Probes or None
            Validated; None when ``z`` has no probes.
        """
        if "probes/steps" not in getattr(z, "files", z):
            return None
        kw = {name: z[f"probes/{name}"] for name, _ in _PROBE_ARRAYS}
        return cls(names=[str(v) for v in np.atleast_1d(z["probes/names"])], **kw).validate()


@dataclass
class Record:
    """The arrays of one rollout (K control steps, n states, m inputs); what :func:`rollout` returns.

    See the module docstring for the indexing conventions.  Optional traces are None when not
    recorded and NaN at steps where they do not apply; :meth:`validate` checks every shape.

    Parameters
    ----------
    label : str
        The controller's name in tables and legends (seeds of one controller share it).
    seed : int
        The seed the controller was made with.
    dt : float
        Sample time, s.
    x, xd : array_like of shape (K + 1, n)
        States and references [qpos, qvel] at samples 0..K (rad, rad/s on the paper arm).
    u : array_like of shape (K, m)
        The controls applied at steps 0..K-1 (N m on the paper arm).
    cost : array_like of shape (K,)
        The stage cost e' Q e + u' R u of eq (7) at each step.
    task : array_like of int, shape (K,)
        The index of the task in force at each step.
    td : array_like of shape (K,), optional
        The critic's TD error, eq (14).
    u_tilde : array_like of shape (K, m), optional
        The actor's control-input error, eq (25).
    critic_norm, actor_norm : array_like of shape (K,), optional
        The Frobenius norms of the critic's and the actor's weights after each step.
    replay_rank : array_like of shape (K,), optional
        The rank of the concurrent-learning replay stack (the rank condition of (19)-(22)).
    replay_sigma_min : array_like of shape (K,), optional
        The smallest singular value of the replay stack.
    feedforward : array_like of shape (K, m), optional
        The learned feed-forward part of u (the actor at zero error), N m.
    inner_iterations : array_like of shape (K,), optional
        Critic iterations done at each step (hybrid learning, eq (23)).
    probes : Probes, optional
        The continual-learning probes (:mod:`lhl_mujoco.runs.probes`), when asked for.
    diverged_at : int, optional
        The step at which the run was stopped (0 <= d <= K); steps from it on are NaN.  None: it ran to the end.
    meta : dict
        JSON-able facts about the run (backend, why it diverged, diagnostics, ...); default empty.

    Attributes
    ----------
    time : numpy.ndarray of shape (K + 1,)
        t = k dt, s.
    e : numpy.ndarray of shape (K + 1, n)
        The tracking error x - xd.
    n_steps, n_state, n_input : int
        K, n and m.
    switch_steps : list of int
        Steps at which the task changes.
    task_bounds : list of (int, int)
        The [start, stop) range of each task segment.
    """

    label: str
    seed: int
    dt: float
    x: np.ndarray  # (K+1, n)
    xd: np.ndarray  # (K+1, n)
    u: np.ndarray  # (K, m)
    cost: np.ndarray  # (K,)
    task: np.ndarray  # (K,) int
    td: np.ndarray | None = None  # (K,) TD error, eq (14)
    u_tilde: np.ndarray | None = None  # (K, m) control-input error, eq (25)
    critic_norm: np.ndarray | None = None  # (K,)
    actor_norm: np.ndarray | None = None  # (K,)
    replay_rank: np.ndarray | None = None  # (K,)
    replay_sigma_min: np.ndarray | None = None  # (K,)
    feedforward: np.ndarray | None = None  # (K, m) learned feed-forward part of u
    inner_iterations: np.ndarray | None = None  # (K,) critic iterations done at step k
    probes: Probes | None = None  # continual-learning probes (runs/probes.py), when asked for
    diverged_at: int | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        # Coerce to arrays only; shape checks live in validate() so that a half-built
        # record can still be inspected.
        for name in ("x", "xd", "u", "cost"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=float))
        task = np.asarray(self.task)
        if task.dtype.kind == "f" and task.size and np.all(np.isfinite(task)) and np.all(task == np.round(task)):
            task = task.astype(int)
        self.task = task
        for name in OPTIONAL_TRACES:
            setattr(self, name, _as_float(getattr(self, name)))
        if self.diverged_at is not None:
            self.diverged_at = int(self.diverged_at)
        if self.meta is None:
            self.meta = {}

    # ------------------------------------------------------------------ derived views
    @property
    def e(self) -> np.ndarray:
        """Tracking error e = x - x_d at samples 0..K, shape (K+1, n)."""
        return self.x - self.xd

    @property
    def n_steps(self) -> int:
        """K, the number of control steps."""
        return int(self.u.shape[0])

    @property
    def n_state(self) -> int:
        """n, the state size."""
        return int(self.x.shape[1])

    @property
    def n_input(self) -> int:
        """m, the input size."""
        return int(self.u.shape[1])

    @property
    def time(self) -> np.ndarray:
        """t = k dt for samples 0..K, shape (K+1,)."""
        return np.arange(self.n_steps + 1) * float(self.dt)

    @property
    def valid_steps(self) -> int:
        """Number of valid steps: ``diverged_at`` if the run was stopped, else K."""
        return self.n_steps if self.diverged_at is None else int(self.diverged_at)

    @property
    def switch_steps(self) -> list[int]:
        """Steps k at which the task changes (``task[k] != task[k-1]``)."""
        t = np.asarray(self.task)
        return [int(k) for k in np.flatnonzero(t[1:] != t[:-1]) + 1]

    @property
    def task_bounds(self) -> list[tuple[int, int]]:
        """[start, stop) step range of each contiguous task segment, in order."""
        edges = [0] + self.switch_steps + [self.n_steps]
        if self.n_steps == 0:
            return []
        return [(edges[i], edges[i + 1]) for i in range(len(edges) - 1)]

    @property
    def task_ids(self) -> list[int]:
        """Task index of each segment of ``task_bounds``."""
        return [int(self.task[s]) for s, _ in self.task_bounds]

    def has_trace(self, name: str) -> bool:
        """Whether the optional trace ``name`` was recorded and has a finite entry.

        Parameters
        ----------
        name : str
            One of ``OPTIONAL_TRACES`` (``'td'``, ``'u_tilde'``, ``'feedforward'``, ...).

        Returns
        -------
        bool
        """
        if name not in OPTIONAL_TRACES:
            raise ConfigError(f"unknown trace {name!r}; known: {', '.join(OPTIONAL_TRACES)}")
        a = getattr(self, name)
        return a is not None and a.size > 0 and bool(np.any(np.isfinite(a)))

    # ------------------------------------------------------------------ checks
    def validate(self) -> Record:
        """Check shapes and types; raise ConfigError naming the offending field.  Returns self."""
        if not isinstance(self.label, str):
            raise ConfigError(f"label must be a str, got {type(self.label).__name__}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ConfigError(f"seed must be an int, got {self.seed!r}")
        try:
            dt = float(self.dt)
        except (TypeError, ValueError):
            raise ConfigError(f"dt must be a positive number, got {self.dt!r}") from None
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt must be a positive number, got {self.dt!r}")
        if self.x.ndim != 2:
            raise ConfigError(f"x must have shape (K+1, n), got {self.x.shape}")
        if self.x.shape[0] < 1:
            raise ConfigError("x must hold at least the initial state")
        if self.xd.shape != self.x.shape:
            raise ConfigError(f"xd must have the shape of x {self.x.shape}, got {self.xd.shape}")
        K = self.x.shape[0] - 1
        if self.u.ndim != 2 or self.u.shape[0] != K:
            raise ConfigError(f"u must have shape (K, m) = ({K}, m) for x of {K + 1} samples, got {self.u.shape}")
        m = self.u.shape[1]
        if self.cost.shape != (K,):
            raise ConfigError(f"cost must have shape ({K},), got {self.cost.shape}")
        if self.task.shape != (K,):
            raise ConfigError(f"task must have shape ({K},), got {self.task.shape}")
        if K and self.task.dtype.kind not in "iu":
            raise ConfigError(f"task must be an integer array, got dtype {self.task.dtype}")
        for name in SCALAR_TRACES:
            a = getattr(self, name)
            if a is not None and a.shape != (K,):
                raise ConfigError(f"{name} must have shape ({K},), got {a.shape}")
        for name in VECTOR_TRACES:
            a = getattr(self, name)
            if a is not None and a.shape != (K, m):
                raise ConfigError(f"{name} must have shape ({K}, {m}), got {a.shape}")
        if self.diverged_at is not None and not (0 <= self.diverged_at <= K):
            raise ConfigError(f"diverged_at must be None or in [0, {K}], got {self.diverged_at}")
        if not isinstance(self.meta, dict):
            raise ConfigError(f"meta must be a dict, got {type(self.meta).__name__}")
        if self.probes is not None:
            if not isinstance(self.probes, Probes):
                raise ConfigError(f"probes must be None or a Probes, got {type(self.probes).__name__}")
            self.probes.validate()
            if self.probes.same_as.size != len(self.task_bounds) and K:
                raise ConfigError(f"probes.same_as has {self.probes.same_as.size} entries for {len(self.task_bounds)} task segments")
        return self

    # ------------------------------------------------------------------ persistence
    def save_npz(self, path) -> Path:
        """Write the record as a compressed .npz (no pickles; meta as a JSON string), validated first.

        Parameters
        ----------
        path : str or path-like
            The file, written under exactly this name (no suffix is added); parents are created.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        self.validate()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {
            "format_version": np.asarray(_FORMAT_VERSION),
            "label": np.asarray(self.label),
            "seed": np.asarray(int(self.seed)),
            "dt": np.asarray(float(self.dt)),
            "meta": np.asarray(json.dumps(jsonable(self.meta))),
        }
        for name in _REQUIRED_ARRAYS:
            arrays[name] = getattr(self, name)
        for name in OPTIONAL_TRACES:
            a = getattr(self, name)
            if a is not None:
                arrays[name] = a
        if self.diverged_at is not None:
            arrays["diverged_at"] = np.asarray(int(self.diverged_at))
        if self.probes is not None:
            arrays.update(self.probes.arrays())
        with open(path, "wb") as fh:  # keep the exact name (np.savez appends .npz otherwise)
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load_npz(cls, path) -> Record:
        """Read a record written by :meth:`save_npz`.

        Parameters
        ----------
        path : str or path-like
            The .npz file.

        Returns
        -------
        Record
            The record, validated.

        Raises
        ------
        ConfigError
            The file is not a Record file (the message names what is missing) or fails :meth:`validate`.
        """
        with np.load(Path(path), allow_pickle=False) as z:
            keys = set(z.files)
            missing = [k for k in ("label", "seed", "dt", *_REQUIRED_ARRAYS) if k not in keys]
            if missing:
                raise ConfigError(f"{path}: not a Record file, missing {', '.join(missing)}")
            kw = {name: z[name] for name in _REQUIRED_ARRAYS}
            for name in OPTIONAL_TRACES:
                if name in keys:
                    kw[name] = z[name]
            rec = cls(
                label=str(z["label"][()]),
                seed=int(z["seed"][()]),
                dt=float(z["dt"][()]),
                diverged_at=int(z["diverged_at"][()]) if "diverged_at" in keys else None,
                meta=json.loads(str(z["meta"][()])) if "meta" in keys else {},
                probes=Probes.from_arrays(z),
                **kw,
            )
        return rec.validate()
