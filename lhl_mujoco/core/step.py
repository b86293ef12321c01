"""The controller step of Section III as two kernels, :func:`act_step` and :func:`learn_step`.

Both take a *context* ``c``: one object with the controller's constants, references to its state
arrays (weights, replay stack or sums, Fisher, anchors, counters) and scratch.  Its fields are
:data:`FIELDS`; the controller builds it (``LHLController._context``).  Run from Python, the
kernels are the readable reference (backend ``numpy``); the compiled backend runs the very same
functions on a numba structref with the same fields (``lhl_mujoco.backends.numba_step``), so the
two differ only in rounding.  What the kernels do not do stays in Python for both backends: the
probing noise (drawn in blocks), g(x) of a plant other than the paper arm, the rank check of the
replay stack (LAPACK), the batch fit of an evaluation block (``actor.pi_block``), and the error
messages.

One sample (rollout.py):

    u(k) = act_step(x(k), x_d(k))               u0, the actor (24)/(36), the probing noise
    x(k+1) = plant.step(u(k))
    learn_step(x(k), x_d(k), u(k), x(k+1), x_d(k+1))
        critic: TD error (14); LSPE (D13) or the time-driven law (21) with replay (19)-(22);
                L inner iterations (23); consolidation (32)/(33)
        actor:  u* (10) or its implicit form (D15), input error (25), law (29)/(37), consolidation (D18)

A kernel returns a status (:data:`OK` or a code below); the Python caller words the error.
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core.consolidation import fisher_add_diagonal, fisher_add_full
from lhl_mujoco.core.kernel import kernel
from lhl_mujoco.core.laws import (
    actor_error_into,
    actor_output_step_into,
    actor_step_cap_into,
    anchored_window_solve_into,
    critic_output_step_into,
    drift_torque_into,
    ewc_grad_diagonal_into,
    ewc_grad_full_into,
    greedy_control_into,
    greedy_implicit_into,
    hidden_replay_into,
    hidden_step_into,
    lspe_direction,
    lspe_preconditioner,
    pin_quadratic_block,
    proximal_into,
    replay_hidden_sum,
    td_error_into,
    u0_error_value_into,
    utility,
    window_sums_add,
)
from lhl_mujoco.core.linalg import axpy, matmul, matvec, vecmat
from lhl_mujoco.core.networks import actor_phi, critic_jacobian, critic_local_matrix, critic_phi, mlp_backward, mlp_forward
from lhl_mujoco.core.problem import paper_arm_input_matrix
from lhl_mujoco.core.replay import replay_admit, replay_is_independent, sums_add
from lhl_mujoco.errors import ConfigError

__all__ = ["FIELDS", "OK", "BAD_SHAPE", "NOT_FINITE", "NOT_POSITIVE_DEFINITE", "DIVERGED", "EE_UNSTABLE", "StepContext",
           "act_step", "learn_step", "noise_active", "actor_learns", "pi_position"]

OK = 0
NOT_POSITIVE_DEFINITE = 3  # the critic's normal matrix, even with jitter (LinAlgError)
DIVERGED = 4  # a weight left the finite / divergence_weights range (ControllerDiverged)
EE_UNSTABLE = 5  # critic.ee_block 'u0': u0's sampled loop is not stable under the discount (D33)
BAD_SHAPE = 10  # + the argument's index: x, x_d, u, x_next, x_d_next
NOT_FINITE = 20  # + the argument's index
NO_WINDOW = 1 << 62  # an open-ended learning window
#: actor.window_solve's ridge toward the iterate, relative to the mean diagonal (D37)
WINDOW_SOLVE_RIDGE = 1e-6

#: The context's fields, in the order the compiled backend declares them.
FIELDS = (
    # sizes and the problem (7), u0 of Section IV, the probing noise, the divergence bound
    "n", "m", "d", "p", "gamma", "Q", "R", "R_inv", "K0", "residual", "u0_steps", "noise_std", "noise_steps",
    "noise_per_task", "lim", "g_dt", "g",
    # the critic (13)/(34): features, law, replay, LSPE, consolidation
    "critic_mlp", "critic_kind", "lspe", "iu0", "iu1", "centres_c", "width_c", "V_c", "n_vc", "acts_c", "bias_c",
    "B_c", "alpha_J", "hidden_c", "k_v_c", "L", "frozen_td", "replay", "gate_full_rank", "tolerance", "rho", "eta",
    "delta", "diag_ridge", "tol_scale", "critic_only_noise", "ewc", "ewc_w_on", "lam_w", "ewc_v_on", "lam_v",
    # critic.ee_block 'u0' (D33): the e-e monomials' indices, Q + K0^T R K0, the sample time of A_kin;
    # the features the LSPE sums run over (all p, or the p_free that are not pinned)
    "ee_u0", "ee_idx", "S_ee", "dt", "free",
    # the actor (24)/(36): features, law, consolidation, averaging, policy iteration
    "actor_kind", "V_a", "n_va", "acts_a", "bias_a", "centres_a", "width_a", "vel_a", "B_a", "alpha_u", "hidden_a", "sign_a",
    "k_v_a", "implicit", "clip", "clip_norm", "win_start", "win_stop", "consolidation", "fisher_in_window",
    "cons_mode", "lam_a", "average_from", "pi_block", "pi_warmup", "va_sq", "target_e0",
    "target_drift", "clip_step", "window_solve",
    # state arrays (references into ControllerState)
    "w_c", "W_a", "buf_Xp", "buf_Xn", "buf_L", "buf_counters", "Sff", "Sfd", "SfL", "n_eff", "chol", "rscale",
    "acc_w", "cnt_w", "F_w", "w_star", "acc_V", "cnt_V", "F_V", "V_star", "acc_a", "cnt_a", "F_a", "W_star",
    "Lp", "FWs", "W_sum", "W_cnt", "S_pp", "S_pt", "S_cnt",
    # scratch
    "Xa", "Xa1", "z", "t_c", "D_c", "H_c0", "H_c1", "A_c0", "A_c1", "H_p", "H_n", "A_s", "dphi", "dphi_j", "E_j",
    "g_w", "g_V", "grads0", "grads1", "be", "r_rep", "delta_b", "da", "M", "tmp_p", "r", "step", "J", "grad_d",
    "P", "G", "u_star", "u_hat", "u_pol", "CG", "H_a", "A_a", "D_a", "be_a", "P_ee", "A_ee", "T_ee", "U_ee", "Xe0",
    "W_prev", "ut_raw", "M_w", "L_w", "rhs_w", "col_w", "t_w", "phi_f", "dphi_f", "w_f", "g_f",
)

#: critic.ee_block 'u0' (D33): the LSPE sums, the preconditioner's factor and the passes run over the
#: p_free features that are not pinned (:func:`critic_free_features`); False runs them over all p, the
#: pinned features as zero rows and columns (the layout before; the same fixed point, to round-off),
#: for a comparison in one process (research/perf/free_features.py, tests/core/test_free_features.py).
#: Read when a controller is built.
COMPRESS_PINNED = True


def critic_free_features(iu0, iu1, n: int, p: int, ee_u0: bool, compress: bool | None = None):
    """(ee_idx, free): the e-e monomials z_a z_b, a, b < n, of the critic's quadratic block (``iu0``,
    ``iu1``: each monomial's pair; the block comes first, any further features after it), pinned with
    critic.ee_block 'u0' (D33; none otherwise), and the features of the p the LSPE fits: every other
    one (all p where none is pinned or ``compress`` is False; default :data:`COMPRESS_PINNED`).
    Both int64, increasing.

    Parameters
    ----------
    iu0, iu1 : numpy.ndarray of shape (p_quadratic,)
    n : int
        The state size (e is X_a[:n]).
    p : int
        The critic's feature count (p_quadratic plus any RBF / trigonometric features).
    ee_u0 : bool
        critic.ee_block == 'u0'.
    compress : bool, optional

    Returns
    -------
    tuple of numpy.ndarray
    """
    iu0, iu1 = np.asarray(iu0), np.asarray(iu1)
    if iu0.shape[0] > p:
        raise ConfigError(f"critic features: {iu0.shape[0]} quadratic monomials but p = {p}")
    ee = np.flatnonzero((iu0 < n) & (iu1 < n)).astype(np.int64) if ee_u0 else np.zeros(0, np.int64)
    compress = COMPRESS_PINNED if compress is None else compress
    free = np.setdiff1d(np.arange(p), ee).astype(np.int64) if compress else np.arange(p, dtype=np.int64)
    return ee, free


class StepContext:
    """A plain attribute bag with the fields of :data:`FIELDS` (what the reference kernels get).

    Parameters
    ----------
    **fields
        Every name of :data:`FIELDS`, and no other.
    """

    def __init__(self, **fields):
        missing = set(FIELDS) - set(fields)
        extra = set(fields) - set(FIELDS)
        if missing or extra:
            raise ConfigError(f"step context: missing {sorted(missing)}, unknown {sorted(extra)}")
        self.__dict__.update(fields)

    def values(self) -> tuple:
        """The fields' values in :data:`FIELDS` order."""
        return tuple(self.__dict__[f] for f in FIELDS)


