"""The LHL optimal adaptive tracking controller of Section III, composed from the laws.

One sample k of the closed loop (see rollout.py):

    u(k)   = controller.act(x(k), x_d(k))                 policy: u0, actor (24)/(36), noise
    x(k+1) = plant.step(u(k))
    controller.learn(x(k), x_d(k), u(k), x(k+1), x_d(k+1))
             critic: TD error (14), time-driven law (21) or LSPE (D13), replay (19)-(22),
                     L inner iterations (23), consolidation (32)/(33)
             actor:  u* (10), input error (25), law (29)/(37), consolidation (D18)
    at a task switch: controller.task_switch()            anchors and Fisher, (31)-(33)

The state size n and input size m come from the plant; ``input_matrix(x) -> g(x)`` (n, m) is
the only model knowledge the controller gets (eq (1): f unknown, g known).

The step is written once, in :mod:`lhl_mujoco.core.step` (kernels of the compiled numpy subset,
:mod:`lhl_mujoco.core.kernel`), and runs on a *backend*: ``'numba'`` (the default) compiles those
kernels, ``'numpy'`` runs them as Python -- the readable reference; results agree to rounding
(tests/backends/test_fast.py).  Everything the controller learns and counts lives in one
:class:`ControllerState` (``controller.state``), whose arrays the kernels update in place; the
backend is a run option, not part of the science config.
"""
from __future__ import annotations

import hashlib
import json
import math
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lhl_mujoco.core import checkpoint, laws
from lhl_mujoco.core import step as kernels
from lhl_mujoco.core.checkpoint import CHECKPOINT_VERSION
from lhl_mujoco.core.checks import check_weight, pd_gain
from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.consolidation import OnlineEWC
from lhl_mujoco.core.laws import lspe_zero_feature_ridge, proximal_factor
from lhl_mujoco.core.networks import ACTOR_AFFINE, ACTOR_MLP, ACTOR_RBF, ACTOR_REFERENCE, CRITIC_CODES, MLPFeatures, actor_features, critic_features
from lhl_mujoco.core.problem import DT
from lhl_mujoco.core.replay import ReplayBuffer, ReplaySums
from lhl_mujoco.errors import ConfigError, ConfigTypeError, ControllerDiverged

__all__ = ["BACKENDS", "CHECKPOINT_VERSION", "DEFAULT_BACKEND", "DIAGNOSTICS", "ControllerState", "LHLController"]

#: The backends that can run the step: 'numba' compiles the kernels of core.step, 'numpy' runs them as Python.
BACKENDS = ("numba", "numpy")
DEFAULT_BACKEND = "numba"

#: learn()'s diagnostics, in the order learn(..., trace=f) passes them to f.
DIAGNOSTICS = ("td", "u_tilde", "inner_iterations", "critic_norm", "actor_norm", "replay_rank", "replay_sigma_min",
               "feedforward")
NOISE_BLOCK = 256  # probing-noise samples drawn per call of the generator (the same stream as one per step)

_ND = np.ndarray
_F64 = np.dtype(np.float64)
_S8 = (8,)  # the strides of a contiguous 1-D float64 array
_REBIND = frozenset({"w_c", "W_a", "V_c", "V_a", "buffer", "sums", "critic_ewc", "actor_ewc", "W_sum", "W_cnt"})


@dataclass(eq=False)
class ControllerState:
    """The controller's learnable state and counters: what every backend reads and writes.

    The step updates the arrays in place and holds references to them, bound once per ``epoch``:
    a task switch, a checkpoint load and the controller's setters (``controller.w_c = ...``) bump
    it.  Whoever assigns an array field of the state directly bumps ``epoch`` too.

    Attributes
    ----------
    w_c : numpy.ndarray
        The critic's output weights, (13)/(34).
    W_a : numpy.ndarray
        The actor's output weights, (24)/(36).
    V_c, V_a : list of numpy.ndarray
        The critic's and the actor's hidden weights (the networks' own lists).
    buffer : ReplayBuffer or None
        The replay stack (19)-(22) of the gradient critic.
    sums : ReplaySums or None
        The forgetting sums of the LSPE critic (D13).
    critic_ewc, actor_ewc : OnlineEWC
        Consolidation (31)-(33), and the actor's (D18).
    k, task_k, task : int
        The global step, the step within the current task, the task index.
    rank : tuple of (int, float)
        (rank, sigma_min) of the replay stack at the last check.
    feedforward : numpy.ndarray or None
        u_hat of the last act().
    epoch : int
        Bumped whenever an array is replaced, so a backend binds again.
    W_sum, W_cnt : numpy.ndarray or None
        ``actor.average_from``: the running sum of W_a in the window and its count.
    pi_data : list
        ``actor.pi_block``: (X_a, X_a(k+1), G, u_applied) of the current block.
    """

    w_c: np.ndarray  # critic output weights, (13)/(34)
    W_a: np.ndarray  # actor output weights, (24)/(36)
    V_c: list  # critic hidden weights: the critic network's own list (cfeat.weights)
    V_a: list  # actor hidden weights (afeat.weights)
    buffer: ReplayBuffer | None  # the replay stack (19)-(22) of the gradient critic
    sums: ReplaySums | None  # the forgetting sums of the LSPE critic (D13)
    critic_ewc: OnlineEWC  # consolidation (31)-(33)
    actor_ewc: OnlineEWC  # the actor's consolidation (D18)
    k: int = 0  # global step
    task_k: int = 0  # step within the current task
    task: int = 0
    rank: tuple = (0, 0.0)  # (rank, sigma_min) of the replay stack at the last check
    feedforward: np.ndarray | None = None  # u_hat of the last act()
    epoch: int = 0
    W_sum: np.ndarray | None = None  # actor.average_from: running sum of W_a in the window
    W_cnt: np.ndarray | None = None  # its count (a 1-element array)
    pi_data: list = field(default_factory=list)  # actor.pi_block: (X_a, X_a(k+1), G, u_applied) of the block


def _set_state(name: str):
    def setter(self, v):
        setattr(self.state, name, v)
        if name in _REBIND:
            self.state.epoch += 1  # a replaced array: the step binds again
    return setter


def _state_attr(name: str):
    return property(lambda self: getattr(self.state, name), _set_state(name), doc=f"``self.state.{name}``")


def _vector(v):
    """``v`` as a C-contiguous float64 array, unchanged when it is one already (the compiled step
    takes exactly that type)."""
    if type(v) is _ND and v.dtype is _F64 and v.flags.c_contiguous:
        return v
    return np.ascontiguousarray(v, dtype=np.float64)


