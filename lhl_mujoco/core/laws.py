"""The update laws of Section III, each written once as a kernel (:mod:`lhl_mujoco.core.kernel`).

Shapes: ``p`` critic features, ``q`` actor features, ``m`` inputs, ``d = 2n`` augmented state,
``l`` replayed samples.  A kernel (``*_into`` and the LSPE preconditioner) writes its result into
an output argument or updates its first argument in place; the controller step
(:mod:`lhl_mujoco.core.step`) calls them, compiled or not.  The functions without the suffix are
the same laws for users and tests: pure, they return new arrays and never write to their inputs.

Where the paper's law is unstable or ill-posed taken literally, the literal form is kept and
the repaired form sits beside it behind a ``form=`` argument; docs/deviations.md gives the
reason and the measurements.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from lhl_mujoco.core.kernel import kernel
from lhl_mujoco.core.linalg import cho_solve, chol_update_scaled, cholesky, gemv, matmul, matmul_tn, matvec, quad, rank1, vecmat
from lhl_mujoco.errors import ConfigError

HIDDEN_FORMS = ("literal", "normalized")
CLIP_MODES = ("elementwise", "norm")
#: the jitter ladder of :func:`stable_cholesky`: 1e-12, 1e-11, ..., 1e-1 times the mean diagonal
JITTER = np.array([10.0 ** -k for k in range(12, 0, -1)])


# --------------------------------------------------------------------------- cost, TD error
@kernel
def utility(e, u, Q, R):
    """L(X_a, u) = e^T Q e + u^T R u of eq (7) for one sample, Q and R full matrices
    (:func:`lhl_mujoco.core.problem.stage_cost` is its batched form)."""
    return quad(Q, e) + quad(R, u)


@kernel
def td_error_into(L_prev, w, phi_prev, phi_now, gamma, dphi):
    """E_TD(k) = L(X_a(k-1), u(k-1)) + w^T [gamma phi(X_a(k)) - phi(X_a(k-1))], eq (14); writes
    dphi = gamma phi(X_a(k)) - phi(X_a(k-1)) and returns E_TD."""
    dphi[:] = gamma * phi_now - phi_prev
    return L_prev + dphi @ w


def td_error(L_prev, w, phi_prev, phi_now, gamma: float):
    """(E_TD, dphi) of eq (14); vectorised over replayed samples (eq (20)) when phi_* have shape
    (l, p) and L_prev (l,)."""
    phi_prev, phi_now = np.asarray(phi_prev, float), np.asarray(phi_now, float)
    w = np.asarray(w, float)
    if phi_prev.ndim == 1:
        dphi = np.empty_like(phi_prev)
        return td_error_into(float(L_prev), w, phi_prev, phi_now, gamma, dphi), dphi
    dphi = np.empty_like(phi_prev)
    E = np.array([td_error_into(float(Lj), w, a, b, gamma, dj) for Lj, a, b, dj in zip(np.asarray(L_prev, float), phi_prev, phi_now, dphi)])
    return E, dphi


# --------------------------------------------------------------------------- critic, (21)/(23)
@kernel
def critic_output_step_into(w, dphi, E, alpha_J, dphi_replay, E_replay, ewc_grad):
    """One step of the critic output-layer law (21) (and of (23) inside an interval, (32)/(33)
    with the consolidation term), in place:

        w <- w - alpha_J dphi E / (dphi^T dphi + 1)
               - alpha_J sum_j dphi_j E_j / (dphi_j^T dphi_j + 1)          (concurrent learning)
               - alpha_J lambda_w F_w (w - w*)                            (ewc_grad, (32))

    ``dphi`` (p,), ``E`` scalar; replay ``dphi_replay`` (l, p) (l = 0: none), ``E_replay`` (l,);
    ``ewc_grad`` = lambda_w F_w (w - w*) (zeros without consolidation)."""
    step = dphi * (E / (dphi @ dphi + 1.0))
    for j in range(dphi_replay.shape[0]):
        dj = dphi_replay[j]
        step += dj * (E_replay[j] / (dj @ dj + 1.0))
    step += ewc_grad
    w -= alpha_J * step
    return w


def critic_output_step(w, dphi, E, alpha_J: float, dphi_replay=None, E_replay=None, ewc_grad=None):
    """:func:`critic_output_step_into` on a copy of ``w``; None for no replay / no consolidation."""
    w = np.array(w, float)
    p = len(w)
    dr = np.zeros((0, p)) if dphi_replay is None else np.asarray(dphi_replay, float).reshape(-1, p)
    er = np.zeros(0) if E_replay is None else np.atleast_1d(np.asarray(E_replay, float))
    g = np.zeros(p) if ewc_grad is None else np.asarray(ewc_grad, float)
    return critic_output_step_into(w, np.asarray(dphi, float), float(E), alpha_J, dr, er, g)


@kernel
def hidden_step_into(V, h, be, normalized, sign):
    """Hidden-layer law of the critic (21)/(23)/(35) (sign = -1) or actor (29)/(37) (sign = +1
    as printed), its direct term, in place.  ``V`` (a, b) maps layer input ``h`` (a,) to
    pre-activation V^T h (b,); ``be`` (b,) = k_v B E, the error term (B (b,) times the TDE, or
    B (b, m) times u~):

        literal:     V <- V + sign h (V^T h + be)^T
        normalized:  the same divided by (1 + |h|^2).

    The literal critic form multiplies the component of V along h by (1 - |h|^2) and diverges
    once |h|^2 > 2; the literal actor form multiplies it by (1 + |h|^2) and always diverges
    (D4, D5).  The critic adds :func:`hidden_replay_into`."""
    target = np.empty(V.shape[1])
    vecmat(h, V, target)
    target += be
    scale = sign / (1.0 + h @ h) if normalized else sign
    rank1(V, 1.0, scale * h, target)
    return V


@kernel
def hidden_replay_into(V, sign, r_replay, B, ewc_grad):
    """The rest of the critic's hidden law (21)/(23), in place: V <- V + sign r_replay B^T - ewc_grad,
    where r_replay B^T = sum_j h_j (k_v B E_j)^T (/ (1 + |h_j|^2) normalized) is the concurrent-learning
    term of the replayed samples (:func:`replay_hidden_sum`) and ewc_grad = lambda_v F_v * (V - V*)
    (elementwise, (32)) of the weights before the step."""
    rank1(V, 1.0, sign * r_replay, B)
    V -= ewc_grad
    return V


@kernel
def replay_hidden_sum(H_replay, E_replay, k_v, normalized, out):
    """r = sum_j c_j h_j, c_j = k_v E_j (/ (1 + |h_j|^2) when normalized): the replayed samples'
    part of the critic's hidden law (21), ``H_replay`` (l, a) their layer inputs."""
    out[:] = 0.0
    for j in range(H_replay.shape[0]):
        hj = H_replay[j]
        c = k_v * E_replay[j]
        if normalized:
            c /= 1.0 + hj @ hj
        out += c * hj
    return out