# ----------------------------------------------------------------------------- schedules
@kernel
def noise_active(c, k, task_k):
    """Whether the probing noise is on at step k (task-local task_k with noise_per_task).

    Parameters
    ----------
    c : StepContext
        The step's context (the controller's configuration and state, :data:`FIELDS`).
    k : int
        The global step.
    task_k : int
        The task-local step.

    Returns
    -------
    bool
    """
    kk = task_k if c.noise_per_task else k
    return c.noise_std > 0.0 and kk < c.noise_steps


@kernel
def actor_learns(c, task_k):
    """Whether task-local step task_k lies in the actor's learn_window (D17).

    Parameters
    ----------
    c : StepContext
        The step's context (the controller's configuration and state, :data:`FIELDS`).
    task_k : int
        The task-local step.

    Returns
    -------
    bool
    """
    return c.win_stop < 0 or (c.win_start <= task_k and task_k < c.win_stop)


@kernel
def pi_position(c, task_k):
    """actor.pi_block: the position of task_k in its evaluation block, -1 outside blocks (an
    incomplete last block is not used).

    Parameters
    ----------
    c : StepContext
        The step's context (the controller's configuration and state, :data:`FIELDS`).
    task_k : int
        The task-local step.

    Returns
    -------
    int
    """
    N = c.pi_block
    if N <= 0:
        return -1
    start = c.win_start if c.win_stop >= 0 else 0
    stop = c.win_stop if c.win_stop >= 0 else NO_WINDOW
    if task_k < start or task_k >= stop:
        return -1
    pos = (task_k - start) % N
    if task_k - pos + N > stop:
        return -1
    return pos