def factor_tolerance(rho: float, p: int, tolerance: float = 0.0) -> float:
    """tau of ``critic.lspe_tolerance`` (D32): the regulariser inside the LSPE preconditioner's factor
    stays within a factor sqrt(tau) of the exact one either way.  0 picks max(1.21, rho^(-p/20)):
    within 10 % up to p ~ 90 features at rho = 0.98 (a refactorisation every 9 samples), and for
    larger p at least p/20 samples between refactorisations, so that their p^3/3 flops cost at most
    ~7 p^2 per sample (the 11 inner steps of L = 10 cost ~22 p^2)."""
    if tolerance:
        return float(tolerance)
    if not 0.0 < rho < 1.0:
        return 1.0
    return max(1.21, rho ** (-p / 20.0))


class LHLController:
    """The LHL-OAT controller (Section III) for one plant.

    Parameters
    ----------
    config : ControllerConfig
        The science configuration (a preset, :func:`lhl_mujoco.get_preset`, or a variant of one).
    plant : Plant, optional
        Gives the state size ``n``, the input size ``m`` and the known input matrix g(x) of (1)
        (``plant.input_matrix``).  Without a plant, pass ``n``, ``m`` and ``input_matrix``.
    seed : int
        Seeds the initial weights and the probing noise (the same noise for every variant of a seed).
    *legacy
        The deprecated positional form ``(config, n, m, input_matrix, seed)``: ``plant`` and ``seed``
        then hold n and m, and these the input matrix and the seed (a DeprecationWarning says so).
    n, m : int, optional, keyword-only
        State and input sizes, for a controller without a Plant object.
    input_matrix : callable, optional, keyword-only
        ``input_matrix(x) -> g(x)`` of shape (n, m), without a Plant object.
    backend : {'numba', 'numpy'}, keyword-only
        Who runs the step: the compiled kernels (default) or the same kernels as Python (the
        reference).  ``controller.backend`` says which runs.
    """

    w_c, W_a, buffer, sums = _state_attr("w_c"), _state_attr("W_a"), _state_attr("buffer"), _state_attr("sums")
    critic_ewc, actor_ewc = _state_attr("critic_ewc"), _state_attr("actor_ewc")
    k, task_k, task = _state_attr("k"), _state_attr("task_k"), _state_attr("task")

    def __init__(self, config: ControllerConfig, plant=None, seed: int = 0, *legacy, n: int | None = None,
                 m: int | None = None, input_matrix=None, backend: str = DEFAULT_BACKEND):
        if not isinstance(config, ControllerConfig):
            raise ConfigTypeError(f"config must be a ControllerConfig, got {type(config).__name__}")
        if isinstance(plant, (int, np.integer)) and not isinstance(plant, bool):
            # LHLController(config, n, m, input_matrix, seed): the signature before the plant was passed
            warnings.warn("LHLController(config, n, m, input_matrix, seed) is deprecated; use LHLController(config, plant, seed) "
                          "or LHLController(config, n=..., m=..., input_matrix=..., seed=...)", DeprecationWarning, stacklevel=2)
            if not legacy:
                raise ConfigTypeError("LHLController(config, n, m, input_matrix, seed): input_matrix missing")
            n, m, input_matrix = int(plant), int(seed), legacy[0]
            seed = legacy[1] if len(legacy) > 1 else 0
            plant = None
        elif legacy:
            raise ConfigTypeError(f"LHLController takes config, plant and seed positionally, got {2 + len(legacy) + 1} arguments")
        if plant is not None:
            if n is not None or m is not None or input_matrix is not None:
                raise ConfigTypeError("pass either a plant or n, m and input_matrix, not both")
            n, m, input_matrix = plant.n, plant.m, plant.input_matrix
        if n is None or m is None or input_matrix is None:
            raise ConfigTypeError("LHLController needs a plant, or n, m and input_matrix (keywords)")
        # the sample time of the kinematic model A_kin (critic.ee_block, actor.target; D33)
        dt = getattr(plant, "dt", None) or getattr(getattr(input_matrix, "__self__", None), "dt", None)
        self.dt = float(dt) if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0 else DT
        if not callable(input_matrix):
            raise ConfigTypeError(f"input_matrix must be callable as input_matrix(x) -> g(x), got {type(input_matrix).__name__}")
        n, m = int(n), int(m)
        if n % 2 or n <= 0 or m <= 0:
            raise ConfigError(f"state size n must be even (positions, velocities) and m > 0, got n={n}, m={m}")
        if len(config.Q) != n:
            raise ConfigError(f"config Q has {len(config.Q)} diagonal entries but the plant state has n={n}")
        if len(config.R) != m:
            raise ConfigError(f"config R has {len(config.R)} diagonal entries but the plant has m={m} inputs")
        self.config = c = config
        self.n, self.m, self.d = n, m, 2 * n
        self.input_matrix = input_matrix
        self.seed = int(seed)
        self.Q = check_weight(c.Q, n, "Q", definite=False)
        self.R = check_weight(c.R, m, "R", definite=True)
        self.broken = None  # why the controller diverged (act / learn then refuse), None while healthy
        self.R_inv = np.linalg.inv(self.R)
        self.K0 = pd_gain(c.kp, c.kd, n, m)  # u0 = -K0 e
        rng = np.random.default_rng([self.seed, 0])
        self.noise_rng = np.random.default_rng([self.seed, 1])  # same noise for every variant of one seed
        cc, ac = c.critic, c.actor
        # critic (13)/(34): J = w_c^T phi_c(X_a)
        if cc.kind == "quadratic":
            self.cfeat = critic_features(cc, self.d)
        else:
            self.cfeat = MLPFeatures(self.d, cc.hidden, cc.activation, rng, cc.init_range, cc.input_bias)
        w_c = rng.uniform(*cc.output_init_range, size=self.cfeat.dim)
        # actor (24)/(36): u_hat = W_a^T phi_a(X_a)
        self.afeat = actor_features(ac, self.d, rng)
        W_a = rng.uniform(*ac.output_init_range, size=(self.afeat.dim, m))
        self.B_c = [np.full(V.shape[1], cc.B) for V in self.cfeat.weights]
        self.B_a = [np.full((V.shape[1], m), ac.B) for V in self.afeat.weights]
        # replay (19)-(22)
        buffer = ReplayBuffer(cc.replay_capacity, self.d, cc.replay_tolerance) if cc.law == "gradient" else None
        # critic.ee_block 'u0' (D33): the pinned e-e monomials, and the features the LSPE sums run over
        if cc.ee_block == "u0":
            self._ee_idx, self._free = kernels.critic_free_features(self.cfeat.iu[0], self.cfeat.iu[1], n, self.cfeat.dim, True)
        else:
            self._ee_idx, self._free = np.zeros(1, np.int64), np.arange(self.cfeat.dim, dtype=np.int64)
        sums = ReplaySums(self.cfeat.dim, cc.replay_rho if cc.replay else 0.0, free=self._free,
                          pinned_ridge=lspe_zero_feature_ridge(cc.lspe_delta, cc.lspe_ridge == "diagonal")) if cc.law == "lspe" else None
        self.tolerance = factor_tolerance(sums.rho, self.cfeat.dim, cc.lspe_tolerance) if sums is not None else 1.0
        # consolidation (31)-(33) and the actor extension
        nv = len(self.cfeat.weights)
        critic_ewc = OnlineEWC([w_c.shape] + [V.shape for V in self.cfeat.weights], [True] + [False] * nv,
                               [cc.lambda_w] + [cc.lambda_v] * nv, cc.ewc_decay)
        actor_ewc = OnlineEWC([W_a.shape], [True], [ac.lambda_a], ac.consolidation_decay)
        self.state = ControllerState(w_c, W_a, self.cfeat.weights, self.afeat.weights, buffer, sums, critic_ewc, actor_ewc,
                                     W_sum=np.zeros_like(W_a), W_cnt=np.zeros(1, np.int64))
        # actor.window_solve (D37): the window's sums (not checkpointed: a state loaded inside a window
        # solves over the samples after the load)
        q_a = self.afeat.dim
        self._S_pp, self._S_pt, self._S_cnt = np.zeros((q_a, q_a)), np.zeros((q_a, m)), np.zeros(1, np.int64)
        # steps between rank checks of the replay stack; every step where the rank gates the replay
        # (replay_gate 'full-rank', Theorem 1), so a held value never decides whether to replay
        self.rank_every = 1 if cc.replay_gate == "full-rank" else int(cc.rank_every)
        dt = getattr(getattr(input_matrix, "__self__", None), "paper_arm_input_dt", None)
        self._g_dt = float(dt() or 0.0) if callable(dt) and (n, m) == (4, 2) else 0.0
        self._out, self._ut = np.zeros(4), np.zeros(m)
        self._nz, self._nz_i, self._nz_state = None, NOISE_BLOCK, None
        self._bound = -1  # the state epoch the step's context was built for
        self.backend = None
        self.use_backend(backend)

    # ------------------------------------------------------------------ backends
    def use_backend(self, name: str) -> LHLController:
        """Run the step on backend ``name`` ('numba' or 'numpy') from the current state on; returns
        the controller.  The state is the same object whichever backend runs.

        Parameters
        ----------
        name : {'numba', 'numpy'}
            The backend.

        Returns
        -------
        LHLController
            This controller.
        """
        if name not in BACKENDS:
            raise ConfigError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}")
        if name == "numpy":
            self._compiled = None
        else:
            # the one lazy import of a layer below: core stays free of numba until a compiled step is asked for
            from lhl_mujoco.backends import compiled_step

            self._compiled = compiled_step(name)
        self.backend = name
        self._bound = -1
        return self

    def attach_step(self, step, name: str):
        """Compatibility: ``lhl_mujoco.backends.attach`` before the step was written once; the same
        as :meth:`use_backend` (``step`` is ignored).

        Parameters
        ----------
        step : object or None
            Ignored except that None selects the numpy reference.
        name : str
            The backend otherwise.

        Returns
        -------
        LHLController
        """
        return self.use_backend("numpy" if step is None else name)

    def _bind(self):
        """Build the step's context from the current state (after a task switch, a checkpoint load
        or a replaced array), and the backend's act / learn for it."""
        self._bag = self._context()
        self._g_scratch = self._bag.g
        self._pi = self.config.actor.pi_block > 0
        if self._compiled is None:
            self._ctx, self._act_fn, self._learn_fn = self._bag, kernels.act_step, kernels.learn_step
        else:
            self._ctx, self._act_fn, self._learn_fn = self._compiled.bind(self._bag)
        self._bound = self.state.epoch

    def __getstate__(self):
        # copy.deepcopy / pickle: the context holds references into the state (a copy would not
        # share them) and compiled objects; the copy builds its own on first use
        d = dict(self.__dict__)
        for k in ("_bag", "_ctx", "_act_fn", "_learn_fn", "_compiled"):
            d.pop(k, None)
        d["_bound"] = -1
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        self.use_backend(d["backend"])

    def _context(self) -> kernels.StepContext:
        """The constants, state references and scratch the kernels get (:data:`lhl_mujoco.core.step.FIELDS`)."""
        c, cc, ac, st = self.config, self.config.critic, self.config.actor, self.state
        n, m, d = self.n, self.m, self.d
        cf, af = self.cfeat, self.afeat
        p, q = cf.dim, af.dim
        z2, z1, zi = np.zeros((1, 1)), np.zeros(1), np.zeros(1, np.int64)
        mlp_c = cc.kind == "mlp"
        Vc = list(st.V_c)
        Va = list(st.V_a)
        nvc, nva = len(Vc), len(Va)
        tl_c, tl_a = max(2, nvc), max(2, nva)  # tuples of one length: one compiled step for networks up to 2 layers

        def pad(arrays, length, dummy):
            return tuple(arrays) + (dummy,) * (length - len(arrays))

        ew, aw = st.critic_ewc, st.actor_ewc
        cacc = [a.sum for a in ew.acc]
        wc = max([d + 1, p] + [V.shape[1] for V in Vc])
        wa = max([d + 2, q] + [V.shape[1] for V in Va])
        buf, sums = st.buffer, st.sums
        cap = buf.capacity if buf is not None else 1
        n_t = getattr(cf, "n_t", 0)
        nq = max(d // 4, 1)
        # the actor's consolidation mode: 1 explicit gradient, 2 proximal (D18), 0 none (yet)
        prox = ac.consolidation and ac.consolidation_form == "proximal"
        lam_a = aw.lam[0]
        cons_mode = 0
        if ac.consolidation and not prox and aw.active and lam_a != 0.0:
            cons_mode = 1
        elif prox and aw.active and ac.lambda_a > 0:
            cons_mode = 2
        Lp, FWs = np.zeros((q, q)), np.zeros((q, m))
        if cons_mode == 2 and not proximal_factor(aw.fisher[0], aw.anchor_values[0], ac.alpha_u * lam_a, Lp, FWs):
            raise np.linalg.LinAlgError("actor consolidation: I + alpha_u lambda_a F_a is not positive definite")
        if isinstance(af, MLPFeatures):
            akind = ACTOR_REFERENCE if ac.inputs == "reference" else ACTOR_MLP
        else:
            akind = ACTOR_RBF if ac.inputs == "rbf" else ACTOR_AFFINE
        win = tuple(ac.learn_window)
        hidden_codes = {"frozen": -1, "literal": 0, "normalized": 1}
        # frozen actor hidden layers: their sum of squares once, if they are finite and within the bound
        lim = float(c.divergence_weights)
        va_sq = -1.0
        if nva and ac.hidden_law == "frozen" and all(np.all(np.abs(V) <= lim) for V in Va):
            va_sq = float(sum(np.sum(V * V) for V in Va))
        f64, i64 = float, int
        ee_u0 = cc.ee_block == "u0"
        ee_idx, free = self._ee_idx, self._free  # the pinned e-e monomials (D33), the features the LSPE fits
        pf = free.shape[0]
        S_ee = np.ascontiguousarray(self.Q + self.K0.T @ self.R @ self.K0)
        return kernels.StepContext(
            n=n, m=m, d=d, p=p, gamma=f64(c.gamma), Q=self.Q, R=self.R, R_inv=self.R_inv, K0=self.K0,
            residual=c.policy == "residual", u0_steps=i64(c.u0_steps), noise_std=f64(c.noise_std),
            noise_steps=i64(c.noise_steps), noise_per_task=bool(c.noise_per_task), lim=f64(c.divergence_weights),
            g_dt=self._g_dt, g=np.zeros((n, m)),
            critic_mlp=mlp_c, critic_kind=-1 if mlp_c else CRITIC_CODES[cc.features], lspe=cc.law == "lspe",
            iu0=zi if mlp_c else cf.iu[0], iu1=zi if mlp_c else cf.iu[1],
            centres_c=getattr(cf, "centres", z2) if cc.features == "quadratic+rbf" else z2, width_c=f64(getattr(cf, "width", 1.0)),
            V_c=pad(Vc, tl_c, z2), n_vc=nvc, acts_c=cf.codes if mlp_c else zi, bias_c=bool(mlp_c and cf.input_bias),
            B_c=pad(self.B_c, tl_c, z1), alpha_J=f64(cc.alpha_J), hidden_c=hidden_codes[cc.hidden_law] if mlp_c else -1,
            k_v_c=f64(cc.k_v), L=i64(cc.inner_iterations), frozen_td=cc.inner_td == "frozen", replay=bool(cc.replay),
            gate_full_rank=cc.replay_gate == "full-rank", tolerance=f64(cc.replay_tolerance),
            rho=f64(sums.rho if sums is not None else 0.0), eta=f64(cc.lspe_eta), delta=f64(cc.lspe_delta),
            diag_ridge=cc.lspe_ridge == "diagonal", tol_scale=f64(math.sqrt(self.tolerance)), critic_only_noise=bool(cc.learn_only_with_noise),
            ewc=bool(cc.ewc), ewc_w_on=ew.active and ew.lam[0] > 0, lam_w=f64(ew.lam[0]),
            ewc_v_on=ew.active and nvc > 0 and cc.lambda_v > 0, lam_v=f64(cc.lambda_v),
            ee_u0=ee_u0, ee_idx=ee_idx, S_ee=S_ee, dt=f64(self.dt), free=free,
            actor_kind=akind, V_a=pad(Va, tl_a, z2), n_va=nva, acts_a=af.codes if nva else zi,
            bias_a=bool(getattr(af, "input_bias", False)), centres_a=af.centres if akind == ACTOR_RBF else z2,
            width_a=f64(getattr(af, "width", 1.0)), vel_a=getattr(af, "velocity", np.zeros(2)), B_a=pad(self.B_a, tl_a, z2), alpha_u=f64(ac.alpha_u),
            hidden_a=hidden_codes[ac.hidden_law] if nva else -1, sign_a=1.0 if ac.hidden_law == "literal" else -1.0,
            k_v_a=f64(ac.k_v), implicit=ac.greedy == "implicit", clip=f64(ac.error_clip),
            clip_norm=ac.error_clip_mode == "norm", win_start=i64(win[0]) if win else 0, win_stop=i64(win[1]) if win else -1,
            consolidation=bool(ac.consolidation), fisher_in_window=bool(ac.fisher_in_window), cons_mode=cons_mode,
            lam_a=f64(lam_a), average_from=i64(ac.average_start), pi_block=i64(ac.pi_block), pi_warmup=i64(ac.pi_warmup),
            va_sq=va_sq, target_e0=ac.target == "greedy-at-zero-error",
            target_drift=ac.target == "observed-drift", clip_step=ac.error_clip_on == "step",
            window_solve=bool(ac.window_solve),
            w_c=st.w_c, W_a=st.W_a,
            buf_Xp=buf.X_prev if buf is not None else z2, buf_Xn=buf.X_now if buf is not None else z2,
            buf_L=buf.L if buf is not None else z1, buf_counters=buf.counters if buf is not None else np.zeros(3, np.int64),
            Sff=sums.Sff if sums is not None else z2, Sfd=sums.Sfd if sums is not None else z2,
            SfL=sums.SfL if sums is not None else z1, n_eff=sums.n if sums is not None else np.zeros(1),
            chol=sums.chol if sums is not None else z2, rscale=sums.rscales if sums is not None else np.zeros(1),
            acc_w=cacc[0], cnt_w=ew.acc[0].counts, F_w=ew.fisher[0], w_star=ew.anchor_values[0],
            acc_V=pad(cacc[1:], tl_c, z2), cnt_V=pad([a.counts for a in ew.acc[1:]], tl_c, np.zeros(1, np.int64)),
            F_V=pad(ew.fisher[1:], tl_c, z2), V_star=pad(ew.anchor_values[1:], tl_c, z2),
            acc_a=aw.acc[0].sum, cnt_a=aw.acc[0].counts, F_a=aw.fisher[0], W_star=aw.anchor_values[0], Lp=Lp, FWs=FWs,
            W_sum=st.W_sum, W_cnt=st.W_cnt, S_pp=self._S_pp, S_pt=self._S_pt, S_cnt=self._S_cnt,
            Xa=np.zeros(d), Xa1=np.zeros(d), z=np.zeros(d + 1), t_c=np.zeros(max(n_t, 1)), D_c=np.zeros((max(n_t, 1), nq)),
            H_c0=np.zeros((nvc + 1, wc)), H_c1=np.zeros((nvc + 1, wc)), A_c0=np.zeros((max(nvc, 1), wc)),
            A_c1=np.zeros((max(nvc, 1), wc)), H_p=np.zeros((cap, nvc + 1, wc)), H_n=np.zeros((cap, nvc + 1, wc)),
            A_s=np.zeros((max(nvc, 1), wc)), dphi=np.zeros(p), dphi_j=np.zeros((cap, p)), E_j=np.zeros(cap),
            g_w=np.zeros(p), g_V=pad([np.zeros_like(V) for V in Vc], tl_c, z2),
            grads0=pad([np.zeros_like(V) for V in Vc], tl_c, z2), grads1=pad([np.zeros_like(V) for V in Vc], tl_c, z2),
            be=np.zeros(wc), r_rep=np.zeros(wc), delta_b=np.zeros(wc), da=np.zeros(wc),
            M=np.zeros((pf, pf)) if sums is not None else z2, tmp_p=np.zeros(pf), r=np.zeros(pf), step=np.zeros(pf),
            J=np.zeros((p, d)), grad_d=np.zeros(d), P=np.zeros((d + 1, d + 1)), G=np.zeros((d, m)),
            u_star=np.zeros(m), u_hat=np.zeros(m), u_pol=np.zeros(m), CG=np.zeros((q, m)),
            H_a=np.zeros((nva + 1, wa)), A_a=np.zeros((max(nva, 1), wa)),
            D_a=np.zeros((q, nq)) if akind == ACTOR_RBF else z2, be_a=np.zeros(wa),
            P_ee=np.zeros((n, n)), A_ee=np.zeros((n, n)), T_ee=np.zeros((n, n)), U_ee=np.zeros((n, n)), Xe0=np.zeros(d),
            W_prev=np.zeros((q, m)), ut_raw=np.zeros(m), M_w=np.zeros((q, q)), L_w=np.zeros((q, q)), rhs_w=np.zeros(q),
            col_w=np.zeros(q), t_w=np.zeros(m), phi_f=np.zeros(pf), dphi_f=np.zeros(pf), w_f=np.zeros(pf), g_f=np.zeros(pf),
        )

    # ------------------------------------------------------------------ helpers
    def augmented(self, x, xd):
        """X_a = [e; x_d], eq (6).

        Parameters
        ----------
        x, xd : array_like of shape (n,)
            The state x(k) and the reference x_d(k).

        Returns
        -------
        numpy.ndarray of shape (2 n,)
        """
        return np.concatenate([x - xd, xd])

    def u0(self, e):
        """The initial admissible policy of Section IV: u0 = -[diag(kp), diag(kd)] e.

        Parameters
        ----------
        e : array_like of shape (n,)
            The tracking error x - x_d.

        Returns
        -------
        numpy.ndarray of shape (m,)
        """
        return -self.K0 @ e

    def value(self, X):
        """J_hat(X_a), eq (13)/(34).

        Parameters
        ----------
        X : array_like of shape (2 n,)
            The augmented state X_a = [e; x_d] of eq (6).

        Returns
        -------
        float
        """
        return float(self.w_c @ self.cfeat(X))

    def value_gradient(self, X):
        """d J_hat / d X_a = (d phi_c / d X_a)^T w_c, used in (10) and (25).

        Parameters
        ----------
        X : array_like of shape (2 n,)
            The augmented state X_a = [e; x_d] of eq (6).

        Returns
        -------
        numpy.ndarray of shape (2 n,)
        """
        return self.cfeat.jacobian(X).T @ self.w_c

    def feedforward(self, X):
        """u_hat(X_a) = W_a^T phi_a(X_a), eq (24)/(36).

        Parameters
        ----------
        X : array_like of shape (2 n,)
            The augmented state X_a = [e; x_d] of eq (6).

        Returns
        -------
        numpy.ndarray of shape (m,)
        """
        return self.afeat(X) @ self.W_a

    def G(self, x):
        """G(X_a) = [g(x); 0] of eq (6), g(x) the plant's known input matrix.

        Parameters
        ----------
        x : array_like of shape (n,)
            The state.

        Returns
        -------
        numpy.ndarray of shape (2 n, m)
        """
        return np.vstack([self._plant_g(x), np.zeros((self.n, self.m))])

    def _plant_g(self, x):
        g = np.asarray(self.input_matrix(x), float)
        if g.shape != (self.n, self.m):
            raise ConfigError(f"input_matrix(x) must return shape ({self.n}, {self.m}), got {g.shape}")
        return g

    def noise_active(self) -> bool:
        """Whether the probing noise is on at the current step (``noise_std`` > 0 and the step, per
        task when ``noise_per_task``, before ``noise_steps``)."""
        kk = self.task_k if self.config.noise_per_task else self.k
        return self.config.noise_std > 0 and kk < self.config.noise_steps

    def actor_learns(self) -> bool:
        """Whether the actor learns at the current task-local step (inside ``actor.learn_window``,
        or always when the window is empty)."""
        w = self.config.actor.learn_window
        return not w or w[0] <= self.task_k < w[1]

    # ------------------------------------------------------------------ acting
    def _act(self, x, xd, with_noise):
        st = self.state
        if st.epoch != self._bound:
            self._bind()
        if not (type(x) is _ND and type(xd) is _ND and x.dtype is _F64 and xd.dtype is _F64
                and x.strides == _S8 and xd.strides == _S8):  # 1-D, float64, contiguous: as the step takes them
            x, xd = _vector(x), _vector(xd)
            if x.ndim != 1 or xd.ndim != 1:
                raise ConfigError(f"state and reference must have shape ({self.n},), got {x.shape} and {xd.shape}")
        if self._nz_i == NOISE_BLOCK:
            self._draw_noise()
        i = self._nz_i
        u, uh = np.empty(self.m), np.empty(self.m)
        status = self._act_fn(self._ctx, x, xd, st.k, st.task_k, self._nz, i, with_noise, u, uh)
        if status:
            if status < kernels.NOT_FINITE:
                raise ConfigError(f"state and reference must have shape ({self.n},), got {x.shape} and {xd.shape}")
            raise ConfigError(f"state or reference contains NaN/inf at step {st.k}: x={_one_line(x)}, x_d={_one_line(xd)}")
        return u, uh, i

    def act(self, x, xd, xd_next=None):
        """u(k) at the state x(k) and reference x_d(k): the policy (u0, the actor) plus the probing
        noise while it is on; one noise draw every accepted call, whether or not the noise is on
        (the same sequence for every variant of a seed).

        Parameters
        ----------
        x, xd : array_like of shape (n,)
            The state x(k) and the reference x_d(k).
        xd_next : array_like of shape (n,), optional
            Unused (the interface of the context controllers).

        Returns
        -------
        numpy.ndarray of shape (m,)

        Raises
        ------
        ControllerDiverged
            After a failed step the controller refuses to act (``broken`` says why).
        """
        if self.broken is not None:
            self._refuse()
        u, uh, i = self._act(x, xd, True)
        self._nz_i = i + 1  # a refused call uses no draw
        self.state.feedforward = uh
        return u

    def policy(self, x, xd):
        """The noise-free policy at X_a(k) and its learned part u_hat (no state changes).

        Parameters
        ----------
        x, xd : array_like of shape (n,)
            The state x(k) and the reference x_d(k).

        Returns
        -------
        u : numpy.ndarray of shape (m,)
            The policy's control.
        u_hat : numpy.ndarray of shape (m,)
            Its learned part.
        """
        u, uh, _ = self._act(x, xd, False)
        return u, uh

    def compiled_policy(self):
        """What a compiled loop needs to run :meth:`policy` itself (the frozen probes of
        lhl_mujoco.runs.probes): ``(context, k, task_k)`` of the compiled step, or None on the numpy backend.

        Returns
        -------
        tuple or None
        """
        if self._compiled is None:
            return None
        if self.state.epoch != self._bound:
            self._bind()
        return self._ctx, int(self.state.k), int(self.state.task_k)

    def _draw_noise(self):
        """The next NOISE_BLOCK draws of noise_rng (the state before them kept for checkpoints)."""
        rng = self.noise_rng
        self._nz_state = rng.bit_generator.state
        self._nz = rng.standard_normal((NOISE_BLOCK, self.m))
        self._nz_i = 0

    def _noise_state(self) -> dict:
        """The probing-noise RNG state after the draws used so far: the state before the current
        block, advanced by the draws taken from it."""
        if self._nz_state is None:
            return self.noise_rng.bit_generator.state
        bg = type(self.noise_rng.bit_generator)()
        bg.state = self._nz_state
        rng = np.random.Generator(bg)
        rng.standard_normal((self._nz_i, self.m))
        return rng.bit_generator.state

    def _drop_noise(self):
        """Forget the pre-drawn block (noise_rng was given a new state)."""
        self._nz, self._nz_i, self._nz_state = None, NOISE_BLOCK, None

    # ------------------------------------------------------------------ learning
    def learn(self, x, xd, u, x_next, xd_next, trace=None) -> dict | None:
        """One learning step on the transition (x, x_d) -u-> (x_next, x_d_next); returns the step's
        diagnostics as a dict keyed by :data:`DIAGNOSTICS`.  With ``trace`` (a callable) they are
        instead passed to ``trace(*values)`` in that order, after the divergence check, and learn
        returns None: a loop that records every step then builds no dict (rollout.py does this).

        Parameters
        ----------
        x, xd : array_like of shape (n,)
            State and reference at step k.
        u : array_like of shape (m,)
            The control applied at step k.
        x_next, xd_next : array_like of shape (n,)
            State at k + 1 and the reference the task continues with there.
        trace : callable, optional
            Receives the diagnostics as positional values instead of a dict.

        Returns
        -------
        dict or None
        """
        if self.broken is not None:
            self._refuse()
        st = self.state
        if st.epoch != self._bound:
            self._bind()
        if (type(x) is _ND and type(xd) is _ND and type(u) is _ND and type(x_next) is _ND and type(xd_next) is _ND
                and x.dtype is _F64 and xd.dtype is _F64 and u.dtype is _F64 and x_next.dtype is _F64 and xd_next.dtype is _F64
                and x.strides == xd.strides == u.strides == x_next.strides == xd_next.strides == _S8):
            x1, xd1 = x_next, xd_next  # 1-D, float64, contiguous: as the step takes them
        else:
            x, xd, u, x1, xd1 = (_vector(v) for v in (x, xd, u, x_next, xd_next))
            if x.ndim != 1 or xd.ndim != 1 or u.ndim != 1 or x1.ndim != 1 or xd1.ndim != 1:
                self._check_inputs((x, xd, u, x1, xd1))
        k, tk = st.k, st.task_k
        if self._g_dt > 0.0:
            g = self._g_scratch  # the kernel writes the paper arm's g(x) into it
        else:
            if x.shape != (self.n,) or not math.isfinite(sum(x.tolist())):
                self._check_inputs((x, xd, u, x1, xd1))  # before the plant's g(x) sees x
            g = _vector(self._plant_g(x))
        pos = kernels.pi_position(self._bag, tk) if self._pi else -1
        if pos == 0:
            st.pi_data = []
        try:
            status = self._learn_fn(self._ctx, x, xd, u, x1, xd1, g, k, tk, st.rank[0], self._out, self._ut)
            if status:
                self._learn_failed(status, (x, xd, u, x1, xd1))
            ut = self._ut
            if pos >= 0:
                st.pi_data.append((self.augmented(x, xd), self.augmented(x1, xd1), np.vstack([g, np.zeros_like(g)]), u.copy()))
                if pos == self.config.actor.pi_block - 1:
                    self._pi_improve()
                    self.check_divergence()
        except (ControllerDiverged, FloatingPointError, np.linalg.LinAlgError) as exc:
            # the step stopped half way: its weights are not to be used (act / learn refuse from now on)
            self.broken = getattr(exc, "what", None) or f"{type(exc).__name__}: {exc}"
            raise
        if k % self.rank_every == 0:
            st.rank = self.rank_check()
        st.k = k + 1
        st.task_k = tk + 1
        E, iters, cn, an = self._out.tolist()
        r = st.rank
        ff = st.feedforward if st.feedforward is not None else np.full(self.m, np.nan)
        if trace is not None:
            trace(E, ut, int(iters), cn, an, r[0], r[1], ff)  # DIAGNOSTICS order
            return None
        return {"td": E, "u_tilde": ut.copy(), "inner_iterations": int(iters), "critic_norm": cn, "actor_norm": an,
                "replay_rank": r[0], "replay_sigma_min": r[1], "feedforward": ff}

    _NAMES = ("x", "x_d", "u", "x_next", "x_d_next")

    def _check_inputs(self, args):
        """learn()'s arguments have the right sizes and are finite (ConfigError naming the first that is not)."""
        sizes = (self.n, self.n, self.m, self.n, self.n)
        for name, v, size in zip(self._NAMES, args, sizes):  # in the kernels' order
            if v.shape != (size,):
                raise ConfigError(f"learn(): {name} must have shape ({size},), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ConfigError(f"learn(): {name} contains NaN/inf at step {self.k}: {_one_line(v)}")

    def _learn_failed(self, status, args):
        if status == kernels.NOT_POSITIVE_DEFINITE:
            raise np.linalg.LinAlgError("critic normal matrix is not positive definite even with jitter")
        if status == kernels.EE_UNSTABLE:
            raise ControllerDiverged(self.k, "critic.ee_block 'u0': u0's sampled loop A_kin - g(x) K0 is not stable "
                                     "under the discount at this state, so it has no value to pin (D33)")
        if status == kernels.DIVERGED:
            self.check_divergence()
            raise ControllerDiverged(self.k, "a weight left the finite range")  # pragma: no cover - check_divergence raises
        self._check_inputs(args)  # BAD_SHAPE / NOT_FINITE: the wording
        raise ConfigError(f"learn(): bad arguments (status {status})")  # pragma: no cover

    def _refuse(self):
        raise ControllerDiverged(self.k, f"the controller diverged earlier ({self.broken}) and is not used again; "
                                 "load a checkpoint or build a new controller")

    def _pi_improve(self):
        """Policy improvement at the end of an evaluation block: batch (29) toward the greedy targets
        of the block's final critic, damped by pi_beta, Fisher-weighted pull toward the previous task
        (in Python on both backends, once per block)."""
        c, ac = self.config, self.config.actor
        Phi, T = [], []
        for X, X1, G, u in self.state.pi_data:
            us, _ = laws.greedy_control_implicit_quadratic(self.cfeat.local_matrix(self.w_c, X1), X1, G, u, self.R, c.gamma)
            base = self.u0(X[: self.n]) if c.policy == "residual" else 0.0
            Phi.append(self.afeat(X))
            T.append(us - base)
        cons = ac.consolidation and self.actor_ewc.active and ac.lambda_a > 0
        F = self.actor_ewc.fisher[0] if cons else None
        Ws = self.actor_ewc.anchor_values[0] if cons else None
        W_ls = laws.actor_batch_fit(Phi, T, self.W_a, ac.pi_ridge, F, Ws, ac.lambda_a if cons else 0.0)
        self.W_a[...] = self.W_a + ac.pi_beta * (W_ls - self.W_a)
        self.state.pi_data = []

    def rank_check(self):
        """(rank, sigma_min) of the replay stack now (LAPACK); learn() runs it every ``rank_every`` steps."""
        if self.sums is not None:
            return self.sums.rank_check()
        if self.buffer is None or self.buffer.size == 0:
            return (0, 0.0)
        Xp, Xn, _ = self.buffer.samples()
        stack = self.config.gamma * self.cfeat(Xn) - self.cfeat(Xp)
        return ReplayBuffer.rank_check(stack)

    def check_divergence(self):
        """Raise ControllerDiverged if a weight is not finite or above divergence_weights."""
        lim = self.config.divergence_weights
        for name, arr in [("critic output weights w_c", self.w_c), ("actor output weights W_a", self.W_a)] + \
                [(f"critic hidden layer {i + 1}", V) for i, V in enumerate(self.cfeat.weights)] + \
                [(f"actor hidden layer {i + 1}", V) for i, V in enumerate(self.afeat.weights)]:
            if not np.all(np.isfinite(arr)):
                raise ControllerDiverged(self.k, f"{name} became NaN/inf")
            mx = float(np.max(np.abs(arr))) if arr.size else 0.0
            if mx > lim:
                raise ControllerDiverged(self.k, f"{name} reached |w| = {mx:.3g} > {lim:.3g}")

    # ------------------------------------------------------------------ task switches
    def task_switch(self):
        """Consolidate what the finished task taught, eqs (31)-(33) (and D18 for the actor)."""
        if self.config.critic.ewc:
            self.critic_ewc.consolidate([self.w_c] + self.cfeat.get_params())
            if self.sums is not None:
                self.sums.rscale = 0.0  # the preconditioner's consolidation term changed: exact at the next step
        if self.config.actor.consolidation:
            self.actor_ewc.consolidate([self.W_a])
        self.task += 1
        self.task_k = 0
        self.state.epoch += 1

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Everything learned and counted, as plain arrays and numbers: what :meth:`save` writes and
        :meth:`load_state_dict` continues from (format version and configuration fingerprint included)."""
        cfg = json.dumps(self.config.to_dict(), sort_keys=True)
        st = self.state
        s = {
            "format_version": CHECKPOINT_VERSION, "config_fingerprint": _fingerprint(cfg),
            "config": cfg, "n": self.n, "m": self.m, "seed": self.seed,
            "k": self.k, "task_k": self.task_k, "task": self.task,
            "rank": np.array(st.rank, float),
            "noise_rng": json.dumps(self._noise_state()),
            "w_c": self.w_c.copy(), "W_a": self.W_a.copy(),
            "W_sum": st.W_sum.copy(), "W_cnt": int(st.W_cnt[0]),
            "pi_n": len(st.pi_data),
        }
        pi = st.pi_data
        d, m = self.d, self.m
        s["pi_X"] = np.array([t[0] for t in pi], float).reshape(len(pi), d)
        s["pi_X1"] = np.array([t[1] for t in pi], float).reshape(len(pi), d)
        s["pi_G"] = np.array([t[2] for t in pi], float).reshape(len(pi), d, m)
        s["pi_u"] = np.array([t[3] for t in pi], float).reshape(len(pi), m)
        for i, V in enumerate(self.cfeat.weights):
            s[f"V_c{i}"] = V.copy()
        for i, V in enumerate(self.afeat.weights):
            s[f"V_a{i}"] = V.copy()
        for prefix, obj in (("buffer", self.buffer), ("sums", self.sums), ("critic_ewc", self.critic_ewc), ("actor_ewc", self.actor_ewc)):
            if obj is not None:
                for key, val in obj.state().items():
                    s[f"{prefix}/{key}"] = val
        return s

    def check_state_dict(self, s: dict) -> None:
        """Refuse a state this controller cannot continue from: another format version or
        configuration (fingerprint); any array of another shape or dtype, not finite, or with
        weights past divergence_weights; any counter that is not an integer in its range; a noise
        state that is not one.  Raises ConfigError (one line, naming the key).

        Parameters
        ----------
        s : dict
            A :meth:`state_dict`.
        """
        checkpoint.check(self, s)

    def load_state_dict(self, s: dict):
        """Continue from a :meth:`state_dict` (checked first: :meth:`check_state_dict`).

        Parameters
        ----------
        s : dict
            A :meth:`state_dict` (of a controller with the same configuration and sizes).
        """
        s = dict(s)
        self.check_state_dict(s)
        self._load(s)

    def copy(self, backend: str | None = None) -> LHLController:
        """An independent controller in this one's state (weights, sums, Fisher, counters, noise
        stream), on ``backend`` (default: this one's): what :meth:`load_state_dict` of this
        controller's own :meth:`state_dict` gives, without re-checking a state it wrote itself.

        Parameters
        ----------
        backend : {'numba', 'numpy'}, optional
            Default: this controller's.

        Returns
        -------
        LHLController
        """
        c = LHLController(self.config, n=self.n, m=self.m, input_matrix=self.input_matrix, seed=self.seed,
                          backend=backend or self.backend)
        c._load(self.state_dict())
        c.broken = self.broken
        return c

    def _load(self, s: dict):
        self.broken = None
        st = self.state
        st.epoch += 1
        st.k, st.task_k, st.task = int(s["k"]), int(s["task_k"]), int(s["task"])
        st.rank = (int(s["rank"][0]), float(s["rank"][1]))
        self.noise_rng.bit_generator.state = json.loads(str(s["noise_rng"]))
        self._drop_noise()  # draws made ahead from the replaced stream
        self.w_c[...] = s["w_c"]
        self.W_a[...] = s["W_a"]
        st.W_sum[...] = s["W_sum"]
        st.W_cnt[0] = int(s["W_cnt"])
        self._S_cnt[0] = 0  # actor.window_solve's sums restart (D37)
        st.pi_data = [(np.array(a, float), np.array(b, float), np.array(g, float), np.array(u, float))
                      for a, b, g, u in zip(s["pi_X"], s["pi_X1"], s["pi_G"], s["pi_u"])]
        self.cfeat.set_params([s[f"V_c{i}"] for i in range(len(self.cfeat.weights))])
        self.afeat.set_params([s[f"V_a{i}"] for i in range(len(self.afeat.weights))])
        for prefix, obj in (("buffer", self.buffer), ("sums", self.sums), ("critic_ewc", self.critic_ewc), ("actor_ewc", self.actor_ewc)):
            if obj is not None:
                sub = {k.split("/", 1)[1]: v for k, v in s.items() if k.startswith(prefix + "/")}
                sub = {k: (None if (isinstance(v, np.ndarray) and v.dtype == object) else v) for k, v in sub.items()}
                obj.load(sub)

    def save(self, path) -> Path:
        """Write the whole controller state (weights, anchors, Fisher, replay, counters, RNG, the
        format version and the configuration's fingerprint); returns the path written (``.npz``
        is appended when ``path`` lacks it, as numpy does).

        Parameters
        ----------
        path : str or path-like
            The file; parents are created.

        Returns
        -------
        pathlib.Path
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        s = self.state_dict()
        flat = {}
        for k, v in s.items():
            if v is None:
                flat[k + "#none"] = np.zeros(0)
            else:
                flat[k] = np.asarray(v)
        np.savez(path, **flat)
        return path

    @classmethod
    def load(cls, path, plant=None, *, input_matrix=None, backend: str = DEFAULT_BACKEND) -> LHLController:
        """A controller from :meth:`save`'s file, checked (:meth:`check_state_dict`); a truncated,
        tampered or foreign file is a one-line ConfigError.

        Parameters
        ----------
        path : str or Path
            The ``.npz`` file.
        plant : Plant or callable, optional
            The plant it controls (its ``n`` and ``m`` must match the checkpoint's), or, as
            before, the input matrix g(x) itself.
        input_matrix : callable, optional, keyword-only
            g(x), for a controller without a Plant object.
        backend : {'numba', 'numpy'}, keyword-only
            Who runs the step (the backend is not saved).
        """
        if plant is not None and not hasattr(plant, "input_matrix") and callable(plant):
            plant, input_matrix = None, plant
        if plant is None and input_matrix is None:
            raise ConfigTypeError("LHLController.load needs the plant (or input_matrix=g) the controller runs on")
        try:
            with np.load(path, allow_pickle=False) as z:
                s = {}
                for k in z.files:
                    if k.endswith("#none"):
                        s[k[:-5]] = None
                    else:
                        v = z[k]
                        s[k] = v.item() if v.ndim == 0 and v.dtype.kind in "iuU" else v
        except FileNotFoundError:
            raise ConfigError(f"checkpoint {path}: no such file") from None
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"checkpoint {path}: not a readable checkpoint ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
        for k in ("config", "config_fingerprint", "n", "m", "seed"):
            if k not in s:
                raise ConfigError(f"checkpoint {path}: missing {k!r} (not a checkpoint of this version, or truncated)")
        if _fingerprint(str(s["config"])) != str(s["config_fingerprint"]):
            raise ConfigError(f"checkpoint {path}: the stored configuration does not match its fingerprint (edited or corrupted)")
        for k in ("n", "m", "seed"):
            if not isinstance(s[k], (int, np.integer)) or isinstance(s[k], bool) or not 0 <= int(s[k]) < 2**63:
                raise ConfigError(f"checkpoint {path}: {k} must be a non-negative integer, got {s[k]!r}")
        try:
            cfg = ControllerConfig.from_dict(json.loads(str(s["config"])))
            if plant is not None:
                if (plant.n, plant.m) != (int(s["n"]), int(s["m"])):
                    raise ConfigError(f"checkpoint is for n={int(s['n'])}, m={int(s['m'])}, the plant has n={plant.n}, m={plant.m}")
                ctrl = cls(cfg, plant, int(s["seed"]), backend=backend)
            else:
                ctrl = cls(cfg, n=int(s["n"]), m=int(s["m"]), input_matrix=input_matrix, seed=int(s["seed"]), backend=backend)
        except ConfigError as exc:
            raise ConfigError(f"checkpoint {path}: {exc}") from None
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"checkpoint {path}: {exc}") from None
        ctrl.load_state_dict(s)
        return ctrl


def _fingerprint(config_json: str) -> str:
    """The configuration's fingerprint: SHA-256 of its canonical JSON."""
    return hashlib.sha256(config_json.encode()).hexdigest()


def _one_line(a) -> str:
    """An array for a one-line error message."""
    return np.array2string(np.asarray(a), max_line_width=10**6, threshold=20)