def hidden_step(V, h, E, B, k_v: float, h_replay=None, E_replay=None, form: str = "normalized", sign: float = -1.0, ewc_grad=None):
    """:func:`hidden_step_into` and :func:`hidden_replay_into` on a copy of ``V``.  ``B`` (b,) times a scalar TDE ``E`` (the
    critic; replayed layer inputs ``h_replay`` (l, a) with TDEs ``E_replay``) or ``B`` (b, m) times
    the input error ``E`` (m,) (the actor)."""
    if form not in HIDDEN_FORMS:
        raise ConfigError(f"unknown hidden-law form {form!r}; expected one of {HIDDEN_FORMS}")
    V = np.array(V, float)
    h = np.asarray(h, float)
    B = np.asarray(B, float)
    be = k_v * (B @ np.atleast_1d(np.asarray(E, float)) if B.ndim == 2 else B * float(E))
    normalized = form == "normalized"
    r = np.zeros(V.shape[0])
    Brep = B if B.ndim == 1 else np.zeros(V.shape[1])
    if h_replay is not None and len(h_replay):
        if B.ndim != 1:
            raise ConfigError("replayed samples enter the critic's hidden law (B a vector)")
        replay_hidden_sum(np.asarray(h_replay, float), np.asarray(E_replay, float), k_v, normalized, r)
    g = np.zeros_like(V) if ewc_grad is None else np.asarray(ewc_grad, float)
    hidden_step_into(V, h, np.asarray(be, float), normalized, float(sign))
    return hidden_replay_into(V, float(sign), r, Brep, g)


# --------------------------------------------------------------------------- the greedy control
@kernel
def greedy_control_into(G, grad_J_next, R_inv, gamma, out):
    """u* = -(gamma / 2) R^-1 G^T dJ(X_a(k+1)) / dX_a(k+1), eq (10), evaluated at a given
    (measured) X_a(k+1).  ``G`` (d, m), ``grad_J_next`` (d,)."""
    t = np.empty(G.shape[1])
    vecmat(grad_J_next, G, t)
    matvec(R_inv, t, out)
    out *= -0.5 * gamma
    return out