@kernel
def augment(x, xd, X):
    """X_a = [x - x_d; x_d], eq (6)."""
    n = x.shape[0]
    X[:n] = x - xd
    X[n:] = xd
    return X


@kernel
def check_input(x, size, index):
    """OK, or the status of argument ``index`` of the wrong size or not finite."""
    if x.shape[0] != size:
        return BAD_SHAPE + index
    for v in x:
        if not np.isfinite(v):
            return NOT_FINITE + index
    return OK


# ----------------------------------------------------------------------------- act
@kernel
def policy_mix(c, X, k, u_hat, u):
    """u = u0(e) + u_hat ('residual', D3); u0(e) for the first u0_steps, then u_hat ('replace');
    u0(e) = -K0 e of Section IV."""
    if c.residual:
        matvec(c.K0, X[: c.n], u)
        u[:] = u_hat - u
    elif k < c.u0_steps:
        matvec(c.K0, X[: c.n], u)
        u *= -1.0
    else:
        u[:] = u_hat
    return u


@kernel
def act_step(c, x, xd, k, task_k, noise, i_noise, with_noise, u, u_hat):
    """act(): u(k) of the policy at X_a(k) into ``u`` (plus ``noise[i_noise]`` scaled by noise_std
    while the probing noise is on and ``with_noise``) and the learned part u_hat = W_a^T phi_a(X_a)
    into ``u_hat``.  Returns OK or the status of a bad x / x_d.

    Parameters
    ----------
    c : StepContext
        The step's context (the controller's configuration and state, :data:`FIELDS`).
    x, xd : numpy.ndarray of shape (n,)
        State and reference at step k.
    k : int
        The global step.
    task_k : int
        The task-local step.
    noise : numpy.ndarray of shape (B, m)
        A block of standard normal draws.
    i_noise : int
        The row of ``noise`` this step uses.
    with_noise : bool
        Add the probing noise while it is on.
    u, u_hat : numpy.ndarray of shape (m,)
        Written in place: the control and its learned part.

    Returns
    -------
    int
        A status code (OK = 0).
    """
    s = check_input(x, c.n, 0)
    if s == OK:
        s = check_input(xd, c.n, 1)
    if s != OK:
        return s
    X = augment(x, xd, c.Xa)
    q = actor_phi(c.actor_kind, X, c.V_a, c.n_va, c.acts_a, c.bias_a, c.centres_a, c.width_a, c.vel_a, c.D_a, c.H_a, c.A_a)
    vecmat(c.H_a[c.n_va, :q], c.W_a, u_hat)
    policy_mix(c, X, k, u_hat, u)
    if with_noise and noise_active(c, k, task_k):
        u += c.noise_std * noise[i_noise]
    return OK


