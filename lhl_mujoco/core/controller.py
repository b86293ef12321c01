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

The backend contract.  Everything the controller learns and counts lives in one
:class:`ControllerState` (``controller.state``): weights, replay stack / sums, consolidation
accumulators, counters, the last rank check, the epoch.  The numpy code below is the reference
step; a compiled backend (``lhl_mujoco.backends.attach(controller, name)``) takes over act() and
learn() through :meth:`LHLController.attach_step` and reads and writes the same state object
through its public attributes (and the public helpers ``noise_active``, ``actor_learns``,
``rank_check``, ``check_divergence``), so checkpoints, task switches and diagnostics see one
state whichever backend runs.  The backend is a run option, not part of the science config.
"""
from __future__ import annotations

import hashlib
import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lhl_mujoco.core import laws
from lhl_mujoco.core.checks import check_weight, pd_gain
from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.consolidation import OnlineEWC
from lhl_mujoco.core.networks import MLPFeatures, actor_features, critic_features
from lhl_mujoco.core.replay import ReplayBuffer, ReplaySums
from lhl_mujoco.errors import ConfigError, ControllerDiverged


@dataclass(eq=False)
class ControllerState:
    """The controller's learnable state and counters: what every backend reads and writes.

    Arrays are updated in place or replaced; whoever may have replaced one wholesale (a task
    switch, a checkpoint load) bumps ``epoch``, so a backend holding references rebinds."""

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
    W_cnt: int = 0
    pi_data: list = field(default_factory=list)  # actor.pi_block: (X_a, X_a(k+1), G, u_applied) of the block


def _state_attr(name: str):
    return property(lambda self: getattr(self.state, name), lambda self, v: setattr(self.state, name, v),
                    doc=f"``self.state.{name}``")


#: learn()'s diagnostics, in the order learn(..., trace=f) passes them to f.
#: The checkpoint format written by :meth:`LHLController.save` (2: version and config fingerprint stored).
CHECKPOINT_VERSION = 2

DIAGNOSTICS = ("td", "u_tilde", "inner_iterations", "critic_norm", "actor_norm", "replay_rank", "replay_sigma_min",
               "feedforward")


isfinite = math.isfinite


class LHLController:
    w_c, W_a, buffer, sums = _state_attr("w_c"), _state_attr("W_a"), _state_attr("buffer"), _state_attr("sums")
    critic_ewc, actor_ewc = _state_attr("critic_ewc"), _state_attr("actor_ewc")
    k, task_k, task = _state_attr("k"), _state_attr("task_k"), _state_attr("task")

    def __init__(self, config: ControllerConfig, n: int, m: int, input_matrix, seed: int = 0):
        if not isinstance(config, ControllerConfig):
            raise TypeError(f"config must be a ControllerConfig, got {type(config).__name__}")
        if n % 2 or n <= 0 or m <= 0:
            raise ValueError(f"state size n must be even (positions, velocities) and m > 0, got n={n}, m={m}")
        if len(config.Q) != n:
            raise ValueError(f"config Q has {len(config.Q)} diagonal entries but the plant state has n={n}")
        if len(config.R) != m:
            raise ValueError(f"config R has {len(config.R)} diagonal entries but the plant has m={m} inputs")
        self.config = c = config
        self.n, self.m, self.d = n, m, 2 * n
        self.input_matrix = input_matrix
        self.seed = int(seed)
        self.Q = check_weight(c.Q, n, "Q", definite=False)
        self.R = check_weight(c.R, m, "R", definite=True)
        self.broken = None  # why the controller diverged (act / learn then refuse), None while healthy
        self.R_inv = np.diag(1.0 / np.asarray(c.R))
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
        sums = ReplaySums(self.cfeat.dim, cc.replay_rho if cc.replay else 0.0) if cc.law == "lspe" else None
        # consolidation (31)-(33) and the actor extension
        nv = len(self.cfeat.weights)
        critic_ewc = OnlineEWC([w_c.shape] + [V.shape for V in self.cfeat.weights], [True] + [False] * nv,
                               [cc.lambda_w] + [cc.lambda_v] * nv, cc.ewc_decay)
        actor_ewc = OnlineEWC([W_a.shape], [True], [ac.lambda_a], ac.consolidation_decay)
        self.state = ControllerState(w_c, W_a, self.cfeat.weights, self.afeat.weights, buffer, sums, critic_ewc, actor_ewc)
        # steps between rank checks of the replay stack; every step where the rank gates the replay
        # (replay_gate 'full-rank', Theorem 1), so a held value never decides whether to replay
        self.rank_every = 1 if cc.replay_gate == "full-rank" else int(cc.rank_every)
        self.backend = "numpy"  # the backend running act() / learn(): lhl_mujoco.backends.attach
        self.backend_step = None  # that backend's step object (None: the numpy reference below)

    def attach_step(self, step, name: str):
        """Hand act() / learn() to a backend's step object (``step.act(x, xd)``, ``step.learn(...)``,
        ``step.noise_state()``, ``step.drop_noise()``), or back to the numpy reference (None).
        Called by :func:`lhl_mujoco.backends.attach`."""
        self.backend_step = step
        self.backend = "numpy" if step is None else str(name)
        return self

    # ------------------------------------------------------------------ helpers
    def augmented(self, x, xd):
        """X_a = [e; x_d], eq (6)."""
        return np.concatenate([x - xd, xd])

    def u0(self, e):
        """The initial admissible policy of Section IV: u0 = -[diag(kp), diag(kd)] e."""
        return -self.K0 @ e

    def value(self, X):
        """J_hat(X_a), eq (13)/(34)."""
        return float(self.w_c @ self.cfeat(X))

    def value_gradient(self, X):
        """d J_hat / d X_a = (d phi_c / d X_a)^T w_c, used in (10) and (25)."""
        return self.cfeat.jacobian(X).T @ self.w_c

    def feedforward(self, X):
        """u_hat(X_a) = W_a^T phi_a(X_a), eq (24)/(36)."""
        return self.afeat(X) @ self.W_a

    def G(self, x):
        g = np.asarray(self.input_matrix(x), float)
        if g.shape != (self.n, self.m):
            raise ValueError(f"input_matrix(x) must return shape ({self.n}, {self.m}), got {g.shape}")
        return np.vstack([g, np.zeros((self.n, self.m))])  # G(X_a) = [g; 0], eq (6)

    def noise_active(self) -> bool:
        kk = self.task_k if self.config.noise_per_task else self.k
        return self.config.noise_std > 0 and kk < self.config.noise_steps

    def actor_learns(self) -> bool:
        w = self.config.actor.learn_window
        return not w or w[0] <= self.task_k < w[1]

    def policy(self, x, xd):
        """The noise-free policy at X_a(k) and its learned part u_hat."""
        X = self.augmented(x, xd)
        uh = self.feedforward(X)
        c = self.config
        if c.policy == "residual":
            return self.u0(X[: self.n]) + uh, uh
        if self.k < c.u0_steps:
            return self.u0(X[: self.n]), uh
        return uh, uh

    # ------------------------------------------------------------------ acting
    def act(self, x, xd, xd_next=None):
        if self.broken is not None:
            self._refuse()
        if self.backend_step is not None:
            return self.backend_step.act(x, xd)
        x = np.asarray(x, float)
        xd = np.asarray(xd, float)
        if x.shape != (self.n,) or xd.shape != (self.n,):
            raise ValueError(f"state and reference must have shape ({self.n},), got {x.shape} and {xd.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(xd))):
            raise ValueError(f"state or reference contains NaN/inf at step {self.k}: x={_one_line(x)}, x_d={_one_line(xd)}")
        u, uh = self.policy(x, xd)
        noise = self.noise_rng.standard_normal(self.m)  # drawn every step: same sequence for all variants
        if self.noise_active():
            u = u + self.config.noise_std * noise
        self.state.feedforward = uh
        return u

    # ------------------------------------------------------------------ learning
    def learn(self, x, xd, u, x_next, xd_next, trace=None) -> dict | None:
        """One learning step on the transition (x, x_d) -u-> (x_next, x_d_next); returns the step's
        diagnostics as a dict keyed by :data:`DIAGNOSTICS`.  With ``trace`` (a callable) they are
        instead passed to ``trace(*values)`` in that order, after the divergence check, and learn
        returns None: a loop that records every step then builds no dict (rollout.py does this)."""
        if self.broken is not None:
            self._refuse()
        self._check_finite(x, xd, u, x_next, xd_next)  # before anything touches the state
        try:
            if self.backend_step is not None:
                return self.backend_step.learn(x, xd, u, x_next, xd_next, trace)
            return self._learn_reference(x, xd, u, x_next, xd_next, trace)
        except (ControllerDiverged, FloatingPointError, np.linalg.LinAlgError) as exc:
            # the step stopped half way: its weights are not to be used (act / learn refuse from now on)
            self.broken = getattr(exc, "what", None) or f"{type(exc).__name__}: {exc}"
            raise

    def _refuse(self):
        raise ControllerDiverged(self.k, f"the controller diverged earlier ({self.broken}) and is not used again; "
                                 "load a checkpoint or build a new controller")

    def _check_finite(self, x, xd, u, x_next, xd_next):
        """learn()'s inputs are finite (a sum of plain floats first, the exact test when it fails)."""
        try:
            if isfinite(sum(x.tolist()) + sum(xd.tolist()) + sum(u.tolist()) + sum(x_next.tolist()) + sum(xd_next.tolist())):
                return
        except (AttributeError, TypeError):
            pass
        for name, v in (("x", x), ("x_d", xd), ("u", u), ("x_next", x_next), ("x_d_next", xd_next)):
            a = np.asarray(v, dtype=float)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"learn(): {name} contains NaN/inf at step {self.k}: {_one_line(a)}")

    def _learn_reference(self, x, xd, u, x_next, xd_next, trace=None) -> dict | None:
        """The numpy reference step of :meth:`learn` (inputs checked finite)."""
        c = self.config
        x, xd, u, x_next, xd_next = (np.asarray(v, float) for v in (x, xd, u, x_next, xd_next))
        for name, v, size in (("x", x, self.n), ("x_d", xd, self.n), ("u", u, self.m), ("x_next", x_next, self.n),
                              ("x_d_next", xd_next, self.n)):
            if v.shape != (size,):
                raise ValueError(f"learn(): {name} must have shape ({size},), got {v.shape}")
        X = self.augmented(x, xd)
        X1 = self.augmented(x_next, xd_next)
        L = float(laws.utility(X[: self.n], u, self.Q, self.R))
        pos = self._pi_position()
        if pos == 0:  # a new evaluation block: the critic's sums restart on the current policy
            self.sums = ReplaySums(self.cfeat.dim, self.sums.rho)
            self.state.pi_data = []
        if c.critic.learn_only_with_noise and not self.noise_active():
            E, iters = float(laws.td_error(L, self.w_c, self.cfeat(X), self.cfeat(X1), c.gamma)[0]), 0
        elif c.critic.law == "lspe":
            E, iters = self._learn_critic_lspe(X, X1, L, hold=pos is not None and pos < c.actor.pi_warmup)
        else:
            E, iters = self._learn_critic_gradient(X, X1, L)
        ut = self._learn_actor(x, xd, X, X1, u)
        if pos is not None:
            self.state.pi_data.append((X, X1, self.G(np.asarray(x, float)), u.copy()))
            if pos == c.actor.pi_block - 1:
                self._pi_improve()
        if self.k % self.rank_every == 0:
            self.state.rank = self.rank_check()
        diag = {
            "td": E, "u_tilde": ut, "inner_iterations": iters,
            "critic_norm": float(np.sqrt(self.w_c @ self.w_c + sum(np.sum(V * V) for V in self.cfeat.weights))),
            "actor_norm": float(np.sqrt(np.sum(self.W_a**2) + sum(np.sum(V * V) for V in self.afeat.weights))),
            "replay_rank": self.state.rank[0], "replay_sigma_min": self.state.rank[1],
            "feedforward": self.state.feedforward if self.state.feedforward is not None else np.full(self.m, np.nan),
        }
        self.check_divergence()
        self.k += 1
        self.task_k += 1
        if trace is not None:
            trace(*diag.values())  # the dict's order is DIAGNOSTICS
            return None
        return diag

    def _replay_features(self):
        Xp, Xn, Lj = self.buffer.samples()
        if not len(Lj):
            return None
        hs_p = self.cfeat.forward(Xp)[0]
        hs_n = self.cfeat.forward(Xn)[0]
        return Xp, Xn, Lj, hs_p, hs_n

    def _learn_critic_gradient(self, X, X1, L):
        """Time-driven law (21) (+ consolidation (32)) then L inner iterations (23)/(33)."""
        cc = self.config.critic
        gamma = self.config.gamma
        use_replay = cc.replay and self.buffer.size > 0
        E0 = None
        frozen = None
        for it in range(1 + cc.inner_iterations):
            if frozen is None:
                hs0, _ = self.cfeat.forward(X)
                hs1, _ = self.cfeat.forward(X1)
                E, dphi = laws.td_error(L, self.w_c, hs0[-1], hs1[-1], gamma)
                rep = self._replay_features() if use_replay else None
                if rep is not None and cc.replay_gate == "full-rank" and self.state.rank[0] < self.cfeat.dim:
                    rep = None
                if rep is not None:
                    Xp, Xn, Lj, hs_p, hs_n = rep
                    Ej, dphij = laws.td_error(Lj, self.w_c, hs_p[-1], hs_n[-1], gamma)
                else:
                    Ej = dphij = hs_n = None
                if it == 0:
                    E0 = float(E)
                if cc.inner_td == "frozen":
                    frozen = (hs1, E, dphi, Ej, dphij, hs_n)
            else:
                hs1, E, dphi, Ej, dphij, hs_n = frozen
            self.w_c = laws.critic_output_step(self.w_c, dphi, E, cc.alpha_J, dphij, Ej, self.critic_ewc.grad(0, self.w_c))
            if cc.kind == "mlp" and cc.hidden_law != "frozen":
                for i, V in enumerate(self.cfeat.weights):
                    hr = hs_n[i] if hs_n is not None else None
                    self.cfeat.weights[i] = laws.hidden_step(V, hs1[i], E, self.B_c[i], cc.k_v, hr, Ej, cc.hidden_law, -1.0, self.critic_ewc.grad(i + 1, V))
        # Fisher samples for (31)-(33): J = d E_TD / d weights at the new weights
        if cc.ewc:
            hs0, _ = self.cfeat.forward(X)
            hs1, _ = self.cfeat.forward(X1)
            jac = [gamma * hs1[-1] - hs0[-1]]
            if cc.kind == "mlp":
                g1 = self.cfeat.weight_gradients(X1, self.w_c)
                g0 = self.cfeat.weight_gradients(X, self.w_c)
                jac += [gamma * a - b for a, b in zip(g1, g0)]
            self.critic_ewc.observe(jac)
        # admission to the replay stack (19)-(22)
        if cc.replay:
            dphi_new = gamma * self.cfeat(X1) - self.cfeat(X)
            rep = self._replay_features()
            stack = (gamma * rep[4][-1] - rep[3][-1]) if rep is not None else np.zeros((0, self.cfeat.dim))
            self.buffer.offer(X, X1, L, dphi_new, stack)
        return E0, 1 + cc.inner_iterations

    def _learn_critic_lspe(self, X, X1, L, hold=False):
        """Least-squares TD critic (D13): sums of current + replayed samples, then 1 + L
        preconditioned steps, stopped early when a step grows."""
        cc = self.config.critic
        gamma = self.config.gamma
        phi, phi1 = self.cfeat(X), self.cfeat(X1)
        E0, dphi = laws.td_error(L, self.w_c, phi, phi1, gamma)
        self.sums.add(phi, dphi, L)
        if cc.ewc:
            self.critic_ewc.observe([dphi])
        S = self.sums
        if hold:  # actor.pi_warmup: too few samples of the new policy to step on
            return float(E0), 0
        if cc.lspe_ridge == "diagonal":
            M = S.Sff + np.diag(cc.lspe_delta * np.diag(S.Sff) + 1e-12 * S.n_eff)
        else:
            M = S.Sff + cc.lspe_delta * S.n_eff * np.eye(len(phi))
        ewc_on = self.critic_ewc.active and cc.lambda_w > 0
        if ewc_on:
            # the consolidation term (32) enters the objective with weight n_eff (the sums are
            # sums, F_w a mean) and the preconditioner too, so a strong pull cannot overshoot
            M = M + cc.lambda_w * S.n_eff * self.critic_ewc.fisher[0]
        chol = laws.stable_cholesky(M)
        ewc = None
        iters = 0
        prev = np.inf
        for _ in range(1 + cc.inner_iterations):
            if ewc_on:
                ewc = S.n_eff * self.critic_ewc.grad(0, self.w_c)
            w_new, step = laws.lspe_step(self.w_c, chol, S.SfL, S.Sfd, cc.lspe_eta, ewc)
            size = float(step @ step)
            if size > prev:
                break
            prev = size
            self.w_c = w_new
            iters += 1
        return float(E0), iters

    def _learn_actor(self, x, xd, X, X1, u):
        """u* of (10) (or its implicit form, D15), input error (25), law (29)/(37)."""
        c, ac = self.config, self.config.actor
        phi_a = None
        if ac.consolidation and (self.actor_learns() or not ac.fisher_in_window):
            hs = self.afeat.forward(X)[0]
            phi_a = hs[-1]
            self.actor_ewc.observe([phi_a])
        G = self.G(np.asarray(x, float))
        if ac.greedy == "implicit":
            P = self.cfeat.local_matrix(self.w_c, X1)  # to_matrix(w_c) for the plain quadratic critic
            u_star, _ = laws.greedy_control_implicit_quadratic(P, X1, G, u, self.R, c.gamma)
        else:
            u_star = laws.greedy_control(G, self.value_gradient(X1), self.R_inv, c.gamma)
        u_hat = self.feedforward(X)  # (25): the actor's own output against u*
        u_pol = self.u0(X[: self.n]) + u_hat if c.policy == "residual" else u_hat
        ut = laws.actor_error(u_pol, u_star, ac.error_clip, ac.error_clip_mode)
        if not self.actor_learns() or ac.alpha_u == 0 or ac.pi_block > 0:
            return ut
        hs = self.afeat.forward(X)[0]
        prox = ac.consolidation and ac.consolidation_form == "proximal"
        cg = self.actor_ewc.grad(0, self.W_a) if ac.consolidation and not prox else None
        W_new = laws.actor_output_step(self.W_a, hs[-1], ut, ac.alpha_u, cg)
        if prox and self.actor_ewc.active and ac.lambda_a > 0:
            W_new = laws.actor_consolidation_proximal(W_new, self.actor_ewc.fisher[0], self.actor_ewc.anchors[0], ac.alpha_u * ac.lambda_a)
        if ac.hidden_law != "frozen":
            sign = 1.0 if ac.hidden_law == "literal" else -1.0
            for i, V in enumerate(self.afeat.weights):
                self.afeat.weights[i] = laws.hidden_step(V, hs[i], ut, self.B_a[i], ac.k_v, form=ac.hidden_law, sign=sign)
        self.W_a = W_new
        if ac.average_from >= 0 and self.task_k >= ac.average_from:
            # iterate averaging over [average_from, learn_window stop): W_a <- the average at the end
            st = self.state
            st.W_sum = st.W_a.copy() if st.W_cnt == 0 else st.W_sum + st.W_a
            st.W_cnt += 1
            if st.task_k == ac.learn_window[1] - 1:
                st.W_a = st.W_sum / st.W_cnt
                st.W_cnt = 0
        return ut

    def _pi_position(self):
        """actor.pi_block: the position of this step in its evaluation block, None outside blocks."""
        ac = self.config.actor
        N = ac.pi_block
        if N <= 0:
            return None
        start, stop = ac.learn_window if ac.learn_window else (0, np.inf)
        if not start <= self.task_k < stop:
            return None
        pos = (self.task_k - start) % N
        if self.task_k - pos + N > stop:  # an incomplete last block is not used
            return None
        return int(pos)

    def _pi_improve(self):
        """Policy improvement at the end of an evaluation block: batch (29) toward the greedy targets
        of the block's final critic, damped by pi_beta, Fisher-weighted pull toward the previous task."""
        c, ac = self.config, self.config.actor
        Phi, T = [], []
        for X, X1, G, u in self.state.pi_data:
            us, _ = laws.greedy_control_implicit_quadratic(self.cfeat.local_matrix(self.w_c, X1), X1, G, u, self.R, c.gamma)
            base = self.u0(X[: self.n]) if c.policy == "residual" else 0.0
            Phi.append(self.afeat.forward(X)[0][-1])
            T.append(us - base)
        cons = ac.consolidation and self.actor_ewc.active and ac.lambda_a > 0
        F = self.actor_ewc.fisher[0] if cons else None
        Ws = self.actor_ewc.anchors[0] if cons else None
        W_ls = laws.actor_batch_fit(Phi, T, self.W_a, ac.pi_ridge, F, Ws, ac.lambda_a if cons else 0.0)
        self.W_a = self.W_a + ac.pi_beta * (W_ls - self.W_a)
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
        if self.config.actor.consolidation:
            self.actor_ewc.consolidate([self.W_a])
        self.task += 1
        self.task_k = 0
        self.state.epoch += 1

    # ------------------------------------------------------------------ checkpoints
    def _noise_state(self) -> dict:
        """The probing-noise RNG state after the draws made so far (the compiled path draws ahead
        in blocks: backends.numba_step.FastStep.noise_state)."""
        if self.backend_step is not None:
            return self.backend_step.noise_state()
        return self.noise_rng.bit_generator.state

    def state_dict(self) -> dict:
        cfg = json.dumps(self.config.to_dict(), sort_keys=True)
        s = {
            "format_version": CHECKPOINT_VERSION, "config_fingerprint": _fingerprint(cfg),
            "config": cfg, "n": self.n, "m": self.m, "seed": self.seed,
            "k": self.k, "task_k": self.task_k, "task": self.task,
            "rank": np.array(self.state.rank, float),
            "noise_rng": json.dumps(self._noise_state()),
            "w_c": self.w_c.copy(), "W_a": self.W_a.copy(),
        }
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
        configuration (fingerprint), other shapes, non-finite or out-of-bound weights, negative
        counters.  Raises ConfigError (one line, naming what is wrong)."""
        ref = self.state_dict()
        missing = [k for k in ("format_version", "config_fingerprint", "n", "m", "k", "task_k", "task", "w_c", "W_a", "noise_rng")
                   if k not in s]
        if missing:
            raise ConfigError(f"checkpoint: missing {missing[0]!r} (not a checkpoint of this version, or truncated)")
        try:
            version = int(np.asarray(s["format_version"]))
            counters = {k: np.asarray(s[k]) for k in ("n", "m", "k", "task_k", "task")}
        except (TypeError, ValueError):
            raise ConfigError("checkpoint: format_version and the counters must be integers") from None
        if version != CHECKPOINT_VERSION:
            raise ConfigError(f"checkpoint: format version {version}, this lhl_mujoco reads {CHECKPOINT_VERSION}")
        if str(s["config_fingerprint"]) != ref["config_fingerprint"]:
            raise ConfigError("checkpoint: written by a controller of another configuration (config fingerprint differs)")
        for k, v in counters.items():
            if v.ndim or v.dtype.kind not in "iu":
                raise ConfigError(f"checkpoint: {k} must be an integer, got {v!r}")
        if int(s["n"]) != self.n or int(s["m"]) != self.m:
            raise ConfigError(f"checkpoint is for n={int(s['n'])}, m={int(s['m'])}, controller has n={self.n}, m={self.m}")
        for k in ("k", "task_k", "task"):
            if int(s[k]) < 0:
                raise ConfigError(f"checkpoint: step counter {k} = {int(s[k])} must be >= 0")
        lim = self.config.divergence_weights
        for k, r in ref.items():
            if not isinstance(r, np.ndarray) or r.dtype.kind != "f":
                continue
            v = s.get(k)
            if v is None:
                if k in ("w_c", "W_a") or k.startswith("V_"):
                    raise ConfigError(f"checkpoint: missing {k!r}")
                continue
            v = np.asarray(v)
            if v.dtype.kind not in "fiu" or (k in ("w_c", "W_a", "rank") or k.startswith("V_")) and v.shape != r.shape:
                raise ConfigError(f"checkpoint: {k} has shape {v.shape} (dtype {v.dtype}), the controller needs {r.shape}")
            if np.all(np.isfinite(r)) and not np.all(np.isfinite(v)):
                raise ConfigError(f"checkpoint: {k} contains NaN/inf")
            if (k in ("w_c", "W_a") or k.startswith("V_")) and v.size and float(np.max(np.abs(v))) > lim:
                raise ConfigError(f"checkpoint: {k} reaches |w| = {float(np.max(np.abs(v))):.3g} > divergence_weights {lim:.3g}")

    def load_state_dict(self, s: dict):
        self.check_state_dict(s)
        self.broken = None
        st = self.state
        st.epoch += 1
        st.k, st.task_k, st.task = int(s["k"]), int(s["task_k"]), int(s["task"])
        st.rank = (int(s["rank"][0]), float(s["rank"][1]))
        self.noise_rng.bit_generator.state = json.loads(str(s["noise_rng"]))
        if self.backend_step is not None:
            self.backend_step.drop_noise()  # draws made ahead from the replaced stream
        self.w_c = np.array(s["w_c"], float)
        self.W_a = np.array(s["W_a"], float)
        self.cfeat.set_params([np.array(s[f"V_c{i}"], float) for i in range(len(self.cfeat.weights))])
        self.afeat.set_params([np.array(s[f"V_a{i}"], float) for i in range(len(self.afeat.weights))])
        st.V_c, st.V_a = self.cfeat.weights, self.afeat.weights  # set_params replaced the networks' lists
        for prefix, obj in (("buffer", self.buffer), ("sums", self.sums), ("critic_ewc", self.critic_ewc), ("actor_ewc", self.actor_ewc)):
            if obj is not None:
                sub = {k.split("/", 1)[1]: v for k, v in s.items() if k.startswith(prefix + "/")}
                sub = {k: (None if (isinstance(v, np.ndarray) and v.dtype == object) else v) for k, v in sub.items()}
                obj.load(sub)

    def save(self, path) -> Path:
        """Write the whole controller state (weights, anchors, Fisher, replay, counters, RNG, the
        format version and the configuration's fingerprint); returns the path written (``.npz``
        is appended when ``path`` lacks it, as numpy does)."""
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
    def load(cls, path, input_matrix) -> LHLController:
        """A controller from :meth:`save`'s file, checked (:meth:`check_state_dict`); a truncated,
        tampered or foreign file is a one-line ConfigError."""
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
        try:
            cfg = ControllerConfig.from_dict(json.loads(str(s["config"])))
            ctrl = cls(cfg, int(s["n"]), int(s["m"]), input_matrix, int(s["seed"]))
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