def greedy_control(G, grad_J_next, R_inv, gamma: float):
    """:func:`greedy_control_into` into a new array."""
    G = np.asarray(G, float)
    return greedy_control_into(G, np.asarray(grad_J_next, float), np.asarray(R_inv, float), gamma, np.empty(G.shape[1]))


@kernel
def greedy_implicit_into(P, X_next, G, u_applied, R, R_inv, gamma, out):
    """The exact minimiser of L_u(u) + gamma J(X_a(k+1)(u)) for a quadratic critic
    J(X) = z^T P z, z = [X; 1], with the known input matrix G (D15):

        X_a(k+1)(u) = X_a,meas(k+1) + G (u - u_applied)

    Stationarity 2 R u + gamma G^T dJ/dX = 0 with dJ/dX = 2 (P_xx X + p_x) gives

        (R + gamma G^T P_xx G) u = -gamma G^T (P_xx (X_meas - G u_applied) + p_x).

    ``P`` is (d+1, d+1) with the constant last; (d, d) for a critic without constant.
    If R + gamma G^T P_xx G is not positive definite (a critic not yet convex in u) the
    stationary point is a maximum; then fall back to eq (10) at the measured X_a(k+1).
    Writes u* into ``out``; returns whether the minimiser was taken."""
    d, m = G.shape
    Pxx = P[:d, :d]
    px = np.zeros(d)
    if P.shape[0] > d:
        px[:] = P[:d, d]
    T = np.empty((d, m))
    matmul(Pxx, G, T)
    H = np.empty((m, m))
    matmul_tn(G, T, H)
    H *= gamma
    H += R
    v = np.empty(d)
    matvec(G, u_applied, v)
    v[:] = X_next - v
    y = np.empty(d)
    gemv(Pxx, v, px, y)
    rhs = np.empty(m)
    vecmat(y, G, rhs)
    rhs *= -gamma
    Lh = np.zeros((m, m))
    if cholesky(H, 0.0, Lh) == 0:
        cho_solve(Lh, rhs, out)
        return True
    gemv(Pxx, X_next, px, y)
    y *= 2.0
    greedy_control_into(G, y, R_inv, gamma, out)
    return False


def greedy_control_implicit_quadratic(P, X_next, G, u_applied, R, gamma: float):
    """(u*, ok) of :func:`greedy_implicit_into`."""
    G = np.ascontiguousarray(G, dtype=float)
    R = np.asarray(R, float)
    out = np.empty(G.shape[1])
    ok = greedy_implicit_into(np.ascontiguousarray(P, dtype=float), np.asarray(X_next, float), G, np.asarray(u_applied, float),
                              R, np.linalg.inv(R), gamma, out)
    return out, bool(ok)


@kernel
def drift_torque_into(g, e_inc, u_applied, out):
    """The input that the measured transition says holds the arm on the reference (D34):
    out = u(k) - (g^T g)^-1 g^T e_inc, e_inc = e(k+1) - A_kin e(k), ``g`` (n, m) = g(x(k)) known.

    With x(k+1) = f(x) + g u measured, f(x(k)) = x(k+1) - g u(k) is observed, and the input that
    would have moved the error by A_kin alone, g u' = x_d(k+1) - f(x(k)) + A_kin e(k), is ``out`` in
    least squares: the holding torque plus the reference's inverse dynamics at x(k), free of the
    probing noise (u(k) enters with it).  Returns whether g^T g was positive definite (else ``out``
    is u(k))."""
    n, m = g.shape
    H = np.empty((m, m))
    matmul_tn(g, g, H)
    rhs = np.empty(m)
    vecmat(e_inc, g, rhs)
    Lh = np.zeros((m, m))
    out[:] = u_applied
    if cholesky(H, 0.0, Lh) != 0:
        return False
    s = np.empty(m)
    cho_solve(Lh, rhs, s)
    out -= s
    return True


def drift_torque(g, e_inc, u_applied):
    """:func:`drift_torque_into` into a new array."""
    g = np.ascontiguousarray(g, dtype=float)
    out = np.empty(g.shape[1])
    drift_torque_into(g, np.asarray(e_inc, float), np.asarray(u_applied, float), out)
    return out


# --------------------------------------------------------------------------- u0's value on the error (D33)
#: doublings of :func:`discrete_lyapunov_into` before it gives up (2^64 terms of the series)
LYAPUNOV_DOUBLINGS = 64