# ----------------------------------------------------------------------------- learn: the critic
@kernel
def critic_layers(c, X, H, A):
    """The critic's layers at X into H, A; phi_c(X) is H[c.n_vc, :c.p] (13)/(34)."""
    if c.critic_mlp:
        mlp_forward(X, c.V_c, c.n_vc, c.acts_c, c.bias_c, H, A)
    else:
        critic_phi(c.critic_kind, X, c.iu0, c.iu1, c.centres_c, c.width_c, c.z, c.t_c, c.D_c, H[0, : c.p])
    return H


@kernel
def critic_td(c, X, X1, L):
    """E_TD (14) at the current weights (no learning)."""
    nl, p = c.n_vc, c.p
    critic_layers(c, X, c.H_c0, c.A_c0)
    critic_layers(c, X1, c.H_c1, c.A_c1)
    return td_error_into(L, c.w_c, c.H_c0[nl, :p], c.H_c1[nl, :p], c.gamma, c.dphi)


@kernel
def pin_ee_block(c, g):
    """critic.ee_block 'u0' (D33): the e-e monomials' weights <- u0's value on the sampled double
    integrator with g = g(x(k)) (:func:`~lhl_mujoco.core.laws.u0_error_value_into`).  Returns
    whether that loop is stable under the discount (the weights are left as they were if not)."""
    if not u0_error_value_into(g, c.K0, c.S_ee, c.gamma, c.dt, c.P_ee, c.A_ee, c.T_ee, c.U_ee):
        return False
    pin_quadratic_block(c.P_ee, c.iu0, c.iu1, c.ee_idx, c.w_c)
    return True


@kernel
def lspe_critic(c, X, X1, L, hold):
    """Least-squares TD critic (D13): the forgetting sums of current + replayed samples, the
    preconditioner's factor (:func:`lspe_preconditioner`), then 1 + L preconditioned steps, stopped
    early when a step grows; with critic consolidation the term (32) enters with weight n_eff (the
    sums are sums, F_w a mean).  With critic.ee_block 'u0' the e-e monomials' weights are already
    pinned (:func:`pin_ee_block`): those features are zero to the fit and the target is
    L + w_ee^T (gamma phi_ee(X1) - phi_ee(X)), so only the other weights are fitted (D33).  The sums,
    the factor and the steps run over the features ``c.free`` (gathered into c.phi_f, c.dphi_f, c.w_f;
    the steps scattered back into w_c): the p_free unpinned ones, whose rows of the full-size sums are
    all there is (a pinned feature's rows and columns are zero and its step is zero), or all p.
    Returns (E_TD before the steps, steps taken), -1 steps when the normal matrix is not positive
    definite even with jitter."""
    p = c.p
    E0 = critic_td(c, X, X1, L)
    phi = c.H_c0[0, :p]
    if c.ee_u0:  # the pinned e-e block (D33): its part of the TD error moves into the target
        for k in range(c.ee_idx.shape[0]):
            f = c.ee_idx[k]
            L += c.w_c[f] * c.dphi[f]
            phi[f] = 0.0
            c.dphi[f] = 0.0
    fr = c.free
    pf = fr.shape[0]
    w = c.w_c
    phi_f, w_f = c.phi_f, c.w_f
    for i in range(pf):
        f = fr[i]
        phi_f[i] = phi[f]
        c.dphi_f[i] = c.dphi[f]
        w_f[i] = w[f]
    sums_add(c.Sff, c.Sfd, c.SfL, c.n_eff, c.rho, phi_f, c.dphi_f, L)
    if c.ewc:
        fisher_add_full(c.acc_w, c.cnt_w, c.dphi)
    if hold:  # actor.pi_warmup: too few samples of the new policy to step on
        c.rscale[0] = 0.0  # the factor did not follow these samples: exact at the next step
        return E0, 0
    n_eff = c.n_eff[0]
    # the regulariser inside the factor, in samples: decays by rho, refreshed (at tol_scale times the
    # exact) once it falls below 1/tol_scale of the exact n_eff; always refreshed for tol_scale = 1
    rs = c.rscale[0] * c.rho
    refresh = not n_eff <= c.tol_scale * rs
    if refresh:
        rs = c.tol_scale * n_eff
    lam_F = c.lam_w if c.ewc_w_on else 0.0
    if not lspe_preconditioner(c.Sff, n_eff, c.delta, c.diag_ridge, c.F_w, lam_F, refresh, c.tol_scale, c.rho, phi_f,
                               c.chol, c.M, c.tmp_p, fr):
        return E0, -1
    c.rscale[0] = rs
    c.g_f[:] = 0.0
    prev = np.inf
    iters = 0
    for _ in range(1 + c.L):
        if c.ewc_w_on:
            ewc_grad_full_into(c.F_w, w, c.w_star, c.lam_w, c.g_w)
            for i in range(pf):
                c.g_f[i] = c.g_w[fr[i]] * n_eff
        size = lspe_direction(w_f, c.chol, c.SfL, c.Sfd, c.g_f, c.r, c.step)
        if size > prev:
            break
        prev = size
        axpy(c.eta, c.step, w_f)
        for i in range(pf):
            w[fr[i]] = w_f[i]
        iters += 1
    return E0, iters


