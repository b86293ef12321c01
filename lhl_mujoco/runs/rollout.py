"""The closed loop: one controller on one plant over one reference schedule.

Per 10 ms sample k:  u(k) = controller.act(x(k), x_d(k));  x(k+1) = plant.step(u(k));
controller.learn(...);  at the first step of a new task, controller.task_switch() first.
Everything is written into a :class:`~lhl_mujoco.runs.record.Record`; a divergence (a non-finite or
runaway state, a diverged controller, a plant that blew up, a MuJoCo fatal error such as an arena
too small for the contacts) ends the run early with ``diverged_at`` set and the arrays NaN-padded,
so what was computed before is kept.  MuJoCo's warnings go into ``record.meta["mujoco_warnings"]``,
not into ``MUJOCO_LOG.TXT`` (:mod:`lhl_mujoco.plants.mjlog`); a fatal error inside the compiled
loop, which cannot be caught there, ends the process through :func:`~lhl_mujoco.plants.mjlog.fatal_errors`
(a pool's parent reruns that rollout on the Python route, :func:`~lhl_mujoco.plants.native.python_route`,
where it is caught).
"""
from __future__ import annotations

import contextlib
import inspect
import math

import mujoco
import numpy as np

from lhl_mujoco.backends.numba_loop import NativeLoop
from lhl_mujoco.core.problem import PAPER_X0, stage_cost
from lhl_mujoco.errors import DIVERGED, ConfigError
from lhl_mujoco.plants.mjlog import capture_warnings, fatal_errors
from lhl_mujoco.plants.native import loop_handles, native_ready
from lhl_mujoco.runs.baselines import PDController
from lhl_mujoco.runs.record import Record

__all__ = ["rollout"]

#: On the callback route, run the learning controller's samples as one compiled loop where it can
#: (lhl_mujoco.backends.numba_loop; the same record up to rounding); False: every sample in Python
NATIVE = True


def _reason(exc) -> str:
    """A divergence's reason in the record: the exception's message, a MuJoCo error named as one."""
    return f"MuJoCo fatal error: {exc}" if isinstance(exc, mujoco.FatalError) else str(exc)


def _takes_trace(learn) -> bool:
    """Whether ``learn`` accepts ``trace=`` (LHLController.learn does; a user's learner may not)."""
    try:
        return "trace" in inspect.signature(learn).parameters
    except (TypeError, ValueError):
        return False


