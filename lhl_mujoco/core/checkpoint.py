"""The checks a controller state (``LHLController.state_dict``) passes before it is loaded.

A checkpoint is refused, with one ConfigError naming the key, unless every entry is what this
controller writes itself: the same format version and configuration (fingerprint); every array
of the same shape and dtype kind, finite, the weights within ``divergence_weights``; every counter
an integer in its range; the replay and consolidation bookkeeping consistent; the noise state a
state of the controller's generator.  Nothing is loaded before all checks pass (the step kernels
index the arrays without bounds checks, so a short array must never reach them).
"""
from __future__ import annotations

import json

import numpy as np

from lhl_mujoco.errors import ConfigError

__all__ = ["CHECKPOINT_VERSION", "MAX_STEP", "check"]

#: The checkpoint format written by ``LHLController.save`` (3: the LSPE factor, the averaging and
#: policy-iteration state, and the counters of every accumulator are stored).
CHECKPOINT_VERSION = 3
#: Largest step counter a checkpoint may carry (a 10 ms sample: ~300 years).
MAX_STEP = 10**12

_INT = (int, np.integer)


def _fail(msg: str):
    raise ConfigError(f"checkpoint: {msg}")


def _integer(s, key, low, high):
    v = s[key]
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v.item()
    if isinstance(v, bool) or not isinstance(v, _INT):
        _fail(f"{key} must be an integer, got {v!r}")
    v = int(v)
    if not low <= v <= high:
        _fail(f"{key} = {v} must be in {low}..{high}")
    return v