@kernel
def gradient_critic(c, X, X1, L, rank):
    """Time-driven law (21) (+ consolidation (32)) with concurrent learning on the replay stack
    (19)-(22), then L inner iterations (23)/(33) (the TD errors frozen within the interval as
    printed, or recomputed, D7); the Fisher samples of (31); the admission of the transition to the
    stack.  Returns (E_TD at the first iteration, iterations)."""
    nl, p = c.n_vc, c.p
    H0, H1 = c.H_c0, c.H_c1
    size = c.buf_counters[0]
    use_replay = c.replay and size > 0 and not (c.gate_full_rank and rank < p)
    l = size if use_replay else 0
    w = c.w_c
    E = 0.0
    E0 = 0.0
    for it in range(1 + c.L):
        if it == 0 or not c.frozen_td:
            E = critic_td(c, X, X1, L)
            for j in range(l):  # (20): every replayed sample at the current weights
                critic_layers(c, c.buf_Xp[j], c.H_p[j], c.A_s)
                critic_layers(c, c.buf_Xn[j], c.H_n[j], c.A_s)
                c.E_j[j] = td_error_into(c.buf_L[j], w, c.H_p[j, nl, :p], c.H_n[j, nl, :p], c.gamma, c.dphi_j[j])
            if it == 0:
                E0 = E
        if c.ewc_w_on:
            ewc_grad_full_into(c.F_w, w, c.w_star, c.lam_w, c.g_w)
        else:
            c.g_w[:] = 0.0
        critic_output_step_into(w, c.dphi, E, c.alpha_J, c.dphi_j[:l], c.E_j[:l], c.g_w)
        if c.hidden_c >= 0:
            normalized = c.hidden_c == 1
            for i in range(nl):
                V = c.V_c[i]
                a, b = V.shape
                G = c.g_V[i]
                if c.ewc_v_on:
                    ewc_grad_diagonal_into(c.F_V[i], V, c.V_star[i], c.lam_v, G)
                else:
                    G[:, :] = 0.0
                be = c.be[:b]
                be[:] = (c.k_v_c * E) * c.B_c[i]
                replay_hidden_sum(c.H_n[:l, i, :a], c.E_j[:l], c.k_v_c, normalized, c.r_rep[:a])
                hidden_step_into(V, H1[i, :a], be, normalized, -1.0)
                hidden_replay_into(V, -1.0, c.r_rep[:a], c.B_c[i], G)
    if c.ewc:  # Fisher samples for (31)-(33): J = d E_TD / d weights at the new weights
        critic_td(c, X, X1, L)
        fisher_add_full(c.acc_w, c.cnt_w, c.dphi)
        if c.critic_mlp:
            mlp_backward(c.V_c, nl, c.acts_c, H1, c.A_c1, w, c.delta_b, c.da, c.grads1, True)
            mlp_backward(c.V_c, nl, c.acts_c, H0, c.A_c0, w, c.delta_b, c.da, c.grads0, True)
            for i in range(nl):
                G = c.grads1[i]
                G *= c.gamma
                G -= c.grads0[i]
                fisher_add_diagonal(c.acc_V[i], c.cnt_V[i], G)
    if c.replay:  # admission to the stack (19)-(22), with the updated weights
        critic_td(c, X, X1, L)
        for j in range(size):
            critic_layers(c, c.buf_Xp[j], c.H_p[j], c.A_s)
            critic_layers(c, c.buf_Xn[j], c.H_n[j], c.A_s)
            c.dphi_j[j] = c.gamma * c.H_n[j, nl, :p] - c.H_p[j, nl, :p]
        if replay_is_independent(c.dphi, c.dphi_j, size, c.tolerance):
            replay_admit(c.buf_Xp, c.buf_Xn, c.buf_L, c.buf_counters, X, X1, L)
    return E0, 1 + c.L


