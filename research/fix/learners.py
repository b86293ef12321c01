"""Prototype learners for issue 17 (numpy backend; core is left untouched while perf rewrites it).

``FixLHL(config, n, m, input_matrix, seed, ee=..., target=..., rho_ee=...)`` is an LHLController with:

* ``ee="learned"`` (the controller as it is), ``"model"``: the critic's e-e block is not fitted but
  pinned to the value of u0's feedback on the sampled double integrator with the known g(x):
  P_ee = dlyap(sqrt(gamma) (A_kin - g K0)', Q + K0' R K0), A_kin = [[I, dt I], [0, I]] (f's gravity
  stiffness and Coriolis terms left out); the other features are fitted by LSPE with the pinned
  part moved into the TD target (L' = L + w_ee' (gamma phi_ee(X1) - phi_ee(X))).
* ``target="greedy"`` (eq (25) as it is) or ``"e0"``: the actor's target is the critic's greedy
  control with its own gain on e removed, u*(X) - K_c(A_kin) e (issue 17's lead (a)).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from lhl_mujoco.core import laws
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.replay import ReplaySums


def kinematic_A(n: int, dt: float) -> np.ndarray:
    nq = n // 2
    A = np.eye(n)
    A[:nq, nq:] = dt * np.eye(nq)
    return A


class FixLHL(LHLController):
    def __init__(self, config, n, m, input_matrix, seed=0, ee="learned", target="greedy", dt=0.01):
        super().__init__(config, n, m, input_matrix, seed)
        self.ee, self.target, self.dt = ee, target, dt
        self.A_kin = kinematic_A(n, dt)
        i, j = self.cfeat.iu  # monomials of z = [X; 1] (first block of every quadratic feature map)
        nq = len(i)
        self.mask_ee = np.zeros(self.cfeat.dim, bool)
        self.mask_ee[:nq] = (i < n) & (j < n)
        self.free = ~self.mask_ee
        if ee == "model":
            self.sums = ReplaySums(int(self.free.sum()), config.critic.replay_rho if config.critic.replay else 0.0)
            self.w_c = self.w_c.copy()
            self.w_c[self.mask_ee] = self._w_ee(np.zeros(n))

    # ---------------------------------------------------------------- the pinned e-e block
    def P_ee(self, x):
        g = np.asarray(self.input_matrix(x), float)
        Acl = self.A_kin - g @ self.K0
        S = self.Q + self.K0.T @ self.R @ self.K0
        return scipy.linalg.solve_discrete_lyapunov(np.sqrt(self.config.gamma) * Acl.T, S)

    def _w_ee(self, x):
        P = np.zeros((self.d + 1, self.d + 1))
        P[: self.n, : self.n] = self.P_ee(x)
        return self.cfeat.from_matrix(P)[: len(self.cfeat.iu[0])][self.mask_ee[: len(self.cfeat.iu[0])]]

    def _learn_critic_lspe(self, X, X1, L, hold=False):
        if self.ee != "model":
            return super()._learn_critic_lspe(X, X1, L, hold)
        cc, gamma = self.config.critic, self.config.gamma
        w_ee = self._w_ee(X[: self.n] + X[self.n:])
        self.w_c = self.w_c.copy()
        self.w_c[self.mask_ee] = w_ee
        phi, phi1 = self.cfeat(X), self.cfeat(X1)
        E0, dphi = laws.td_error(L, self.w_c, phi, phi1, gamma)
        f = self.free
        Lp = L + float(dphi[~f] @ w_ee)
        self.sums.add(phi[f], dphi[f], Lp)
        S = self.sums
        if hold:
            return float(E0), 0
        M = S.Sff + cc.lspe_delta * S.n_eff * np.eye(int(f.sum()))
        chol = laws.stable_cholesky(M)
        wf = self.w_c[f]
        prev, iters = np.inf, 0
        for _ in range(1 + cc.inner_iterations):
            w_new, step = laws.lspe_step(wf, chol, S.SfL, S.Sfd, cc.lspe_eta)
            size = float(step @ step)
            if size > prev:
                break
            prev = size
            wf = w_new
            iters += 1
        self.w_c[f] = wf
        return float(E0), iters

    # ---------------------------------------------------------------- the actor's target
    def _learn_actor(self, x, xd, X, X1, u):
        if self.target == "greedy":
            return super()._learn_actor(x, xd, X, X1, u)
        # the parent's law with u* replaced by u*(X) - K_c e: patch the greedy for this one call
        e = X[: self.n]
        orig = laws.greedy_control_implicit_quadratic
        A = self.A_kin

        def greedy_e0(P, X_next, G, u_applied, R, gamma):
            us, ok = orig(P, X_next, G, u_applied, R, gamma)
            d = np.zeros_like(X_next)
            d[: self.n] = A @ e
            us0, _ = orig(P, X_next - d, G, u_applied, R, gamma)
            # the parent forms u~ = u0(e) + u_hat - u*: returning u*_0 + u0(e) makes it u_hat - u*_0,
            # the policy at e = 0 against the greedy control at e = 0
            return us0 + self.u0(e), ok

        laws.greedy_control_implicit_quadratic = greedy_e0
        try:
            return super()._learn_actor(x, xd, X, X1, u)
        finally:
            laws.greedy_control_implicit_quadratic = orig


def copy_fix(ctrl: FixLHL, **changes) -> FixLHL:
    """A numpy copy of a FixLHL with config changes (the diagnostic's frozen-critic fixed-point test)."""
    cfg = ctrl.config.replace(**changes)
    c = FixLHL(cfg, ctrl.n, ctrl.m, ctrl.input_matrix, ctrl.seed, ee=ctrl.ee, target=ctrl.target, dt=ctrl.dt)
    s = ctrl.state_dict()
    s["config_fingerprint"] = c.state_dict()["config_fingerprint"]
    sums = ctrl.sums
    c.load_state_dict(s) if ctrl.ee != "model" else _load_model_state(c, s, sums)
    return c


def _load_model_state(c, s, sums):
    """load_state_dict checks the sums' shapes against the full feature map; the pinned-block critic keeps
    sums of the free features only, so they are copied after the rest."""
    import copy as _copy

    s = {k: v for k, v in s.items() if not k.startswith("sums/")}
    c.sums = None
    c.load_state_dict(s)
    c.sums = _copy.deepcopy(sums)