@kernel
def discrete_lyapunov_into(A, S, P, T, U):
    """P = S + A^T P A for a Schur-stable A (spectral radius < 1), by Smith's doubling:
    P_{j+1} = P_j + A_j^T P_j A_j, A_{j+1} = A_j^2 from P_0 = S, A_0 = A, so P_j sums the first 2^j
    terms of sum_k (A^T)^k S A^k.  ``A`` is overwritten (by A^(2^j)); ``T``, ``U`` are (n, n)
    scratch.  Returns whether the series converged (the last term below 1e-15 of the sum) within
    :data:`LYAPUNOV_DOUBLINGS` doublings; False as soon as the sum or A^(2^j) grows past 1e150 / 1e50
    (not Schur-stable), before anything overflows."""
    n = A.shape[0]
    P[:, :] = S
    for _ in range(LYAPUNOV_DOUBLINGS):
        matmul(P, A, T)
        matmul_tn(A, T, U)
        P += U
        big = 0.0
        top = 0.0
        for i in range(n):
            for j in range(n):
                big = max(big, abs(U[i, j]))
                top = max(top, abs(P[i, j]))
        if not (top <= 1e150):  # growing without bound (or not finite): not Schur-stable
            return False
        if big <= 1e-15 * top:
            return True
        matmul(A, A, T)
        grow = 0.0
        for i in range(n):
            for j in range(n):
                A[i, j] = T[i, j]
                grow = max(grow, abs(T[i, j]))
        if not (grow <= 1e50):
            return False
    return False


@kernel
def u0_error_value_into(g, K0, S, gamma, dt, P, A, T, U):
    """P_ee (n, n) of the value e^T P_ee e of u0 = -K0 e on the sampled double integrator with the
    known input matrix, e(k+1) = (A_kin - g K0) e(k), A_kin = [[I, dt I], [0, I]], under the cost
    e^T S e (S = Q + K0^T R K0) discounted by gamma: P_ee = S + gamma A_cl^T P_ee A_cl (D33).
    ``g`` (n, m), ``K0`` (m, n); ``A``, ``T``, ``U`` (n, n) scratch.  Returns whether
    sqrt(gamma) A_cl is Schur-stable (the series converged)."""
    n = S.shape[0]
    nq = n // 2
    matmul(g, K0, T)
    r = np.sqrt(gamma)
    for i in range(n):
        for j in range(n):
            a = -T[i, j]
            if i == j:
                a += 1.0
            elif i < nq and j == i + nq:
                a += dt
            A[i, j] = r * a
    return discrete_lyapunov_into(A, S, P, T, U)


@kernel
def pin_quadratic_block(P, iu0, iu1, idx, w):
    """w[f] for the monomials f in ``idx`` (z_a z_b, a = iu0[f], b = iu1[f]) so that their part of
    w^T phi is z^T P z on those entries: P[a, a] on the diagonal, 2 P[a, b] off it."""
    for k in range(idx.shape[0]):
        f = idx[k]
        a, b = iu0[f], iu1[f]
        w[f] = P[a, a] if a == b else 2.0 * P[a, b]
    return w


def u0_error_value(g, K0, Q, R, gamma: float, dt: float):
    """P_ee of :func:`u0_error_value_into` for the diagonal or full weights ``Q`` (n) / ``R`` (m);
    ConfigError if sqrt(gamma) (A_kin - g K0) is not Schur-stable."""
    g, K0 = np.ascontiguousarray(g, dtype=float), np.ascontiguousarray(K0, dtype=float)
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    Q = np.diag(Q) if Q.ndim == 1 else Q
    R = np.diag(R) if R.ndim == 1 else R
    n = K0.shape[1]
    S = np.ascontiguousarray(Q + K0.T @ R @ K0)
    P, A, T, U = (np.zeros((n, n)) for _ in range(4))
    if not u0_error_value_into(g, K0, S, float(gamma), float(dt), P, A, T, U):
        raise ConfigError("u0's sampled closed loop A_kin - g K0 is not stable under the discount (sqrt(gamma) A_cl not Schur)")
    return P