def rollout(plant, controller, schedule, x0=None, *, label: str = "", seed: int = 0, progress=None,
            divergence_state: float = 1e3, callback_route: bool = False, Q=None, R=None, probe=None,
            diagnose=None) -> Record:
    """Run ``controller`` on ``plant`` over ``schedule`` and return the record.

    Each sample: ``u = controller.act(x, xd, xd_next)``, one plant step, then
    ``controller.learn(...)`` where the controller learns; ``controller.task_switch()`` at each
    switch of the schedule.  A divergence (:data:`~lhl_mujoco.errors.DIVERGED`) ends the run early
    and is kept in the record (``diverged_at``, NaN-padded traces), not raised.

    Parameters
    ----------
    plant : Plant
        The plant to run (reset to ``x0`` first).
    controller : object
        An :class:`~lhl_mujoco.core.controller.LHLController` or a context controller of
        :mod:`lhl_mujoco.runs.baselines`: anything with ``act(x, xd, xd_next)``; ``learn`` and
        ``task_switch`` are used when present.
    schedule : ReferenceSchedule
        The tasks and their references; its ``dt`` is the record's.
    x0 : array_like of shape (n,), optional
        Initial state; default the paper's x0 of Section IV.
    label : str
        Name of the controller in the record (tables and legends).
    seed : int
        The seed the controller was made with, stored in the record (the rollout draws nothing).
    progress : callable, optional
        Called with 1 after every sample (a tqdm ``update``).
    divergence_state : float
        The run counts as diverged when any |x| entry exceeds this (default 1e3).
    callback_route : bool
        Drive a MuJoCo plant through its control callback (the controller runs inside mj_step,
        latched once per sample) instead of writing data.ctrl (default False).
    Q, R : array_like, optional
        Weights the record's cost (7) is scored with; default the controller's ``Q``, ``R``
        (I and 0.01 I when it has none).
    probe : Prober, optional
        A :class:`~lhl_mujoco.runs.probes.Prober` (on a plant of its own), called with the
        controller at its checkpoints and before each switch; its result becomes ``record.probes``.
    diagnose : Diagnoser, optional
        A :class:`~lhl_mujoco.runs.diagnostics.Diagnoser` (on a plant of its own), shown each
        transition of its ``steps`` after the controller learned from it; its result becomes
        ``record.meta["diagnostics"]``.

    Returns
    -------
    Record
        States, references, controls, stage costs, tasks and the learning traces, per sample.

    Raises
    ------
    ConfigError
        The schedule's state size differs from the plant's, or ``callback_route`` on a non-MuJoCo plant.
    """
    K = schedule.total_steps
    n, m = plant.n, plant.m
    if schedule.n_state != n:
        raise ConfigError(f"schedule references have {schedule.n_state} states but the plant has n={n}")
    xd = schedule.xd_array()
    xd_next = schedule.xd_next_array()  # the reference each transition continues (differs at switches)
    task = schedule.task_array()
    x0 = np.array(PAPER_X0 if x0 is None else x0, dtype=float)
    X = np.full((K + 1, n), np.nan)
    U = np.full((K, m), np.nan)
    td = np.full(K, np.nan)
    ut = np.full((K, m), np.nan)
    ff = np.full((K, m), np.nan)
    cn = np.full(K, np.nan)
    an = np.full(K, np.nan)
    rank = np.full(K, np.nan)
    smin = np.full(K, np.nan)
    iters = np.full(K, np.nan)
    X[0] = plant.reset(x0)
    diverged_at = None
    reason = None
    learn = getattr(controller, "learn", None)
    act = controller.act
    limit = getattr(plant, "limit_policy", None)
    if limit is not None:  # actuator limits: record, cost and learning see the control MuJoCo applied
        act = limit(act)
    task_switch = getattr(controller, "task_switch", None)
    switch = sorted(s for s in set(schedule.switch_steps) if 0 <= s < K)
    next_switch = switch.pop(0) if switch else -1
    # probe checkpoints (the frozen controller before step k) and task ends (before each switch, and K)
    probe_at = probe.checkpoints(K) if probe is not None else []
    next_probe = probe_at.pop(0) if probe_at else -1
    diag_at = diagnose.steps(K) if diagnose is not None else []
    next_diag = diag_at.pop(0) if diag_at else -1
    # per-step row views made once (indexing a 2-D array builds a new view every time)
    xd_rows, xdn_rows = list(xd[:K]), list(xd_next[:K])
    isfinite = math.isfinite
    lim = divergence_state
    k = 0
    put = None
    if learn is not None and _takes_trace(learn):
        def put(E, u_tilde, iterations, critic_norm, actor_norm, replay_rank, replay_sigma_min, feedforward):
            # learn(..., trace=put): the diagnostics of step k straight into the record's arrays
            td[k] = E
            ut[k] = u_tilde
            ff[k] = feedforward
            cn[k] = critic_norm
            an[k] = actor_norm
            rank[k] = replay_rank
            smin[k] = replay_sigma_min
            iters[k] = iterations
    stack = contextlib.ExitStack()
    mj_warnings = stack.enter_context(capture_warnings())
    stack.enter_context(fatal_errors())
    cb = None
    xdk = xdn = None
    if callback_route:
        if not hasattr(plant, "controlled_by"):
            raise ConfigError(f"callback_route needs a MuJoCo plant, got {type(plant).__name__}")
        # the controller runs inside mj_step as MuJoCo's control callback, latched per sample
        cb = stack.enter_context(plant.controlled_by(lambda t, x: act(x, xdk, xdn)))
    suspended = cb.suspended if cb is not None else contextlib.nullcontext
    native, native_why = None, "callback_route is off"
    if cb is not None:
        pd = controller.K if type(controller) is PDController else None
        native, native_why = NativeLoop.prepare(controller, *loop_handles(plant, None if pd is not None else controller), pd_gain=pd, traces={
            "X": X, "U": U, "feedforward": ff, "td": td, "u_tilde": ut, "critic_norm": cn, "actor_norm": an,
            "inner_iterations": iters, "replay_rank": rank, "replay_sigma_min": smin}, xd=xd[:K], xd_next=xd_next[:K],
            divergence_state=divergence_state) if NATIVE else (None, "lhl_mujoco.runs.rollout.NATIVE is off")
    x = X[0]
    k = 0
    skip = -1  # a sample the compiled loop handed back runs here, in Python
    with stack:
            while k < K:
                xdk, xdn = xd_rows[k], xdn_rows[k]
                if k == next_probe:
                    next_probe = probe_at.pop(0) if probe_at else -1
                    with suspended():  # the probe steps a plant of its own: no firings of this loop's callback
                        probe.checkpoint(k, controller)
                if k == next_switch:
                    if probe is not None:
                        with suspended():
                            probe.task_end(k, controller)
                    next_switch = switch.pop(0) if switch else -1
                    if task_switch is not None:
                        task_switch()
                if native is not None and k != skip:
                    # samples k .. before the next probe / switch, up to a diagnostics step, as one compiled loop
                    stop = min([K] + [v for v in (next_probe, next_switch) if v > k] + ([next_diag + 1] if next_diag >= k else []))
                    with suspended():
                        k1, fail, replay = native.run(k, stop) if native_ready() else (k, None, True)
                    if progress is not None:
                        for _ in range(k1 - k):
                            progress(1)
                    if fail is not None:
                        k = k1
                        try:
                            fail()
                        except (*DIVERGED, mujoco.FatalError) as exc:
                            diverged_at, reason = k, _reason(exc)
                            X[k + 1:] = np.nan
                            U[k:] = np.nan
                            break
                    if k1 - 1 == next_diag and k1 > k:
                        next_diag = diag_at.pop(0) if diag_at else -1
                        j = k1 - 1
                        diagnose.observe(j, controller, X[j], xd_rows[j], U[j], X[k1], xdn_rows[j])
                    if replay or k1 == k:
                        skip = k1  # that sample runs in Python, which words what stopped the compiled loop
                    if k1 > k:
                        k = k1
                        x = X[k]
                        continue
                try:
                    if cb is not None:
                        X[k + 1] = cb.step()
                        U[k] = cb.last_control
                        u = U[k]
                    else:
                        U[k] = act(x, xdk, xdn)
                        u = U[k]
                        X[k + 1] = plant.step(u)
                    x1 = X[k + 1]
                    # the numpy test decides; a sufficient one on plain floats goes first (~0.4 us
                    # against ~4 us): a finite sum has no NaN/inf term, then max/min bound every entry
                    v = x1.tolist()
                    if not (isfinite(sum(v)) and max(v) <= lim and min(v) >= -lim) and (
                            not np.all(np.isfinite(x1)) or np.max(np.abs(x1)) > lim):
                        raise FloatingPointError(f"state left |x| <= {divergence_state:g}: {x1}")
                    if put is not None:
                        learn(x, xdk, u, x1, xdn, trace=put)
                    elif learn is not None:
                        d = learn(x, xdk, u, x1, xdn)
                        td[k] = d["td"]
                        ut[k] = d["u_tilde"]
                        ff[k] = d["feedforward"]
                        cn[k], an[k] = d["critic_norm"], d["actor_norm"]
                        rank[k], smin[k] = d["replay_rank"], d["replay_sigma_min"]
                        iters[k] = d["inner_iterations"]
                    if k == next_diag:
                        next_diag = diag_at.pop(0) if diag_at else -1
                        diagnose.observe(k, controller, x, xdk, u, x1, xdn)
                except (*DIVERGED, mujoco.FatalError) as exc:
                    diverged_at, reason = k, _reason(exc)
                    X[k + 1:] = np.nan
                    U[k:] = np.nan
                    break
                x = x1
                k += 1
                if progress is not None:
                    progress(1)
            if probe is not None and diverged_at is None:
                with suspended():
                    probe.checkpoint(K, controller)
                    probe.task_end(K, controller)
    e = X[:-1] - xd[:-1]
    Q = getattr(controller, "Q", np.eye(n)) if Q is None else np.asarray(Q, float)
    R = getattr(controller, "R", 0.01 * np.eye(m)) if R is None else np.asarray(R, float)
    cost = stage_cost(e, U, Q, R)
    rec = Record(label=label, seed=seed, dt=schedule.dt, x=X, xd=xd, u=U, cost=cost, task=task,
                 td=td, u_tilde=ut, critic_norm=cn, actor_norm=an, replay_rank=rank, replay_sigma_min=smin,
                 feedforward=ff, inner_iterations=iters, diverged_at=diverged_at,
                 probes=None if probe is None else probe.result(),
                 meta={"divergence_reason": reason, "native_loop": "on" if native is not None else f"off: {native_why}",
                       "mujoco_warnings": mj_warnings.meta()})
    if diagnose is not None:
        rec.meta["diagnostics"] = diagnose.result(rec)
    return rec