# ----------------------------------------------------------------------------- learn: the actor
@kernel
def value_gradient(c, X):
    """d J_hat / d X_a = (d phi_c / d X_a)^T w_c at X, into c.grad_d (used by (10))."""
    if c.critic_mlp:
        mlp_forward(X, c.V_c, c.n_vc, c.acts_c, c.bias_c, c.H_c1, c.A_c1)
        mlp_backward(c.V_c, c.n_vc, c.acts_c, c.H_c1, c.A_c1, c.w_c, c.delta_b, c.da, c.grads1, False)
        c.grad_d[:] = c.delta_b[: c.d]
    else:
        critic_jacobian(c.critic_kind, X, c.iu0, c.iu1, c.centres_c, c.width_c, c.z, c.t_c, c.D_c, c.J)
        vecmat(c.w_c, c.J, c.grad_d)
    return c.grad_d


@kernel
def actor_step(c, X, X1, u, g, task_k, ut):
    """u* of (10) (or its implicit form, D15), input error (25) into ``ut``, the law (29)/(37) with
    consolidation (D18: explicit gradient or proximal), the hidden layers' laws, and the iterate
    average of ``actor.average_from``.  With actor.target 'greedy-at-zero-error' (D33) u~ is
    u_hat(X_a) - u*(X_a(k+1) - [A_kin e(k); 0]): the feed-forward against the greedy control of the
    transition with zero error (the critic's gain on e(k) drops out of the target).  With
    'observed-drift' (D34) u~ is u_hat(X_a) - [u(k) - g^+ (e(k+1) - A_kin e(k))]: the feed-forward
    against the torque the measured transition asks for (:func:`~lhl_mujoco.core.laws.drift_torque_into`;
    the critic does not enter the target).  With actor.error_clip_on 'step' (D37) and a consolidation
    step, the clip caps the sum of (29) with the unclipped u~ and that step
    (:func:`~lhl_mujoco.core.laws.actor_step_cap_into`); ``ut`` (the recorded u~) is clipped as before.
    With actor.window_solve (D37) and a consolidation step, W_a at the window's last step is the
    anchored law's fixed point over the window's samples
    (:func:`~lhl_mujoco.core.laws.anchored_window_solve_into`), after the iterate average."""
    n = c.n
    learns = actor_learns(c, task_k)
    q = actor_phi(c.actor_kind, X, c.V_a, c.n_va, c.acts_a, c.bias_a, c.centres_a, c.width_a, c.vel_a, c.D_a, c.H_a, c.A_a)
    phi = c.H_a[c.n_va, :q]
    if c.consolidation and (learns or not c.fisher_in_window):
        fisher_add_full(c.acc_a, c.cnt_a, phi)
    G = c.G  # G(X_a) = [g; 0], eq (6)
    G[:n] = g
    G[n:] = 0.0
    Xg = X1
    if c.target_e0 or c.target_drift:  # D33 / D34: X_a(k+1) - [A_kin e(k); 0]
        Xg = c.Xe0
        Xg[:] = X1
        nq = n // 2
        for i in range(nq):
            Xg[i] -= X[i] + c.dt * X[nq + i]
            Xg[nq + i] -= X[nq + i]
    if c.target_drift:  # actor.target 'observed-drift' (D34): the torque the measured f(x(k)) asks for
        drift_torque_into(g, Xg[:n], u, c.u_star)
    elif c.implicit:
        critic_local_matrix(c.critic_kind, c.w_c, Xg, c.iu0, c.iu1, c.centres_c, c.width_c, c.t_c, c.D_c, c.P)
        greedy_implicit_into(c.P, Xg, G, u, c.R, c.R_inv, c.gamma, c.u_star)
    else:
        greedy_control_into(G, value_gradient(c, Xg), c.R_inv, c.gamma, c.u_star)
    vecmat(phi, c.W_a, c.u_hat)  # (25): the actor's own output against u*
    if c.residual and not (c.target_e0 or c.target_drift):
        matvec(c.K0, X[:n], c.u_pol)
        c.u_pol[:] = c.u_hat - c.u_pol
    else:
        c.u_pol[:] = c.u_hat
    actor_error_into(c.u_pol, c.u_star, c.clip, c.clip_norm, ut)
    if not learns or c.alpha_u == 0.0 or c.pi_block > 0:
        return ut
    solve = c.window_solve and c.cons_mode != 0
    if solve:  # actor.window_solve (D37): the window's sums of the anchored law's fixed point
        if task_k == c.win_start or c.S_cnt[0] == 0:
            c.S_pp[:, :] = 0.0
            c.S_pt[:, :] = 0.0
            c.S_cnt[0] = 0
        c.t_w[:] = c.u_hat - (c.u_pol - c.u_star)  # what u_hat is stepped toward
        window_sums_add(c.S_pp, c.S_pt, c.S_cnt, phi, c.t_w)
    if c.cons_mode == 1:  # the explicit consolidation gradient lambda_a F_a (W - W*) of the weights before the step
        matmul(c.F_a, c.W_a - c.W_star, c.CG)
        c.CG *= c.lam_a
    else:
        c.CG[:, :] = 0.0
    if c.clip_step and c.cons_mode != 0:
        # actor.error_clip_on 'step' (D37): (29) with the unclipped u~ plus the consolidation step, their sum capped
        c.W_prev[:, :] = c.W_a
        c.ut_raw[:] = c.u_pol - c.u_star
        actor_output_step_into(c.W_a, phi, c.ut_raw, c.alpha_u, c.CG)
        if c.cons_mode == 2:
            proximal_into(c.W_a, c.Lp, c.FWs)
        actor_step_cap_into(c.W_a, c.W_prev, phi, c.alpha_u, c.clip, c.clip_norm)
    else:
        actor_output_step_into(c.W_a, phi, ut, c.alpha_u, c.CG)
        if c.cons_mode == 2:
            proximal_into(c.W_a, c.Lp, c.FWs)
    if c.hidden_a >= 0:
        normalized = c.hidden_a == 1
        for i in range(c.n_va):
            V = c.V_a[i]
            a, b = V.shape
            be = c.be_a[:b]
            matvec(c.B_a[i], ut, be)
            be *= c.k_v_a
            hidden_step_into(V, c.H_a[i, :a], be, normalized, c.sign_a)
    if c.average_from >= 0 and task_k >= c.average_from:
        # iterate averaging over [average_from, learn_window stop): W_a <- the average at the end
        if c.W_cnt[0] == 0:
            c.W_sum[:, :] = c.W_a
        else:
            c.W_sum += c.W_a
        c.W_cnt[0] += 1
        if task_k == c.win_stop - 1:
            c.W_a[:, :] = c.W_sum / c.W_cnt[0]
            c.W_cnt[0] = 0
    if solve and task_k == c.win_stop - 1:
        anchored_window_solve_into(c.S_pp, c.S_pt, c.S_cnt[0], c.F_a, c.W_star, c.lam_a, WINDOW_SOLVE_RIDGE, c.M_w, c.L_w,
                                   c.rhs_w, c.col_w, c.W_a)
        c.S_cnt[0] = 0
    return ut