# --------------------------------------------------------------------------- actor, (25)/(29)
@kernel
def actor_error_into(u_hat, u_star, clip, norm_mode, out):
    """Control-input error u~ = u_hat - u*, eq (25) (u* from (10)), clipped against transient
    targets (D16) unless ``clip`` is inf:

    elementwise:  each component to +-clip (the literal reading; once both saturate, both joints
                  move at the same rate whatever the direction of u~);
    norm:         u~ <- u~ min(1, clip / |u~|), the direction of u~ kept (D16)."""
    out[:] = u_hat - u_star
    if np.isfinite(clip):
        if norm_mode:
            nrm = np.sqrt(out @ out)
            if nrm > clip:
                out *= clip / nrm
        else:
            out[:] = np.minimum(np.maximum(out, -clip), clip)
    return out


def actor_error(u_hat, u_star, clip: float | None = None, mode: str = "elementwise"):
    """:func:`actor_error_into` into a new array (``clip`` None: no clip)."""
    if mode not in CLIP_MODES:
        raise ConfigError(f"unknown clip mode {mode!r}; expected one of {CLIP_MODES}")
    u_hat = np.asarray(u_hat, float)
    return actor_error_into(u_hat, np.asarray(u_star, float), np.inf if clip is None else float(clip), mode == "norm",
                            np.empty_like(u_hat))


@kernel
def actor_output_step_into(W, phi, u_tilde, alpha_u, consolidation_grad):
    """Actor output-layer law (29)/(37), in place:  W <- W - alpha_u phi u~^T / (phi^T phi + 1),
    plus, as an extension (D18), - alpha_u lambda_a F_a (W - W*) (``consolidation_grad``, of the
    weights before the step; zeros without)."""
    rank1(W, 1.0, phi * (-alpha_u / (phi @ phi + 1.0)), u_tilde)
    W -= alpha_u * consolidation_grad
    return W


def actor_output_step(W, phi, u_tilde, alpha_u: float, consolidation_grad=None):
    """:func:`actor_output_step_into` on a copy of ``W``."""
    W = np.array(W, float)
    g = np.zeros_like(W) if consolidation_grad is None else np.asarray(consolidation_grad, float)
    return actor_output_step_into(W, np.asarray(phi, float), np.asarray(u_tilde, float), alpha_u, g)


@kernel
def actor_step_cap_into(W, W_prev, phi, alpha_u, clip, norm_mode):
    """The clip of D16 on the actor's whole step (``actor.error_clip_on = 'step'``, D37), in place:
    the change W - W_prev (the step (29) with the unclipped u~ plus the consolidation step of D18)
    is scaled so that it is no larger than the step (29) alone with u~ at the clip,

        bound = alpha_u clip |phi| / (phi^T phi + 1),

    on the whole change (Frobenius norm) in ``norm`` mode, on each motor's column in elementwise
    mode.  Without a consolidation step this is the clip of :func:`actor_error_into` exactly (the
    step of (29) is phi u~^T scaled); with one, the penalty and the data are capped together, so a
    capped data pull cannot be out-pulled by an uncapped penalty, and a zero step (the anchored
    law's fixed point) is where the unclipped data and the penalty balance.  Returns W."""
    if not np.isfinite(clip):
        return W
    bound = alpha_u * clip * np.sqrt(phi @ phi) / (phi @ phi + 1.0)
    q, m = W.shape
    # the capped groups of columns: all of them in norm mode, each motor's alone otherwise
    width = m if norm_mode else 1
    for j0 in range(0, m, width):
        s = 0.0
        for i in range(q):
            for j in range(j0, j0 + width):
                dw = W[i, j] - W_prev[i, j]
                s += dw * dw
        nrm = np.sqrt(s)
        if nrm > bound:
            f = bound / nrm
            for i in range(q):
                for j in range(j0, j0 + width):
                    W[i, j] = W_prev[i, j] + f * (W[i, j] - W_prev[i, j])
    return W


def actor_step_capped(W, phi, u_hat, u_star, alpha_u: float, clip: float, mode: str = "norm", consolidation_grad=None,
                      F=None, W_star=None, alpha_lambda: float = 0.0):
    """One actor step with the clip on the whole step (D37), on a copy of ``W``: (29) with the
    unclipped u~ = u_hat - u_star, plus the consolidation of D18 (``consolidation_grad``, explicit;
    or ``F``, ``W_star`` with ``alpha_lambda`` = alpha_u lambda_a, proximal), then
    :func:`actor_step_cap_into`."""
    if mode not in CLIP_MODES:
        raise ConfigError(f"unknown clip mode {mode!r}; expected one of {CLIP_MODES}")
    W0 = np.array(W, float)
    phi = np.asarray(phi, float)
    ut = np.asarray(u_hat, float) - np.asarray(u_star, float)
    W1 = actor_output_step(W0, phi, ut, alpha_u, consolidation_grad)
    if F is not None:
        W1 = actor_consolidation_proximal(W1, F, W_star, alpha_lambda)
    return actor_step_cap_into(W1, W0, phi, float(alpha_u), float(clip), mode == "norm")