def check(ctrl, s: dict) -> None:
    """Raise ConfigError unless ``s`` is a state ``ctrl`` can continue from (see the module docstring).

    Parameters
    ----------
    ctrl : LHLController
        The controller that would continue.
    s : dict
        A :meth:`~lhl_mujoco.core.controller.LHLController.state_dict`.
    """
    if not isinstance(s, dict):
        _fail(f"a state is a dict of arrays and scalars, got {type(s).__name__}")
    ref = ctrl.state_dict()
    for k in ("format_version", "config_fingerprint", "n", "m", "k", "task_k", "task", "w_c", "W_a", "noise_rng"):
        if k not in s:
            _fail(f"missing {k!r} (not a checkpoint of this version, or truncated)")
    version = s["format_version"]
    if isinstance(version, np.ndarray) and version.ndim == 0:
        version = version.item()
    if isinstance(version, bool) or not isinstance(version, _INT):
        _fail("format_version and the counters must be integers")
    if int(version) != CHECKPOINT_VERSION:
        _fail(f"format version {int(version)}, this lhl_mujoco reads {CHECKPOINT_VERSION}")
    if str(s["config_fingerprint"]) != ref["config_fingerprint"]:
        _fail("written by a controller of another configuration (config fingerprint differs)")
    for k, r in ref.items():
        if k not in s:
            if r is None:  # saved as 'KEY#none', or left out
                s[k] = None
                continue
            _fail(f"missing {k!r}")
    n = _integer(s, "n", 0, 2**31)
    m = _integer(s, "m", 0, 2**31)
    if n != ctrl.n or m != ctrl.m:
        raise ConfigError(f"checkpoint is for n={n}, m={m}, controller has n={ctrl.n}, m={ctrl.m}")
    for k in ("k", "task_k", "task"):
        v = s[k]
        if isinstance(v, np.ndarray) and v.ndim == 0:
            v = v.item()
        if not isinstance(v, bool) and isinstance(v, _INT) and int(v) < 0:
            _fail(f"step counter {k} = {int(v)} must be >= 0")
    _integer(s, "k", 0, MAX_STEP)
    _integer(s, "task_k", 0, MAX_STEP)
    task = _integer(s, "task", 0, MAX_STEP)
    _noise(ctrl, s["noise_rng"])
    c, cc, ac = ctrl.config, ctrl.config.critic, ctrl.config.actor
    lim = c.divergence_weights
    # every array: the reference's shape and dtype kind, finite
    for key, r in ref.items():
        if not isinstance(r, np.ndarray) or key.startswith("pi_"):  # the evaluation block's arrays: below
            continue
        v = s[key]
        if v is None:
            if "/anchor_" in key:
                continue  # checked with tasks_consolidated below
            _fail(f"missing {key!r}")
        if not isinstance(v, np.ndarray):
            v = np.asarray(v)
        if v.dtype.kind not in ("fiu" if r.dtype.kind == "f" else "iu") or v.shape != r.shape:
            _fail(f"{key} has shape {v.shape} (dtype {v.dtype}), the controller needs {r.shape} ({r.dtype})")
        if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
            _fail(f"{key} contains NaN/inf")
    for key in [k for k in ref if k in ("w_c", "W_a") or k.startswith(("V_c", "V_a")) or "/anchor_" in k]:
        v = s[key]
        if v is not None and np.size(v) and float(np.max(np.abs(v))) > lim:
            _fail(f"{key} reaches |w| = {float(np.max(np.abs(v))):.3g} > divergence_weights {lim:.3g}")
    rank = np.asarray(s["rank"], float)
    p = ctrl.cfeat.dim
    if not (rank[0] == int(rank[0]) and 0 <= rank[0] <= p):
        _fail(f"rank[0] = {float(rank[0]):g} must be an integer in 0..{p} (the replay stack's rank)")
    if not rank[1] >= 0:
        _fail(f"rank[1] = {float(rank[1]):g} must be >= 0 (the replay stack's smallest singular value)")
    # the actor's iterate average and evaluation block
    win = ac.learn_window
    _integer(s, "W_cnt", 0, (win[1] - win[0]) if (win and ac.average_start >= 0) else 0)
    _integer(s, "pi_n", 0, max(ac.pi_block - 1, 0))
    for key, shape in (("pi_X", (ctrl.d,)), ("pi_X1", (ctrl.d,)), ("pi_G", (ctrl.d, m)), ("pi_u", (m,))):
        v = np.asarray(s[key])
        if v.shape != (int(s["pi_n"]),) + shape or (v.size and (v.dtype.kind not in "fiu" or not np.all(np.isfinite(v)))):
            _fail(f"{key} has shape {v.shape}, the controller needs {(int(s['pi_n']),) + shape}, finite")
    if float(np.max(np.abs(s["W_sum"]), initial=0.0)) > lim * max(int(s["W_cnt"]), 1):
        _fail(f"W_sum is past {int(s['W_cnt'])} weights of at most divergence_weights {lim:.3g}")
    # the replay stack / sums
    if ctrl.buffer is not None:
        cap = ctrl.buffer.capacity
        size = _integer(s, "buffer/size", 0, cap)
        _integer(s, "buffer/next_slot", 0, cap - 1)
        _integer(s, "buffer/admitted", size, MAX_STEP)
    if ctrl.sums is not None:
        rho = ctrl.sums.rho
        ne = s["sums/n_eff"]
        ne = ne.item() if isinstance(ne, np.ndarray) and ne.ndim == 0 else ne
        top = 1.0 / (1.0 - rho)
        if isinstance(ne, bool) or not isinstance(ne, (float, int, np.floating, np.integer)) or not (0.0 <= float(ne) <= top * (1 + 1e-9)):
            _fail(f"sums/n_eff = {ne!r} must be a number in [0, 1 / (1 - rho)] = [0, {top:g}]")
        rs = s["sums/rscale"]
        rs = rs.item() if isinstance(rs, np.ndarray) and rs.ndim == 0 else rs
        top_r = np.sqrt(ctrl.tolerance) * top
        if isinstance(rs, bool) or not isinstance(rs, (float, int, np.floating, np.integer)) or not (0.0 <= float(rs) <= top_r * (1 + 1e-9)):
            _fail(f"sums/rscale = {rs!r} must be a number in [0, sqrt(tau) / (1 - rho)] = [0, {top_r:g}]")
        L = np.asarray(s["sums/chol"], float)
        if float(rs) > 0 and (np.any(np.tril(L, -1) != 0.0) or not np.all(np.diag(L) > 0.0)):
            _fail("sums/chol is not an upper Cholesky factor with a positive diagonal")
        for key in ("sums/Sff",):
            S = np.asarray(s[key], float)
            if not np.allclose(S, S.T, rtol=1e-9, atol=1e-9 * max(float(np.max(np.abs(S), initial=0.0)), 1e-300)):
                _fail(f"{key} is not symmetric")
        # critic.ee_block 'u0' (D33): the sums run over the unpinned features; a pinned one's rows are zero
        bad = ctrl.sums.pinned_entries({k: s[f"sums/{k}"] for k in ("Sff", "Sfd", "SfL", "chol")})
        if bad is not None:
            _fail(f"sums/{bad} is nonzero in a pinned e-e feature's row or column (critic.ee_block 'u0', D33): "
                  "not a state of this controller")
    # consolidation bookkeeping
    for prefix, obj in (("critic_ewc", ctrl.critic_ewc), ("actor_ewc", ctrl.actor_ewc)):
        t = _integer(s, f"{prefix}/tasks_consolidated", 0, task)
        for i in range(len(obj.acc)):
            _integer(s, f"{prefix}/acc_count_{i}", 0, MAX_STEP)
            key, anchor = f"{prefix}/anchor_{i}", s[f"{prefix}/anchor_{i}"]
            if (anchor is None) != (t == 0):
                _fail(f"{key} must be present exactly when a task was consolidated ({t} so far)")
            if anchor is not None:
                a, shape = np.asarray(anchor), obj.anchor_values[i].shape
                if a.dtype.kind not in "fiu" or a.shape != shape:
                    _fail(f"{key} has shape {a.shape} (dtype {a.dtype}), the controller needs {shape} (float64)")
                if not np.all(np.isfinite(a)):
                    _fail(f"{key} contains NaN/inf")
                if a.size and float(np.max(np.abs(a))) > lim:
                    _fail(f"{key} reaches |w| = {float(np.max(np.abs(a))):.3g} > divergence_weights {lim:.3g}")
            if np.any(np.diagonal(np.atleast_2d(s[f"{prefix}/fisher_{i}"])) < 0) if obj.acc[i].full else np.any(np.asarray(s[f"{prefix}/fisher_{i}"]) < 0):
                _fail(f"{prefix}/fisher_{i} has a negative diagonal (a Fisher matrix is positive semidefinite)")
    if cc.ewc is False and int(s["critic_ewc/tasks_consolidated"]) != 0:
        _fail("critic_ewc/tasks_consolidated must be 0 without critic.ewc")
    if ac.consolidation is False and int(s["actor_ewc/tasks_consolidated"]) != 0:
        _fail("actor_ewc/tasks_consolidated must be 0 without actor.consolidation")


def _noise(ctrl, text) -> None:
    """The probing noise's generator state: JSON of a state of the controller's bit generator."""
    try:
        state = json.loads(str(text))
    except (TypeError, ValueError) as exc:
        _fail(f"noise_rng is not the JSON of a generator state ({type(exc).__name__}: {str(exc).splitlines()[0]})")
    name = type(ctrl.noise_rng.bit_generator).__name__
    if not isinstance(state, dict) or state.get("bit_generator") != name:
        _fail(f"noise_rng is not a state of the {name} generator")
    try:
        type(ctrl.noise_rng.bit_generator)().state = state
    except (TypeError, ValueError, KeyError, OverflowError) as exc:
        _fail(f"noise_rng is not a valid {name} state ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})")
