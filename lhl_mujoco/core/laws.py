"""The update laws of Section III, each a small pure function (no state, no mutation).

Shapes: ``p`` critic features, ``q`` actor features, ``m`` inputs, ``d = 2n`` augmented state,
``l`` replayed samples.  Every function returns new arrays and never writes to its inputs.

Where the paper's law is unstable or ill-posed taken literally, the literal form is kept and
the repaired form sits beside it behind a ``form=`` argument; docs/deviations.md gives the
reason and the measurements.
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core.problem import stage_cost

HIDDEN_FORMS = ("literal", "normalized")


# --------------------------------------------------------------------------- cost, TD error
utility = stage_cost  # L(X_a, u) of eq (7), defined once in core/problem.py


def td_error(L_prev, w, phi_prev, phi_now, gamma: float):
    """E_TD(k) = L(X_a(k-1), u(k-1)) + w^T [gamma phi(X_a(k)) - phi(X_a(k-1))], eq (14).

    Vectorised over replayed samples (eq (20)) when phi_* have shape (l, p) and L_prev (l,)."""
    dphi = gamma * np.asarray(phi_now) - np.asarray(phi_prev)
    return np.asarray(L_prev) + dphi @ w, dphi


# --------------------------------------------------------------------------- critic, (21)/(23)
def critic_output_step(w, dphi, E, alpha_J: float, dphi_replay=None, E_replay=None, ewc_grad=None):
    """One step of the critic output-layer law (21) (and of (23) inside an interval, (32)/(33)
    with the consolidation term):

        w+ = w - alpha_J dphi E / (dphi^T dphi + 1)
               - alpha_J sum_j dphi_j E_j / (dphi_j^T dphi_j + 1)          (concurrent learning)
               - alpha_J lambda_w F_w (w - w*)                            (ewc_grad, (32))

    ``dphi`` (p,), ``E`` scalar; replay ``dphi_replay`` (l, p), ``E_replay`` (l,);
    ``ewc_grad`` = lambda_w F_w (w - w*) or None."""
    step = dphi * (E / (dphi @ dphi + 1.0))
    if dphi_replay is not None and len(dphi_replay):
        norm = np.einsum("ij,ij->i", dphi_replay, dphi_replay) + 1.0
        step = step + (E_replay / norm) @ dphi_replay
    if ewc_grad is not None:
        step = step + ewc_grad
    return w - alpha_J * step


def hidden_step(V, h, E, B, k_v: float, h_replay=None, E_replay=None, form: str = "normalized", sign: float = -1.0, ewc_grad=None):
    """Hidden-layer law of the critic (21)/(23)/(35) (sign = -1) or actor (29)/(37) (sign = +1
    as printed).  ``V`` (a, b) maps layer input ``h`` (a,) to pre-activation V^T h (b,);
    ``B`` (b,) or (b, r) multiplies the error ``E`` (scalar TDE or (r,) input error).

    literal:     V+ = V + sign * h (V^T h + B k_v E)^T + sign * sum_j h_j (B k_v E_j)^T
    normalized:  the same with each term divided by (1 + |h|^2) (resp. 1 + |h_j|^2).

    The literal critic form multiplies the component of V along h by (1 - |h|^2) and diverges
    once |h|^2 > 2; the literal actor form multiplies it by (1 + |h|^2) and always diverges
    (D4, D5).  ``ewc_grad`` = lambda_v F_v * (V - V*) (elementwise), eq (32)."""
    if form not in HIDDEN_FORMS:
        raise ValueError(f"unknown hidden-law form {form!r}; expected one of {HIDDEN_FORMS}")
    B = np.asarray(B, float)
    BE = k_v * (B @ np.atleast_1d(E) if B.ndim == 2 else B * E)
    target = V.T @ h + BE
    scale = 1.0 / (1.0 + h @ h) if form == "normalized" else 1.0
    delta = sign * scale * np.outer(h, target)
    if h_replay is not None and len(h_replay):
        BEj = k_v * (np.atleast_2d(E_replay).reshape(len(h_replay), -1) @ B.T if B.ndim == 2 else np.outer(E_replay, B))
        if form == "normalized":
            BEj = BEj / (1.0 + np.einsum("ij,ij->i", h_replay, h_replay))[:, None]
        delta = delta + sign * (h_replay.T @ BEj)
    if ewc_grad is not None:
        delta = delta - ewc_grad
    return V + delta


# --------------------------------------------------------------------------- the greedy control
def greedy_control(G, grad_J_next, R_inv, gamma: float):
    """u* = -(gamma / 2) R^-1 G^T dJ(X_a(k+1)) / dX_a(k+1), eq (10), evaluated at a given
    (measured) X_a(k+1).  ``G`` (d, m), ``grad_J_next`` (d,)."""
    return -0.5 * gamma * (R_inv @ (G.T @ grad_J_next))


def greedy_control_implicit_quadratic(P, X_next, G, u_applied, R, gamma: float):
    """The exact minimiser of L_u(u) + gamma J(X_a(k+1)(u)) for a quadratic critic
    J(X) = z^T P z, z = [X; 1], with the known input matrix G:

        X_a(k+1)(u) = X_a,meas(k+1) + G (u - u_applied)

    Stationarity 2 R u + gamma G^T dJ/dX = 0 with dJ/dX = 2 (P_xx X + p_x) gives

        (R + gamma G^T P_xx G) u = -gamma G^T (P_xx (X_meas - G u_applied) + p_x).

    ``P`` is (d+1, d+1) with the constant last; (d, d) for a critic without constant.
    If R + gamma G^T P_xx G is not positive definite (a critic not yet convex in u) the
    stationary point is a maximum; then fall back to eq (10) at the measured X_a(k+1)."""
    d = len(X_next)
    Pxx = P[:d, :d]
    px = P[:d, d] if P.shape[0] > d else np.zeros(d)
    H = R + gamma * G.T @ Pxx @ G
    rhs = -gamma * G.T @ (Pxx @ (X_next - G @ u_applied) + px)
    try:
        c = np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return greedy_control(G, 2.0 * (Pxx @ X_next + px), np.linalg.inv(R), gamma), False
    return np.linalg.solve(c.T, np.linalg.solve(c, rhs)), True


# --------------------------------------------------------------------------- actor, (25)/(29)
CLIP_MODES = ("elementwise", "norm")


def actor_error(u_hat, u_star, clip: float | None = None, mode: str = "elementwise"):
    """Control-input error u~ = u_hat - u*, eq (25) (u* from (10)), optionally clipped against
    transient targets (D16):

    elementwise:  each component to +-clip (the literal reading; once both saturate, both joints
                  move at the same rate whatever the direction of u~);
    norm:         u~ <- u~ min(1, clip / |u~|), the direction of u~ kept (D16).

    Pure: returns a new array."""
    if mode not in CLIP_MODES:
        raise ValueError(f"unknown clip mode {mode!r}; expected one of {CLIP_MODES}")
    ut = np.asarray(u_hat, float) - np.asarray(u_star, float)
    if clip is not None and np.isfinite(clip):
        if mode == "elementwise":
            ut = np.clip(ut, -clip, clip)
        else:
            nrm = float(np.sqrt(ut @ ut))
            if nrm > clip:
                ut = ut * (clip / nrm)
    return ut


def actor_output_step(W, phi, u_tilde, alpha_u: float, consolidation_grad=None):
    """Actor output-layer law (29)/(37):  W+ = W - alpha_u phi u~^T / (phi^T phi + 1),
    plus, as an extension (D18), - alpha_u lambda_a F_a (W - W*) (``consolidation_grad``)."""
    step = np.outer(phi, u_tilde) / (phi @ phi + 1.0)
    if consolidation_grad is not None:
        step = step + consolidation_grad
    return W - alpha_u * step


def actor_consolidation_proximal(W, F, W_star, alpha_lambda: float):
    """Implicit (proximal) form of the actor consolidation (D18): the minimiser of
    (1/2)|W' - W|^2 + (alpha_lambda/2)|W' - W*|^2_F, i.e.

        W+ = (I + alpha_lambda F)^-1 (W + alpha_lambda F W*),

    applied after the plain step (29).  Unlike the explicit gradient term it cannot overshoot the
    anchor, whatever alpha_u lambda_a lambda_max(F).  ``W`` (q, m), ``F`` (q, q)."""
    A = np.eye(len(F)) + alpha_lambda * F
    return np.linalg.solve(A, W + alpha_lambda * (F @ W_star))


def actor_batch_fit(Phi, T, W, ridge: float = 0.0, F=None, W_star=None, lam: float = 0.0):
    """Batch form of (29) for approximate policy iteration (science-notes round 4): the minimiser of

        sum_j |W'^T phi_j - t_j|^2 + ridge |W' - W|^2_diag(Phi^T Phi) + lam n |W' - W*|^2_F,

    i.e. (Phi^T Phi + ridge diag(Phi^T Phi) + lam n F) W' = Phi^T T + ridge diag(.) W + lam n F W*.
    ``Phi`` (n, q) actor features, ``T`` (n, m) targets for u_hat, ``W`` (q, m) the current weights,
    ``F`` (q, q) the actor Fisher and ``W_star`` its anchor (consolidation, D18)."""
    Phi = np.asarray(Phi, float)
    T = np.asarray(T, float)
    A = Phi.T @ Phi
    D = ridge * np.diag(np.diag(A))
    A = A + D + 1e-12 * np.trace(A) / len(A) * np.eye(len(A))
    b = Phi.T @ T + D @ W
    if F is not None and lam > 0:
        A = A + lam * len(Phi) * F
        b = b + lam * len(Phi) * (F @ W_star)
    return np.linalg.solve(A, b)


# --------------------------------------------------------------------------- least-squares critic
def lspe_step(w, chol, b, C, eta: float, ewc_grad=None):
    """One preconditioned TD step of the least-squares critic (D13):

        w+ = w + eta (S_phiphi + delta I)^-1 [ S_phiL + S_phidphi w - ewc_grad ]

    where the S are forgetting-weighted sums over current and replayed samples, so
    S_phiL + S_phidphi w = sum_j phi_j E_TD,j(w) (eq (20) for every sample) and the fixed point
    is the LSTD solution.  ``chol`` is the lower Cholesky factor of S_phiphi + delta I."""
    r = b + C @ w
    if ewc_grad is not None:
        r = r - ewc_grad
    step = np.linalg.solve(chol.T, np.linalg.solve(chol, r))
    return w + eta * step, step


def stable_cholesky(M):
    """Lower Cholesky factor of the symmetric PSD ``M``, adding the smallest jitter
    (1e-12, 1e-11, ... times the mean diagonal) that makes it numerically positive definite:
    with a tiny ridge the sums can be singular to rounding in unexcited directions."""
    try:
        return np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        pass
    scale = max(float(np.trace(M)) / len(M), 1e-300)
    eye = np.eye(len(M))
    for k in range(12, 0, -1):
        try:
            return np.linalg.cholesky(M + (10.0 ** -k) * scale * eye)
        except np.linalg.LinAlgError:
            continue
    raise np.linalg.LinAlgError("critic normal matrix is not positive definite even with jitter")


# --------------------------------------------------------------------------- consolidation
def ewc_grad_vector(F, w, w_star, lam: float):
    """lambda F (w - w*): the gradient of (lambda/2) |w - w*|^2_F, eqs (31)-(32), F (p, p)."""
    return lam * (F @ (w - w_star))


def ewc_grad_diagonal(F, V, V_star, lam: float):
    """lambda F .* (V - V*): the diagonal (elementwise) Fisher form of (31) for hidden weights."""
    return lam * F * (V - V_star)