@kernel
def window_sums_add(S_pp, S_pt, cnt, phi, target):
    """The sums of ``actor.window_solve`` (D37): S_pp += w phi phi^T, S_pt += w phi t^T with
    w = 1 / (phi^T phi + 1), the weight (29) gives the sample; cnt += 1."""
    w = 1.0 / (phi @ phi + 1.0)
    q = phi.shape[0]
    for i in range(q):
        wi = w * phi[i]
        for j in range(q):
            S_pp[i, j] += wi * phi[j]
        for j in range(target.shape[0]):
            S_pt[i, j] += wi * target[j]
    cnt[0] += 1


@kernel
def anchored_window_solve_into(S_pp, S_pt, n, F, W_star, lam, ridge, M, L, rhs, col, W):
    """The fixed point of the anchored law (29) + D18 over a window's n samples (D37), into W:

        (S_pp / n + lam F + eps I) W = S_pt / n + lam F W* + eps W,   eps = ridge tr(S_pp / n + lam F) / q,

    where a zero mean step of (29) with the unclipped u~ plus lam F (W - W*) lies (the same point for
    the explicit and the proximal form); the ridge keeps W's own value (the iterate) in the directions
    that neither the window nor the anchor sees.  Returns False, W untouched, if the matrix is not
    positive definite even so."""
    q, m = W.shape
    inv = 1.0 / n
    tr = 0.0
    for i in range(q):
        for j in range(q):
            M[i, j] = S_pp[i, j] * inv + lam * F[i, j]
        tr += M[i, i]
    eps = ridge * tr / q
    for i in range(q):
        M[i, i] += eps
    if cholesky(M, 0.0, L) != 0:
        return False
    for c in range(m):
        for i in range(q):
            s = S_pt[i, c] * inv + eps * W[i, c]
            for j in range(q):
                s += lam * F[i, j] * W_star[j, c]
            rhs[i] = s
        cho_solve(L, rhs, col)
        for i in range(q):
            W[i, c] = col[i]
    return True


def anchored_window_solve(Phi, T, F, W_star, lam: float, ridge: float = 0.0, W=None):
    """:func:`window_sums_add` over the rows of ``Phi`` (n, q) and ``T`` (n, m), then
    :func:`anchored_window_solve_into` with ``ridge`` toward ``W`` (default zeros): the anchored fixed
    point (raises LinAlgError if the matrix is not positive definite)."""
    Phi, T = np.asarray(Phi, float), np.asarray(T, float)
    q, m = Phi.shape[1], T.shape[1]
    S_pp, S_pt, cnt = np.zeros((q, q)), np.zeros((q, m)), np.zeros(1, np.int64)
    for phi, t in zip(Phi, T):
        window_sums_add(S_pp, S_pt, cnt, phi, t)
    W = np.zeros((q, m)) if W is None else np.array(W, float)
    F = np.ascontiguousarray(F, dtype=float)
    if not anchored_window_solve_into(S_pp, S_pt, int(cnt[0]), F, np.ascontiguousarray(W_star, dtype=float), float(lam),
                                      float(ridge), np.zeros((q, q)), np.zeros((q, q)), np.zeros(q), np.zeros(q), W):
        raise np.linalg.LinAlgError("S_pp / n + lam F is not positive definite")
    return W


@kernel
def proximal_factor(F, W_star, alpha_lambda, Lp, FWs):
    """For the proximal actor consolidation (D18), fixed within a task: Lp = chol(I + alpha_lambda F)
    and FWs = alpha_lambda F W*.  Returns False if I + alpha_lambda F is not positive definite
    (F not PSD)."""
    q = F.shape[0]
    A = alpha_lambda * F
    for i in range(q):
        A[i, i] += 1.0
    matmul(F, W_star, FWs)
    FWs *= alpha_lambda
    return cholesky(A, 0.0, Lp) == 0