@kernel
def squares_within(A, lim):
    """(sum of A's squares, every entry finite with |a| <= lim)."""
    s = 0.0
    ok = True
    for v in A.ravel():
        s += v * v
        if not abs(v) <= lim:
            ok = False
    return s, ok


@kernel
def weight_norms(c):
    """(critic norm, actor norm, every weight finite with |w| <= divergence_weights); the actor's
    frozen hidden layers (actor.hidden_law 'frozen') enter by their sum of squares c.va_sq,
    computed (and checked) when the context was built."""
    lim = c.lim
    sc, ok = squares_within(c.w_c, lim)
    for i in range(c.n_vc):
        s, o = squares_within(c.V_c[i], lim)
        sc += s
        ok = ok and o
    sa, o = squares_within(c.W_a, lim)
    ok = ok and o
    if c.va_sq >= 0.0:
        sa += c.va_sq
    else:
        for i in range(c.n_va):
            s, o = squares_within(c.V_a[i], lim)
            sa += s
            ok = ok and o
    return np.sqrt(sc), np.sqrt(sa), ok


# ----------------------------------------------------------------------------- learn
@kernel
def learn_step(c, x, xd, u, x1, xd1, g, k, task_k, rank, out, ut):
    """learn() on the transition (x, x_d) -u-> (x_next, x_d_next) at step k (task-local task_k):
    the critic, then the actor.  Writes (E_TD, iterations, critic norm, actor norm) into ``out``
    and u~ into ``ut``; returns OK, the status of a bad argument (nothing learned),
    NOT_POSITIVE_DEFINITE, EE_UNSTABLE or DIVERGED.  ``g`` is the plant's g(x) (n, m), or scratch the paper arm's
    is written into (c.g_dt > 0); ``rank`` the replay stack's rank at the last check.

    Parameters
    ----------
    c : StepContext
        The step's context (the controller's configuration and state, :data:`FIELDS`).
    x, xd : numpy.ndarray of shape (n,)
        State and reference at step k.
    u : numpy.ndarray of shape (m,)
        The control applied.
    x1, xd1 : numpy.ndarray of shape (n,)
        State at k + 1 and the reference the task continues with.
    g : numpy.ndarray of shape (n, m)
        g(x), or scratch for the paper arm's.
    k : int
        The global step.
    task_k : int
        The task-local step.
    rank : int
        The replay stack's rank at the last check.
    out : numpy.ndarray of shape (4,)
        Written in place: E_TD, iterations, critic norm, actor norm.
    ut : numpy.ndarray of shape (m,)
        Written in place: u~.

    Returns
    -------
    int
        A status code (OK = 0).
    """
    n, m = c.n, c.m
    s = check_input(x, n, 0)
    if s == OK:
        s = check_input(xd, n, 1)
    if s == OK:
        s = check_input(u, m, 2)
    if s == OK:
        s = check_input(x1, n, 3)
    if s == OK:
        s = check_input(xd1, n, 4)
    if s != OK:
        return s
    X = augment(x, xd, c.Xa)
    X1 = augment(x1, xd1, c.Xa1)
    L = utility(X[:n], u, c.Q, c.R)
    if c.g_dt > 0.0:
        paper_arm_input_matrix(x, c.g_dt, g)
    pos = pi_position(c, task_k)
    if pos == 0:  # a new evaluation block: the critic's sums restart on the current policy
        c.Sff[:, :] = 0.0
        c.Sfd[:, :] = 0.0
        c.SfL[:] = 0.0
        c.n_eff[0] = 0.0
        c.rscale[0] = 0.0
    if c.critic_only_noise and not noise_active(c, k, task_k):
        E0, iters = critic_td(c, X, X1, L), 0
    elif c.lspe:
        if c.ee_u0 and not pin_ee_block(c, g):
            return EE_UNSTABLE
        E0, iters = lspe_critic(c, X, X1, L, pos >= 0 and pos < c.pi_warmup)
        if iters < 0:
            return NOT_POSITIVE_DEFINITE
    else:
        E0, iters = gradient_critic(c, X, X1, L, rank)
    actor_step(c, X, X1, u, g, task_k, ut)
    cn, an, ok = weight_norms(c)
    out[0] = E0
    out[1] = iters
    out[2] = cn
    out[3] = an
    return OK if ok else DIVERGED