@kernel
def proximal_into(W, Lp, FWs):
    """Implicit (proximal) form of the actor consolidation (D18), in place: the minimiser of
    (1/2)|W' - W|^2 + (alpha_lambda/2)|W' - W*|^2_F, i.e.

        W <- (I + alpha_lambda F)^-1 (W + alpha_lambda F W*),

    applied after the plain step (29), with :func:`proximal_factor`'s Lp, FWs.  Unlike the explicit
    gradient term it cannot overshoot the anchor, whatever alpha_u lambda_a lambda_max(F)."""
    q, m = W.shape
    rhs = np.empty(q)
    col = np.empty(q)
    for c in range(m):
        for i in range(q):
            rhs[i] = W[i, c] + FWs[i, c]
        cho_solve(Lp, rhs, col)
        for i in range(q):
            W[i, c] = col[i]
    return W


def actor_consolidation_proximal(W, F, W_star, alpha_lambda: float):
    """:func:`proximal_into` on a copy of ``W`` (``W`` (q, m), ``F`` (q, q))."""
    W = np.array(W, float)
    F = np.ascontiguousarray(F, dtype=float)
    Lp, FWs = np.zeros_like(F), np.empty_like(W)
    if not proximal_factor(F, np.ascontiguousarray(W_star, dtype=float), alpha_lambda, Lp, FWs):
        raise np.linalg.LinAlgError("I + alpha lambda F is not positive definite")
    return proximal_into(W, Lp, FWs)


def actor_batch_fit(Phi, T, W, ridge: float = 0.0, F=None, W_star=None, lam: float = 0.0):
    """Batch form of (29) for approximate policy iteration (science-notes round 4): the minimiser of

        sum_j |W'^T phi_j - t_j|^2 + ridge |W' - W|^2_diag(Phi^T Phi) + lam n |W' - W*|^2_F,

    i.e. (Phi^T Phi + ridge diag(Phi^T Phi) + lam n F) W' = Phi^T T + ridge diag(.) W + lam n F W*.
    ``Phi`` (n, q) actor features, ``T`` (n, m) targets for u_hat, ``W`` (q, m) the current weights,
    ``F`` (q, q) the actor Fisher and ``W_star`` its anchor (consolidation, D18).  Runs once per
    evaluation block, in Python on both backends (LAPACK)."""
    Phi = np.asarray(Phi, float)
    T = np.asarray(T, float)
    A = Phi.T @ Phi
    D = ridge * np.diag(np.diag(A))
    A = A + D + 1e-12 * np.trace(A) / len(A) * np.eye(len(A))
    b = Phi.T @ T + D @ W
    if F is not None and lam > 0:
        A = A + lam * len(Phi) * F
        b = b + lam * len(Phi) * (F @ W_star)
    return scipy.linalg.solve(A, b, assume_a="pos")


# --------------------------------------------------------------------------- least-squares critic
@kernel
def lspe_direction(w, chol, b, C, ewc_grad, r, step):
    """The preconditioned TD direction of the least-squares critic (D13) into ``step``:

        step = M^-1 [ S_phiL + S_phidphi w - ewc_grad ],

    where the S are forgetting-weighted sums over current and replayed samples, so
    S_phiL + S_phidphi w = sum_j phi_j E_TD,j(w) (eq (20) for every sample) and the fixed point
    (step = 0) is the LSTD solution, whatever the preconditioner M = chol^T chol.  Returns |step|^2."""
    gemv(C, w, b, r)
    r -= ewc_grad
    cho_solve(chol, r, step)
    return step @ step


def lspe_step(w, chol, b, C, eta: float, ewc_grad=None):
    """One preconditioned TD step w + eta step of :func:`lspe_direction`; returns (w+, step).
    ``chol`` is the upper Cholesky factor R of the preconditioner M = R^T R (S_phiphi + delta I)."""
    w = np.asarray(w, float)
    p = len(w)
    r, step = np.empty(p), np.empty(p)
    lspe_direction(w, np.ascontiguousarray(chol, dtype=float), np.asarray(b, float), np.ascontiguousarray(C, dtype=float),
                   np.zeros(p) if ewc_grad is None else np.asarray(ewc_grad, float), r, step)
    return w + eta * step, step


@kernel
def stable_cholesky_into(M, L):
    """L <- the upper Cholesky factor of the symmetric PSD ``M``, adding the smallest jitter
    (1e-12, 1e-11, ... times the mean diagonal) that makes it numerically positive definite:
    with a tiny ridge the sums can be singular to rounding in unexcited directions.  Returns False
    if even the largest jitter fails."""
    if cholesky(M, 0.0, L) == 0:
        return True
    scale = max(np.trace(M) / M.shape[0], 1e-300)
    for k in range(JITTER.shape[0]):
        if cholesky(M, JITTER[k] * scale, L) == 0:
            return True
    return False


def stable_cholesky(M):
    """:func:`stable_cholesky_into` into a new array; LinAlgError if no jitter helps."""
    M = np.ascontiguousarray(M, dtype=float)
    L = np.zeros_like(M)
    if not stable_cholesky_into(M, L):
        raise np.linalg.LinAlgError("critic normal matrix is not positive definite even with jitter")
    return L


#: lspe_ridge 'diagonal': the regulariser's floor per sample, a feature that never moved keeps a pivot
ZERO_FEATURE_DIAGONAL_RIDGE = 1e-12


def lspe_zero_feature_ridge(delta: float, diagonal_ridge: bool) -> float:
    """The regulariser per sample that :func:`lspe_preconditioner` puts on the diagonal of a feature that is
    zero in every sample (a pinned one, D33): delta, or the floor of the 'diagonal' ridge."""
    return ZERO_FEATURE_DIAGONAL_RIDGE if diagonal_ridge else float(delta)


@kernel
def lspe_preconditioner(Sff, n_eff, delta, diagonal_ridge, F, lam_F, refresh, scale, rho, phi, chol, M, x, idx):
    """The factor R (R^T R = M, ``chol``) of the LSPE preconditioner (D13), kept in O(p^2) per sample.

    The exact step preconditions with M_k = S_phiphi + n_eff (delta I + lambda_w F_w), the ridge
    ('identity'; 'diagonal': delta diag(S_phiphi) + 1e-12 n_eff I) and, with critic consolidation, the
    term of (32) (D26).  A sample changes S_phiphi by forgetting and a rank-one term,
    S <- rho S + phi phi^T, but the regulariser by a full-rank term (n_eff <- rho n_eff + 1), so the
    exact factor costs O(p^3) per sample.  Here the factor follows the sums alone,

        R^T R <- rho R^T R + phi phi^T        (scale R by sqrt(rho), rank-one update: O(p^2)),

    so the regulariser inside it decays by rho per sample, and on ``refresh`` it is the exact factor
    of S_phiphi + ``scale`` x the regulariser at n_eff (:func:`stable_cholesky_into`).  The caller
    refreshes whenever the regulariser inside has fallen below 1/scale of the exact one, with
    scale = sqrt(tau) (critic.lspe_tolerance), so it stays within a factor sqrt(tau) of the exact
    either way.  The fixed point of the iteration does not depend on the preconditioner
    (:func:`lspe_direction`).  The sums and the factor may run over a subset of the critic's features
    (:class:`~lhl_mujoco.core.replay.ReplaySums`' free features; critic.ee_block 'u0', D33): ``idx`` maps
    their rows to those of the full-size F.  Returns False if the exact factor does not exist even with
    jitter."""
    if refresh:
        p = Sff.shape[0]
        M[:, :] = Sff
        if diagonal_ridge:
            for i in range(p):
                M[i, i] += scale * (delta * Sff[i, i] + ZERO_FEATURE_DIAGONAL_RIDGE * n_eff)
        else:
            for i in range(p):
                M[i, i] += scale * delta * n_eff
        if lam_F > 0.0:
            c = scale * lam_F * n_eff
            for i in range(p):
                Fi = F[idx[i]]
                for j in range(p):
                    M[i, j] += c * Fi[idx[j]]
        return stable_cholesky_into(M, chol)
    x[:] = phi
    chol_update_scaled(chol, np.sqrt(rho), x)
    return True


# --------------------------------------------------------------------------- consolidation
@kernel
def ewc_grad_full_into(F, w, w_star, lam, out):
    """lambda F (w - w*): the gradient of (lambda/2) |w - w*|^2_F, eqs (31)-(32), F (p, p)."""
    matvec(F, w - w_star, out)
    out *= lam
    return out


@kernel
def ewc_grad_diagonal_into(F, V, V_star, lam, out):
    """lambda F .* (V - V*): the diagonal (elementwise) Fisher form of (31) for hidden weights."""
    out[...] = lam * F * (V - V_star)
    return out


def ewc_grad_vector(F, w, w_star, lam: float):
    """:func:`ewc_grad_full_into` into a new array."""
    w = np.asarray(w, float)
    return ewc_grad_full_into(np.asarray(F, float), w, np.asarray(w_star, float), lam, np.empty_like(w))


def ewc_grad_diagonal(F, V, V_star, lam: float):
    """:func:`ewc_grad_diagonal_into` into a new array."""
    V = np.asarray(V, float)
    return ewc_grad_diagonal_into(np.asarray(F, float), V, np.asarray(V_star, float), lam, np.empty_like(V))
