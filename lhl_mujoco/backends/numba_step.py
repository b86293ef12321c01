"""Numba kernels for the controller's hot path: the ``numba`` backend (``lhl_mujoco.backends``).

The numpy code in controller.py / laws.py / networks.py / replay.py is the readable reference;
this module fuses one controller step into a few compiled loops, because at these sizes
(45 quadratic features, 11-unit critic layers, 30 replayed samples) a step is ~1e4-1e5 flop and
the numpy version spends almost all its time in call overhead (see ``lhl-mujoco bench``).

Kernels (compiled once, cached on disk with ``cache=True``):

* :func:`act_entry`             X_a, the actor forward pass (24)/(36), u0, the policy mix and
                                the probing noise;
* :func:`learn_lspe_entry`      the quadratic LSPE critic (D13): features, TD error (14), the
                                forgetting sums, Cholesky of the preconditioner, 1 + L inner
                                steps with early stop, (EWC term), the actor step;
* :func:`learn_gradient_kernel` the MLP critic with the normalised residual-gradient law (21),
                                replay TD errors (20), hidden-layer laws, 1 + L iterations (23),
                                the replay admission test (22), then the actor step.

The rank / sigma_min check of the replay stack is not compiled: every ``critic.rank_every``
steps (every step under ``critic.replay_gate = 'full-rank'``, where the rank gates the replay)
both backends call the numpy reference :meth:`LHLController.rank_check` (LAPACK).

How a step is kept cheap (each measured with ``lhl-mujoco bench``, docs/results/bench.txt):

* the controller's arrays reach the kernels through two structrefs bound once
  (:class:`ActorState`, :class:`CriticState`; rebound after a task switch or checkpoint load),
  and the compiled overload is called directly (:func:`_direct`): numba's dispatcher costs
  ~75 ns per array argument, more than the arithmetic;
* the Cholesky factor and the triangular solves are this module's own, four rows per pass
  (LAPACK's small-size path at p = 45 is mostly call overhead); loops that start off zero use
  unsigned indices, without which LLVM does not vectorise them;
* learn() reuses the actor layers act() computed at the same X_a, the frozen hidden layers'
  norm is summed once, and the probing noise is drawn in blocks (the same stream).

Arithmetic follows the numpy path operation by operation except for summation order and fused
multiply-adds in the dot products and a different (equally backward-stable) Cholesky, so results
agree to ~cond(M) * eps relative per step (tests/backends/test_fast.py checks 1e-10 per step on
well-conditioned data, and closed loops at the accuracy the conditioning allows).

What the kernels support is declared in one place, :func:`unsupported`; for anything else
:func:`lhl_mujoco.backends.attach` keeps the numpy path (with a one-time warning naming the options).

The kernels read and write the controller's :class:`~lhl_mujoco.core.controller.ControllerState`
(``ctrl.state``) through its public attributes; nothing here touches the controller's private ones.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit, types
from numba import typeof as numba_typeof
from numba.experimental import structref

ACT_CODES = {"sigmoid": 0, "tanh": 1, "linear": 2, "square": 3}
_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
# Loops over a range that does not start at 0 vectorise only with unsigned indices (a signed
# index may be negative, and numba's wraparound of negative indices blocks LLVM's vectoriser).
_U = np.uint64
_JIT_LA = dict(_JIT, fastmath={"contract", "reassoc"})  # linear algebra: dot products in any order, fused multiply-adds


# options the kernels implement; any other option set away from its default falls back to numpy
_KNOWN = {
    "ControllerConfig": {"name", "gamma", "Q", "R", "kp", "kd", "policy", "u0_steps", "noise_std", "noise_steps",
                         "noise_per_task", "critic", "actor", "divergence_state", "divergence_weights"},
    "CriticConfig": {"kind", "hidden", "activation", "input_bias", "init_range", "output_init_range", "law", "alpha_J",
                     "hidden_law", "B", "k_v", "inner_iterations", "inner_td", "replay", "replay_capacity",
                     "replay_tolerance", "replay_gate", "replay_rho", "lspe_eta", "lspe_delta", "ewc", "lambda_w",
                     "lambda_v", "ewc_decay", "rank_every", "learn_only_with_noise"},
    "ActorConfig": {"kind", "hidden", "activation", "input_bias", "init_range", "output_init_range", "alpha_u",
                    "hidden_law", "B", "k_v", "greedy", "error_clip", "error_clip_mode", "learn_window", "consolidation", "lambda_a",
                    "consolidation_decay", "consolidation_form"},
}


def unsupported(config) -> list[str]:
    """The options of ``config`` the numba kernels do not cover (empty: they cover it all).  The one
    place the backend's limits are declared: :func:`lhl_mujoco.backends.attach` falls back on it."""
    out = []
    for obj, prefix in ((config, ""), (config.critic, "critic."), (config.actor, "actor.")):
        known = _KNOWN[type(obj).__name__]
        default = type(obj)()
        for f in dataclasses.fields(obj):
            if f.name not in known and getattr(obj, f.name) != getattr(default, f.name):
                out.append(f"{prefix}{f.name}={getattr(obj, f.name)!r}")
    cc = config.critic
    if cc.kind == "mlp":
        if cc.law != "gradient":
            out.append(f"critic.law={cc.law!r} with critic.kind='mlp'")
        if cc.ewc:
            out.append("critic.ewc=True with critic.kind='mlp' (hidden-layer Fisher by backpropagation)")
    elif cc.law != "lspe":
        out.append(f"critic.law={cc.law!r} with critic.kind='quadratic'")
    return out


_JITTER = np.array([10.0 ** -k for k in range(12, 0, -1)])  # laws.stable_cholesky's jitter ladder


@njit(**_JIT)
def _pairwise_sum_diag(M):
    """np.trace(M) in numpy's summation order (pairwise_sum: 8 accumulators below 128 terms)."""
    n = M.shape[0]
    if n < 8:
        s = 0.0
        for i in range(n):
            s += M[i, i]
        return s
    r = np.empty(8)
    for j in range(8):
        r[j] = M[j, j]
    i = 8
    while i + 8 <= n:
        for j in range(8):
            r[j] += M[i + j, i + j]
        i += 8
    s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        s += M[i, i]
        i += 1
    return s


@njit(**_JIT_LA)
def _chol_lower(M, c, W):
    """Lower Cholesky factor of M + c I into the lower triangle of W (W[i, j] = L[i, j], j <= i;
    the strict upper triangle is not touched); reads only the lower triangle of M.  Left-looking
    (Cholesky-Crout by columns), two columns and four rows per pass, so each load of L[i, k]
    serves two dot products and each load of L[j, k] four: at p = 45 this is ~2.2x faster than
    LAPACK's dpotrf, whose small-size path is call overhead.  Returns 0, or the 1-based index of
    the first pivot that is not positive (or NaN), as dpotrf's info."""
    n = M.shape[0]
    j = 0
    while j + 2 <= n:
        # the 2x2 diagonal block of columns j, j + 1
        s = M[j, j] + c
        for k in range(_U(0), _U(j)):
            s -= W[j, k] * W[j, k]
        if not s > 0.0:
            return j + 1
        d0 = math.sqrt(s)
        W[j, j] = d0
        t = M[j + 1, j]
        for k in range(_U(0), _U(j)):
            t -= W[j + 1, k] * W[j, k]
        l10 = t / d0
        W[j + 1, j] = l10
        s = M[j + 1, j + 1] + c
        for k in range(_U(0), _U(j + 1)):
            s -= W[j + 1, k] * W[j + 1, k]
        if not s > 0.0:
            return j + 2
        d1 = math.sqrt(s)
        W[j + 1, j + 1] = d1
        # rows below it, four at a time: both columns' dot products over k < j, then the
        # k = j term of column j + 1 from the new L[i, j]
        i = j + 2
        while i + 4 <= n:
            a0 = M[i, j]
            a1 = M[i + 1, j]
            a2 = M[i + 2, j]
            a3 = M[i + 3, j]
            b0 = M[i, j + 1]
            b1 = M[i + 1, j + 1]
            b2 = M[i + 2, j + 1]
            b3 = M[i + 3, j + 1]
            for k in range(_U(0), _U(j)):
                x = W[j, k]
                y = W[j + 1, k]
                w0 = W[i, k]
                w1 = W[i + 1, k]
                w2 = W[i + 2, k]
                w3 = W[i + 3, k]
                a0 -= w0 * x
                a1 -= w1 * x
                a2 -= w2 * x
                a3 -= w3 * x
                b0 -= w0 * y
                b1 -= w1 * y
                b2 -= w2 * y
                b3 -= w3 * y
            a0 /= d0
            a1 /= d0
            a2 /= d0
            a3 /= d0
            W[i, j] = a0
            W[i + 1, j] = a1
            W[i + 2, j] = a2
            W[i + 3, j] = a3
            W[i, j + 1] = (b0 - a0 * l10) / d1
            W[i + 1, j + 1] = (b1 - a1 * l10) / d1
            W[i + 2, j + 1] = (b2 - a2 * l10) / d1
            W[i + 3, j + 1] = (b3 - a3 * l10) / d1
            i += 4
        while i < n:
            a0 = M[i, j]
            b0 = M[i, j + 1]
            for k in range(_U(0), _U(j)):
                a0 -= W[i, k] * W[j, k]
                b0 -= W[i, k] * W[j + 1, k]
            a0 /= d0
            W[i, j] = a0
            W[i, j + 1] = (b0 - a0 * l10) / d1
            i += 1
        j += 2
    if j < n:
        s = M[j, j] + c
        for k in range(_U(0), _U(j)):
            s -= W[j, k] * W[j, k]
        if not s > 0.0:
            return j + 1
        W[j, j] = math.sqrt(s)
    return 0


@njit(**_JIT)
def _stable_chol(M, W):
    """laws.stable_cholesky into the lower triangle of W: the factor of M, else of
    M + 10^-k mean(diag M) I for k = 12, 11, ..., 1; False if none is positive definite."""
    if _chol_lower(M, 0.0, W) == 0:
        return True
    n = M.shape[0]
    scale = _pairwise_sum_diag(M) / n
    if not scale > 1e-300:
        scale = 1e-300
    for t in range(_JITTER.shape[0]):
        if _chol_lower(M, _JITTER[t] * scale, W) == 0:
            return True
    return False


@njit(**_JIT_LA)
def _chol_solve_lower(W, dinv, r, out):
    """out = (L L^T)^-1 r with L in the lower triangle of W and dinv[i] = 1 / L[i, i].  Both
    substitutions go four rows at a time: the forward one as four dot products over contiguous
    rows sharing each load of ``out``, then the 4x4 triangle; the backward one as axpys along
    four rows of L.  This halves the dependency chain of the plain row-by-row loops (~2x faster
    at p = 45)."""
    n = r.shape[0]
    i = 0
    while i + 4 <= n:
        s0 = r[i]
        s1 = r[i + 1]
        s2 = r[i + 2]
        s3 = r[i + 3]
        for k in range(_U(0), _U(i)):
            o = out[k]
            s0 -= W[i, k] * o
            s1 -= W[i + 1, k] * o
            s2 -= W[i + 2, k] * o
            s3 -= W[i + 3, k] * o
        y0 = s0 * dinv[i]
        y1 = (s1 - W[i + 1, i] * y0) * dinv[i + 1]
        y2 = (s2 - W[i + 2, i] * y0 - W[i + 2, i + 1] * y1) * dinv[i + 2]
        y3 = (s3 - W[i + 3, i] * y0 - W[i + 3, i + 1] * y1 - W[i + 3, i + 2] * y2) * dinv[i + 3]
        out[i] = y0
        out[i + 1] = y1
        out[i + 2] = y2
        out[i + 3] = y3
        i += 4
    while i < n:
        s = r[i]
        for k in range(_U(0), _U(i)):
            s -= W[i, k] * out[k]
        out[i] = s * dinv[i]
        i += 1
    k = n - 1
    while k >= 3:
        x3 = out[k] * dinv[k]
        x2 = (out[k - 1] - W[k, k - 1] * x3) * dinv[k - 1]
        x1 = (out[k - 2] - W[k, k - 2] * x3 - W[k - 1, k - 2] * x2) * dinv[k - 2]
        x0 = (out[k - 3] - W[k, k - 3] * x3 - W[k - 1, k - 3] * x2 - W[k - 2, k - 3] * x1) * dinv[k - 3]
        out[k] = x3
        out[k - 1] = x2
        out[k - 2] = x1
        out[k - 3] = x0
        for t in range(_U(0), _U(k - 3)):
            out[t] -= W[k, t] * x3 + W[k - 1, t] * x2 + W[k - 2, t] * x1 + W[k - 3, t] * x0
        k -= 4
    while k >= 0:
        xk = out[k] * dinv[k]
        out[k] = xk
        for t in range(_U(0), _U(k)):
            out[t] -= W[k, t] * xk
        k -= 1


@njit(**_JIT)
def _inv_diag(W, out):
    """out = 1 / diag(W), the reciprocals :func:`_chol_solve_lower` takes; returns out."""
    n = W.shape[0]
    for i in range(n):
        out[i] = 1.0 / W[i, i]
    return out


@njit(**_JIT_LA)
def _gemv_rows(A, w, b, r):
    """r = b + A w for a C-ordered A: four row dot products per pass sharing each load of w."""
    n, m = A.shape
    i = 0
    while i + 4 <= n:
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        for j in range(_U(0), _U(m)):
            wj = w[j]
            s0 += A[i, j] * wj
            s1 += A[i + 1, j] * wj
            s2 += A[i + 2, j] * wj
            s3 += A[i + 3, j] * wj
        r[i] = b[i] + s0
        r[i + 1] = b[i + 1] + s1
        r[i + 2] = b[i + 2] + s2
        r[i + 3] = b[i + 3] + s3
        i += 4
    while i < n:
        s = 0.0
        for j in range(_U(0), _U(m)):
            s += A[i, j] * w[j]
        r[i] = b[i] + s
        i += 1


@njit(**_JIT)
def _paper_arm_g(x, dt, g):
    """dynamics.input_matrix(x, dt, 'euler') for the paper arm: [dt^2 M^-1; dt M^-1], M of (39)."""
    c2 = math.cos(x[1])
    det = (3.0 + 2.0 * c2) - (1.0 + c2) * (1.0 + c2)
    m00 = 1.0 / det
    m01 = -(1.0 + c2) / det
    m11 = (3.0 + 2.0 * c2) / det
    dt2 = dt * dt
    g[0, 0] = dt2 * m00
    g[0, 1] = dt2 * m01
    g[1, 0] = dt2 * m01
    g[1, 1] = dt2 * m11
    g[2, 0] = dt * m00
    g[2, 1] = dt * m01
    g[3, 0] = dt * m01
    g[3, 1] = dt * m11


# ----------------------------------------------------------------------------- small helpers
@njit(**_JIT)
def _act(code, a):
    if code == 0:
        if a > 500.0:
            a = 500.0
        elif a < -500.0:
            a = -500.0
        return 1.0 / (1.0 + math.exp(-a))
    if code == 1:
        return math.tanh(a)
    if code == 2:
        return a
    return a * a


@njit(**_JIT)
def _act_deriv(code, a, y):
    if code == 0:
        return y * (1.0 - y)
    if code == 1:
        return 1.0 - y * y
    if code == 2:
        return 1.0
    return 2.0 * a


@njit(**_JIT)
def _mlp_forward(X, Vs, nl, acts, bias, H, A):
    """Layer inputs H[i, :width_i] (H[0] = X (+1)), pre-activations A[i]; returns feature size."""
    d = X.shape[0]
    for j in range(d):
        H[0, j] = X[j]
    w = d
    if bias:
        H[0, d] = 1.0
        w = d + 1
    for i in range(nl):
        V = Vs[i]
        b = V.shape[1]
        # A[i] = H[i] V as axpys over V's contiguous rows: the same summation order (r = 0, 1, ...)
        # as a dot product per column, but vectorised
        for c in range(b):
            A[i, c] = 0.0
        for r in range(w):
            h = H[i, r]
            for c in range(b):
                A[i, c] += h * V[r, c]
        for c in range(b):
            H[i + 1, c] = _act(acts[i], A[i, c])
        w = b
    return w


@njit(**_JIT)
def _dot_rv(A, i, v, n):
    """sum_k A[i, k] v[k], k < n, with four interleaved partial sums (a fixed summation order;
    the row is indexed, not sliced: a row view costs a reference count per call)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    k = 0
    while k + 4 <= n:
        s0 += A[i, k] * v[k]
        s1 += A[i, k + 1] * v[k + 1]
        s2 += A[i, k + 2] * v[k + 2]
        s3 += A[i, k + 3] * v[k + 3]
        k += 4
    while k < n:
        s0 += A[i, k] * v[k]
        k += 1
    return (s0 + s1) + (s2 + s3)


@njit(**_JIT)
def _greedy_measured(G, grad, R_inv, gamma, out):
    """u* = -(gamma/2) R^-1 G^T dJ, eq (10)."""
    d, m = G.shape
    t = np.empty(m)
    for c in range(m):
        s = 0.0
        for r in range(d):
            s += G[r, c] * grad[r]
        t[c] = s
    for c in range(m):
        s = 0.0
        for k in range(m):
            s += R_inv[c, k] * t[k]
        out[c] = -0.5 * gamma * s


@njit(**_JIT)
def _actor_forward(X, Va, nla, acts_a, bias_a, Ha, Aa):
    """phi_a(X): MLP layers (nla > 0) or the affine [X; 1] (nla == 0, D20); returns its size."""
    if nla == 0:
        d = X.shape[0]
        for j in range(d):
            Ha[0, j] = X[j]
        Ha[0, d] = 1.0
        return d + 1
    return _mlp_forward(X, Va, nla, acts_a, bias_a, Ha, Aa)


@njit(**_JIT)
def _policy(X, n, K0, W_a, phi, q, residual, use_u0, uh, u):
    m = W_a.shape[1]
    for c in range(m):
        s = 0.0
        for r in range(q):
            s += phi[r] * W_a[r, c]
        uh[c] = s
    for c in range(m):
        s = 0.0
        for j in range(n):
            s += K0[c, j] * X[j]
        u0 = -s
        if residual:
            u[c] = u0 + uh[c]
        elif use_u0:
            u[c] = u0
        else:
            u[c] = uh[c]


# ----------------------------------------------------------------------------- act
@njit(**_JIT)
def _proximal_factor(F_a, W_star, al, Lf, FWs):
    """For the proximal actor consolidation (D18): Lf = chol(I + al F_a) and FWs = al F_a W*, both
    fixed within a task."""
    q = F_a.shape[0]
    Am = np.empty((q, q))
    for i in range(q):
        for j in range(q):
            Am[i, j] = al * F_a[i, j]
        Am[i, i] += 1.0
    if _chol_lower(Am, 0.0, Lf) != 0:  # I + al F is SPD for F PSD; guard anyway
        Lf[:, :] = np.linalg.cholesky(Am)
    for c in range(W_star.shape[1]):
        for i in range(q):
            s = 0.0
            for j in range(q):
                s += F_a[i, j] * W_star[j, c]
            FWs[i, c] = al * s


@njit(**_JIT)
def _actor_scratch_len(d, m, n, q, dz):
    """Length of :func:`_actor_step`'s float scratch."""
    return d * m + m + dz * dz + 2 * d + n + m * n + 2 * m * m + 3 * m + q * m


def critic_scratch_len(d, p, dz):
    """Length of the LSPE learn kernel's float scratch (X, X1, z, z1, phi, dphi, then the inner
    steps' r, step, w - w*, 1 / diag L)."""
    return 2 * d + 2 * dz + 6 * p


@njit(**_JIT)
def _actor_step(X, X1, u, n, g, P_or_w, iu0, iu1, quad_const, implicit, Vc, nlc, acts_c, bias_c, Hc, Ac,
                R, R_inv, gamma, K0, residual, W_a, Va, nla, acts_a, bias_a, Ha, Aa, B_a, sign_a, form_a,
                learn, alpha_u, error_clip, cons_observe, acc_a, cons_mode, F_a, W_star, lam_a, k_v_a, ut,
                have_phi, scr, Lp, FWp):
    """u* (implicit (D15) or (10)), u~ (25), W_a law (29)/(37) with consolidation (D18) and hidden
    laws.  cons_mode: 0 none, 1 explicit gradient, 2 proximal.  Writes u~ into ``ut``.
    ``have_phi``: Ha already holds the actor's layers at X (act() computed them).  ``scr``:
    float scratch of :func:`actor_scratch_size` for the temporaries (an allocation costs ~80 ns
    here, and a step would make over twenty).  ``Lp``, ``FWp``: :func:`_proximal_factor` of this
    task, or (0, 0) arrays to compute it here."""
    d = X.shape[0]
    m = W_a.shape[1]
    qa = W_a.shape[0]
    dz = d + 1 if quad_const else d
    o = 0
    G = scr[o:o + d * m].reshape((d, m))
    o += d * m
    ustar = scr[o:o + m]
    o += m
    Ps = scr[o:o + dz * dz].reshape((dz, dz))
    o += dz * dz
    px = scr[o:o + d]
    o += d
    Xm = scr[o:o + d]
    o += d
    v = scr[o:o + n]
    o += n
    GtP = scr[o:o + m * n].reshape((m, n))
    o += m * n
    Hm = scr[o:o + m * m].reshape((m, m))
    o += m * m
    rhs = scr[o:o + m]
    o += m
    Lh = scr[o:o + m * m].reshape((m, m))
    o += m * m
    uh = scr[o:o + m]
    o += m
    upol = scr[o:o + m]
    o += m
    Wn = scr[o:o + qa * m].reshape((qa, m))
    for i in range(d):
        for c in range(m):
            G[i, c] = g[i, c] if i < n else 0.0
    if have_phi:
        q = W_a.shape[0]
    else:
        q = _actor_forward(X, Va, nla, acts_a, bias_a, Ha, Aa)
    phi = Ha[nla]
    if cons_observe:
        for i in range(q):
            for j in range(q):
                acc_a[i, j] += phi[i] * phi[j]
    w_c = P_or_w
    if nlc < 0:  # quadratic critic: J = z^T P z
        # Ps = (P + P^T) / 2 straight from the upper-triangle features (exactly the same numbers)
        for i in range(dz):
            for j in range(dz):
                Ps[i, j] = 0.0
        for f in range(iu0.shape[0]):
            a = iu0[f]
            b = iu1[f]
            if a == b:
                Ps[a, a] = w_c[f]
            else:
                h = 0.5 * w_c[f]
                Ps[a, b] = h
                Ps[b, a] = h
        for i in range(d):
            px[i] = Ps[i, d] if quad_const else 0.0
        if implicit:
            # v = Pxx (X1 - G u) + px ; H = R + gamma G^T Pxx G ; rhs = -gamma G^T v, where
            # G = [g; 0] (6): only the first n rows of G, v and G^T Pxx are needed
            for i in range(d):
                Xm[i] = X1[i]
            for i in range(n):
                s = 0.0
                for c in range(m):
                    s += G[i, c] * u[c]
                Xm[i] = X1[i] - s
            for i in range(n):
                s = 0.0
                for j in range(d):
                    s += Ps[i, j] * Xm[j]
                v[i] = s + px[i]
            for c in range(m):
                for j in range(n):
                    s = 0.0
                    for i in range(n):
                        s += (gamma * G[i, c]) * Ps[i, j]
                    GtP[c, j] = s
            for a in range(m):
                for b in range(m):
                    s = 0.0
                    for j in range(n):
                        s += GtP[a, j] * G[j, b]
                    Hm[a, b] = R[a, b] + s
            for c in range(m):
                s = 0.0
                for i in range(n):
                    s += (-gamma * G[i, c]) * v[i]
                rhs[c] = s
            if _chol_lower(Hm, 0.0, Lh) == 0:
                _chol_solve_lower(Lh, _inv_diag(Lh, np.empty(m)), rhs, ustar)
            else:
                grad = np.empty(d)
                for i in range(d):
                    s = 0.0
                    for j in range(d):
                        s += Ps[i, j] * X1[j]
                    grad[i] = 2.0 * (s + px[i])
                _greedy_measured(G, grad, R_inv, gamma, ustar)
        else:
            # dJ/dX from the feature Jacobian: d phi_f / d z_i = z_j (+ z_i on the diagonal)
            z = np.ones(dz)
            for i in range(d):
                z[i] = X1[i]
            gz = np.zeros(dz)
            for f in range(iu0.shape[0]):
                gz[iu0[f]] += w_c[f] * z[iu1[f]]
                gz[iu1[f]] += w_c[f] * z[iu0[f]]
            _greedy_measured(G, gz[:d], R_inv, gamma, ustar)
    else:  # MLP critic: dJ/dX by backpropagation
        _mlp_forward(X1, Vc, nlc, acts_c, bias_c, Hc, Ac)
        delta = w_c.copy()
        for i in range(nlc - 1, -1, -1):
            V = Vc[i]
            a_in, b = V.shape
            da = np.empty(b)
            for c in range(b):
                da[c] = delta[c] * _act_deriv(acts_c[i], Ac[i, c], Hc[i + 1, c])
            delta = np.empty(a_in)
            for r in range(a_in):
                s = 0.0
                for c in range(b):
                    s += V[r, c] * da[c]
                delta[r] = s
        _greedy_measured(G, delta[:d], R_inv, gamma, ustar)
    _policy(X, n, K0, W_a, phi, q, residual, False, uh, upol)
    # u~ clip (D16): error_clip > 0 clips each component, error_clip < 0 clips the norm to -error_clip
    nu = 0.0
    for c in range(m):
        e = upol[c] - ustar[c]
        if math.isfinite(error_clip) and error_clip > 0.0:
            if e > error_clip:
                e = error_clip
            elif e < -error_clip:
                e = -error_clip
        ut[c] = e
        nu += e * e
    if math.isfinite(error_clip) and error_clip < 0.0 and nu > error_clip * error_clip:
        sc = -error_clip / math.sqrt(nu)
        for c in range(m):
            ut[c] = ut[c] * sc
    if not learn:
        return
    nrm = 0.0
    for i in range(q):
        nrm += phi[i] * phi[i]
    nrm += 1.0
    for i in range(q):
        for c in range(m):
            st = phi[i] * ut[c] / nrm
            if cons_mode == 1:
                s = 0.0
                for j in range(q):
                    s += F_a[i, j] * (W_a[j, c] - W_star[j, c])
                st = st + lam_a * s
            Wn[i, c] = W_a[i, c] - alpha_u * st
    if cons_mode == 2:
        if Lp.shape[0] == q:  # the factor and alpha lambda F_a W* cached for this task (FastStep._bind)
            Lf, FWs = Lp, FWp
        else:
            Lf, FWs = np.zeros((q, q)), np.empty((q, m))
            _proximal_factor(F_a, W_star, alpha_u * lam_a, Lf, FWs)
        rhs = np.empty(q)
        col = np.empty(q)
        dinv = _inv_diag(Lf, np.empty(q))
        for c in range(m):
            for i in range(q):
                rhs[i] = Wn[i, c] + FWs[i, c]
            _chol_solve_lower(Lf, dinv, rhs, col)
            for i in range(q):
                Wn[i, c] = col[i]
    if form_a >= 0:
        for li in range(nla):
            V = Va[li]
            Bm = B_a[li]
            a_in, b = V.shape
            be = np.empty(b)
            for c in range(b):
                acc = 0.0
                for k in range(m):
                    acc += Bm[c, k] * ut[k]
                be[c] = k_v_a * acc
            D = _hidden_delta(V, Ha[li], be, form_a, sign_a)
            for r in range(a_in):
                for c in range(b):
                    V[r, c] = V[r, c] + D[r, c]
    for i in range(q):
        for c in range(m):
            W_a[i, c] = Wn[i, c]


@njit(**_JIT)
def _hidden_delta(V, h, be, form, sign):
    """The direct term of the hidden-layer laws (21)/(29)/(35)/(37):
    sign * scale * h (V^T h + be)^T, scale = 1/(1 + |h|^2) for the normalised form (1), else 1."""
    a_in, b = V.shape
    hh = 0.0
    for r in range(a_in):
        hh += h[r] * h[r]
    scale = 1.0 / (1.0 + hh) if form == 1 else 1.0
    tgt = np.empty(b)
    for c in range(b):
        acc = 0.0
        for r in range(a_in):
            acc += V[r, c] * h[r]
        tgt[c] = acc + be[c]
    coef = sign * scale
    D = np.empty((a_in, b))
    for r in range(a_in):
        for c in range(b):
            D[r, c] = coef * (h[r] * tgt[c])
    return D


@njit(**_JIT)
def _norms_ok(w_c, Vc, nlc, W_a, Va, nla, lim):
    """(critic_norm, actor_norm, every weight finite and |w| <= lim)."""
    ok = True
    sc = 0.0
    for i in range(w_c.shape[0]):
        v = w_c[i]
        sc += v * v
        if not (math.isfinite(v) and abs(v) <= lim):
            ok = False
    for li in range(max(nlc, 0)):
        V = Vc[li]
        for r in range(V.shape[0]):
            for c in range(V.shape[1]):
                v = V[r, c]
                sc += v * v
                if not (math.isfinite(v) and abs(v) <= lim):
                    ok = False
    sa = 0.0
    for r in range(W_a.shape[0]):
        for c in range(W_a.shape[1]):
            v = W_a[r, c]
            sa += v * v
            if not (math.isfinite(v) and abs(v) <= lim):
                ok = False
    for li in range(nla):
        V = Va[li]
        for r in range(V.shape[0]):
            for c in range(V.shape[1]):
                v = V[r, c]
                sa += v * v
                if not (math.isfinite(v) and abs(v) <= lim):
                    ok = False
    return math.sqrt(sc), math.sqrt(sa), ok


@njit(**_JIT)
def _utility(X, n, u, Q, R):
    s = 0.0
    for i in range(n):
        t = 0.0
        for j in range(n):
            t += X[i] * Q[i, j] * X[j]
        s += t
    v = 0.0
    m = u.shape[0]
    for i in range(m):
        t = 0.0
        for j in range(m):
            t += u[i] * R[i, j] * u[j]
        v += t
    return s + v


# ----------------------------------------------------------------------------- LSPE critic
@njit(**_JIT)
def _lspe_critic(phi, dphi, L, w_c, Sff, Sfd, SfL, n_eff, rho, delta, eta, n_inner,
                 ewc_observe, acc_c, ewc_on, lam_w, F_c, anchor_c, M, Wk, scr):
    """Sums, preconditioner, Cholesky (with laws.stable_cholesky's jitter) and the 1 + L inner
    steps of _learn_critic_lspe; returns (n_eff, iterations) or (n_eff, -1) when even the
    jittered preconditioner is not positive definite.  ``M``, ``Wk``: (p, p) scratch."""
    p = phi.shape[0]
    for i in range(p):
        pi = phi[i]
        for j in range(p):
            Sff[i, j] = rho * Sff[i, j] + pi * phi[j]
            Sfd[i, j] = rho * Sfd[i, j] + pi * dphi[j]
        SfL[i] = rho * SfL[i] + pi * L
    n_eff = rho * n_eff + 1.0
    if ewc_observe:
        for i in range(p):
            for j in range(p):
                acc_c[i, j] += dphi[i] * dphi[j]
    dn = delta * n_eff
    # the preconditioner S_phiphi + delta n_eff I (+ lambda_w n_eff F_w): without EWC the factor
    # reads S_phiphi with the diagonal shift directly; M is built only when needed
    if ewc_on or _chol_lower(Sff, dn, Wk) != 0:
        for i in range(p):
            for j in range(p):
                M[i, j] = Sff[i, j]
            M[i, i] += dn
        if ewc_on:
            ln = lam_w * n_eff
            for i in range(p):
                for j in range(p):
                    M[i, j] += ln * F_c[i, j]
        if not _stable_chol(M, Wk):
            return n_eff, -1
    r = scr[0:p]
    step = scr[p:2 * p]
    dw = scr[2 * p:3 * p]
    dinv = _inv_diag(Wk, scr[3 * p:4 * p])
    iters = 0
    prev = np.inf
    for _it in range(1 + n_inner):
        if ewc_on:
            for i in range(p):
                dw[i] = w_c[i] - anchor_c[i]
        _gemv_rows(Sfd, w_c, SfL, r)
        if ewc_on:
            for i in range(p):
                r[i] = r[i] - n_eff * (lam_w * _dot_rv(F_c, i, dw, p))
        _chol_solve_lower(Wk, dinv, r, step)
        size = 0.0
        for i in range(p):
            size += step[i] * step[i]
        if size > prev:
            break
        prev = size
        for i in range(p):
            w_c[i] = w_c[i] + eta * step[i]
        iters += 1
    return n_eff, iters


@njit(**_JIT)
def _augmented(x, xd):
    """X_a = [x - x_d; x_d], eq (6)."""
    n = x.shape[0]
    X = np.empty(2 * n)
    for i in range(n):
        X[i] = x[i] - xd[i]
        X[n + i] = xd[i]
    return X


@njit(**_JIT)
def learn_lspe_kernel(x, xd, u, x1, xd1, g, g_dt, Q, R, R_inv, gamma, K0, residual,
                      iu0, iu1, quad_const, w_c, Sff, Sfd, SfL, n_eff, rho, delta, eta, n_inner, critic_on,
                      ewc_observe, acc_c, ewc_on, lam_w, F_c, anchor_c,
                      implicit, W_a, Va, nla, acts_a, bias_a, Ha, Aa, B_a, sign_a, form_a,
                      learn, alpha_u, error_clip, cons_observe, acc_a, cons_mode, F_a, W_star, lam_a, k_v_a,
                      lim, ut, M, Wk, have_phi, vnorm2, cscr, ascr, Lp, FWp):
    """One learn() step with the LSPE critic.  Returns (E0, iterations, n_eff, critic_norm,
    actor_norm, status); status 0 ok, 1 Cholesky failed (nothing after the sums ran), 2 a weight
    left the finite / bounded range (the caller raises ControllerDiverged with the numpy check),
    3 x is not finite with ``g_dt > 0`` (nothing ran; the caller asks the plant).

    ``g_dt > 0``: g(x) is the paper arm's analytic input matrix with that dt, computed here into
    ``g``; else ``g`` is the plant's.
    ``have_phi``: Ha holds the actor's layers at X(k) (from act()).  ``vnorm2 >= 0``: the actor's
    hidden layers are frozen, finite and bounded, with this sum of squares (not re-summed).
    ``cscr``, ``ascr``: float scratch (:func:`critic_scratch_len`, :func:`_actor_scratch_len`)."""
    n = x.shape[0]
    d = 2 * n
    if g_dt > 0.0:
        for i in range(n):
            if not math.isfinite(x[i]):
                return 0.0, 0, n_eff, 0.0, 0.0, 3
        _paper_arm_g(x, g_dt, g)
    p = iu0.shape[0]
    dz = d + 1 if quad_const else d
    X = cscr[0:d]
    X1 = cscr[d:2 * d]
    z = cscr[2 * d:2 * d + dz]
    z1 = cscr[2 * d + dz:2 * d + 2 * dz]
    o = 2 * d + 2 * dz
    phi = cscr[o:o + p]
    dphi = cscr[o + p:o + 2 * p]
    for i in range(n):
        X[i] = x[i] - xd[i]
        X[n + i] = xd[i]
        X1[i] = x1[i] - xd1[i]
        X1[n + i] = xd1[i]
    L = _utility(X, n, u, Q, R)
    for i in range(d):
        z[i] = X[i]
        z1[i] = X1[i]
    if quad_const:
        z[d] = 1.0
        z1[d] = 1.0
    E0 = 0.0
    for f in range(p):
        phi[f] = z[iu0[f]] * z[iu1[f]]
        dphi[f] = gamma * (z1[iu0[f]] * z1[iu1[f]]) - phi[f]
        E0 += dphi[f] * w_c[f]
    E0 = L + E0
    iters = 0
    if critic_on:  # else: critic.learn_only_with_noise outside the noise window (D13)
        n_eff, ok = _lspe_critic(phi, dphi, L, w_c, Sff, Sfd, SfL, n_eff, rho, delta, eta, n_inner,
                                 ewc_observe, acc_c, ewc_on, lam_w, F_c, anchor_c, M, Wk, cscr[o + 2 * p:])
        if ok < 0:
            return E0, 0, n_eff, 0.0, 0.0, 1
        iters = ok
    _actor_step(X, X1, u, n, g, w_c, iu0, iu1, quad_const, implicit, Va, -1, acts_a, bias_a, Ha, Aa,
                R, R_inv, gamma, K0, residual, W_a, Va, nla, acts_a, bias_a, Ha, Aa, B_a, sign_a, form_a,
                learn, alpha_u, error_clip, cons_observe, acc_a, cons_mode, F_a, W_star, lam_a, k_v_a, ut,
                have_phi, ascr, Lp, FWp)
    if vnorm2 >= 0.0:
        cn, an, ok = _norms_ok(w_c, Va, -1, W_a, Va, 0, lim)
        an = math.sqrt(an * an + vnorm2)
    else:
        cn, an, ok = _norms_ok(w_c, Va, -1, W_a, Va, nla, lim)
    return E0, iters, n_eff, cn, an, 0 if ok else 2


# ----------------------------------------------------------------------------- gradient MLP critic
@njit(**_JIT)
def _replay_forward(Xs, Vc, nlc, acts_c, bias_c, Hs):
    """Layer inputs of every replayed sample: Hs[j, i, :width_i]."""
    l = Xs.shape[0]
    A = np.empty((Hs.shape[1], Hs.shape[2]))
    for j in range(l):
        _mlp_forward(Xs[j], Vc, nlc, acts_c, bias_c, Hs[j], A)


@njit(**_JIT)
def learn_gradient_kernel(x, xd, u, x1, xd1, g, Q, R, R_inv, gamma, K0, residual,
                          w_c, Vc, nlc, acts_c, bias_c, B_c, alpha_J, k_v_c, form_c, n_inner, recompute, critic_on,
                          use_replay, Xp, Xn, Lj, replay_on, tol, Hc, Ac, Hp, Hn,
                          W_a, Va, nla, acts_a, bias_a, Ha, Aa, B_a, sign_a, form_a,
                          learn, alpha_u, error_clip, cons_observe, acc_a, cons_mode, F_a, W_star, lam_a, k_v_a,
                          lim, ut):
    """One learn() step with the MLP critic and law (21)/(23).  ``form_c`` -1 frozen hidden layers,
    0 literal, 1 normalised; ``use_replay``: replay the ``Xp, Xn, Lj`` samples in the laws.
    Returns (E0, L_utility, admit, critic_norm, actor_norm, status), status 0 ok, 2 diverged."""
    n = x.shape[0]
    X = _augmented(x, xd)
    X1 = _augmented(x1, xd1)
    L = _utility(X, n, u, Q, R)
    p = w_c.shape[0]
    l_all = Xp.shape[0]
    l = l_all if use_replay else 0
    H0 = np.empty_like(Hc)
    dphi = np.empty(p)
    Ej = np.empty(l)
    dphij = np.empty((l, p))
    E = 0.0
    E0 = 0.0
    for it in range(1 + n_inner if critic_on else 1):
        if it == 0 or recompute:
            _mlp_forward(X, Vc, nlc, acts_c, bias_c, H0, Ac)
            _mlp_forward(X1, Vc, nlc, acts_c, bias_c, Hc, Ac)
            s = 0.0
            for f in range(p):
                dphi[f] = gamma * Hc[nlc, f] - H0[nlc, f]
                s += dphi[f] * w_c[f]
            E = L + s
            if use_replay:
                _replay_forward(Xp, Vc, nlc, acts_c, bias_c, Hp)
                _replay_forward(Xn, Vc, nlc, acts_c, bias_c, Hn)
                for j in range(l):
                    s = 0.0
                    for f in range(p):
                        dphij[j, f] = gamma * Hn[j, nlc, f] - Hp[j, nlc, f]
                        s += dphij[j, f] * w_c[f]
                    Ej[j] = Lj[j] + s
            if it == 0:
                E0 = E
        if not critic_on:  # critic.learn_only_with_noise outside the noise window (D13)
            break
        # output layer (21): w -= alpha (dphi E / (|dphi|^2 + 1) + sum_j dphi_j E_j / (|dphi_j|^2 + 1))
        nn = 0.0
        for f in range(p):
            nn += dphi[f] * dphi[f]
        c0 = E / (nn + 1.0)
        st = np.empty(p)
        for f in range(p):
            st[f] = dphi[f] * c0
        if l > 0:
            cj = np.empty(l)
            for j in range(l):
                s = 0.0
                for f in range(p):
                    s += dphij[j, f] * dphij[j, f]
                cj[j] = Ej[j] / (s + 1.0)
            for f in range(p):
                s = 0.0
                for j in range(l):
                    s += cj[j] * dphij[j, f]
                st[f] = st[f] + s
        for f in range(p):
            w_c[f] = w_c[f] - alpha_J * st[f]
        # hidden layers (21)/(23), sign -1
        if form_c >= 0:
            for li in range(nlc):
                V = Vc[li]
                Bv = B_c[li]
                a_in, b = V.shape
                be = np.empty(b)
                for c in range(b):
                    be[c] = k_v_c * (Bv[c] * E)
                D = _hidden_delta(V, Hc[li], be, form_c, -1.0)
                if l > 0:
                    sj = np.empty(l)
                    for j in range(l):
                        s = 0.0
                        for r in range(a_in):
                            s += Hn[j, li, r] * Hn[j, li, r]
                        sj[j] = 1.0 + s
                    for r in range(a_in):
                        for c in range(b):
                            s = 0.0
                            for j in range(l):
                                bej = k_v_c * (Ej[j] * Bv[c])
                                if form_c == 1:
                                    bej = bej / sj[j]
                                s += Hn[j, li, r] * bej
                            D[r, c] = D[r, c] + (-s)
                for r in range(a_in):
                    for c in range(b):
                        V[r, c] = V[r, c] + D[r, c]
    # admission to the replay stack (19)-(22), with the updated weights
    admit = False
    if replay_on and critic_on:
        _mlp_forward(X, Vc, nlc, acts_c, bias_c, H0, Ac)
        _mlp_forward(X1, Vc, nlc, acts_c, bias_c, Hc, Ac)
        v = np.empty(p)
        nn = 0.0
        for f in range(p):
            v[f] = gamma * Hc[nlc, f] - H0[nlc, f]
            nn += v[f] * v[f]
        nv = 0.0
        for f in range(p):
            v[f] = v[f] / (nn + 1.0)
            nv += v[f] * v[f]
        nv = math.sqrt(nv)
        if nv == 0.0:
            admit = False
        elif l_all == 0:
            admit = True
        else:
            l = l_all
            _replay_forward(Xp, Vc, nlc, acts_c, bias_c, Hp)
            _replay_forward(Xn, Vc, nlc, acts_c, bias_c, Hn)
            Psi = np.empty((p, l))
            for j in range(l):
                s = 0.0
                row = np.empty(p)
                for f in range(p):
                    row[f] = gamma * Hn[j, nlc, f] - Hp[j, nlc, f]
                    s += row[f] * row[f]
                for f in range(p):
                    Psi[f, j] = row[f] / (s + 1.0)
            coef = np.linalg.lstsq(Psi, v, np.finfo(np.float64).eps * max(p, l))[0]
            res = 0.0
            for f in range(p):
                s = 0.0
                for j in range(l):
                    s += Psi[f, j] * coef[j]
                t = v[f] - s
                res += t * t
            admit = math.sqrt(res) / nv > tol
    noidx = np.zeros(0, np.int64)
    _actor_step(X, X1, u, n, g, w_c, noidx, noidx, False, False, Vc, nlc, acts_c, bias_c, Hc, Ac,
                R, R_inv, gamma, K0, residual, W_a, Va, nla, acts_a, bias_a, Ha, Aa, B_a, sign_a, form_a,
                learn, alpha_u, error_clip, cons_observe, acc_a, cons_mode, F_a, W_star, lam_a, k_v_a, ut,
                False, np.empty(_actor_scratch_len(2 * n, W_a.shape[1], n, W_a.shape[0], 2 * n)),
                np.zeros((0, 0)), np.zeros((0, 0)))
    cn, an, ok = _norms_ok(w_c, Vc, nlc, W_a, Va, nla, lim)
    return E0, L, admit, cn, an, 0 if ok else 2


# ----------------------------------------------------------------------------- bound state
# The entry points below take the controller's arrays through two structrefs built once (and
# again after a task switch or a checkpoint load): passing ~40 arrays one by one costs ~75 ns
# each in numba's dispatcher, more than the arithmetic of a step.  The structs hold references,
# not copies: the kernels update the controller's own arrays in place.
@structref.register
class _ActorStateType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


@structref.register
class _CriticStateType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class ActorState(structref.StructRefProxy):
    """The actor's arrays, u0 gains and constants.  ``ci`` (int64): nla, input bias, residual
    policy, hidden-law form, implicit u*, consolidation mode (0 none, 1 explicit, 2 proximal),
    consolidation observing, 1 while Ha holds the layers act() computed at ``X``.  ``cf``:
    hidden-law sign, alpha_u, error clip, lambda_a, k_v, the frozen hidden layers' sum of
    squares (-1: not frozen, re-summed each step)."""


class CriticState(structref.StructRefProxy):
    """The LSPE critic's arrays and scratch.  ``ci`` (int64): constant feature, L, EWC observing,
    EWC penalty on.  ``cf``: gamma, rho, delta, eta, lambda_w, weight bound, g(x) dt (0: the
    plant's g, passed in ``g``)."""


ACTOR_FIELDS = ("K0", "W_a", "Va", "acts", "B_a", "Ha", "Aa", "X", "ci", "cf", "acc", "F", "W_star", "R", "R_inv",
                "scr", "Lp", "FWp")
CRITIC_FIELDS = ("Q", "iu0", "iu1", "w_c", "Sff", "Sfd", "SfL", "acc", "F", "anchor", "M", "Wk", "g", "ci", "cf", "scr")
structref.define_proxy(ActorState, _ActorStateType, list(ACTOR_FIELDS))
structref.define_proxy(CriticState, _CriticStateType, list(CRITIC_FIELDS))


# Built through cached kernels: the proxies' own constructors compile anew in every process (~0.6 s each)
@njit(cache=True)
def _new_actor_state(K0, W_a, Va, acts, B_a, Ha, Aa, X, ci, cf, acc, F, W_star, R, R_inv, scr, Lp, FWp):
    return ActorState(K0, W_a, Va, acts, B_a, Ha, Aa, X, ci, cf, acc, F, W_star, R, R_inv, scr, Lp, FWp)


@njit(cache=True)
def _new_critic_state(Q, iu0, iu1, w_c, Sff, Sfd, SfL, acc, F, anchor, M, Wk, g, ci, cf, scr):
    return CriticState(Q, iu0, iu1, w_c, Sff, Sfd, SfL, acc, F, anchor, M, Wk, g, ci, cf, scr)


@njit(**_JIT)
def act_entry(a, x, xd, use_u0, noise, i_noise, scale, u, uh):
    """act(): u = policy(X_a) (+ scale * noise[i_noise]) into ``u``, u_hat into ``uh``.  Returns
    0, or 1 when x / x_d have the wrong size, 2 when they are not finite."""
    n = a.K0.shape[1]
    if x.shape[0] != n or xd.shape[0] != n:
        return 1
    X = a.X
    for i in range(n):
        if not (math.isfinite(x[i]) and math.isfinite(xd[i])):
            return 2
        X[i] = x[i] - xd[i]
        X[n + i] = xd[i]
    nla = a.ci[0]
    q = _actor_forward(X, a.Va, nla, a.acts, a.ci[1] != 0, a.Ha, a.Aa)
    a.ci[7] = 1  # Ha holds the layers at X: learn() at the same X reuses them
    _policy(X, n, a.K0, a.W_a, a.Ha[nla], q, a.ci[2] != 0, use_u0, uh, u)
    if scale != 0.0:
        for c in range(u.shape[0]):
            u[c] = u[c] + scale * noise[i_noise, c]
    return 0


@njit(**_JIT)
def learn_lspe_entry(a, c, x, xd, u, x1, xd1, n_eff, critic_on, learn, ut):
    """learn() with the LSPE critic through the bound state: :func:`learn_lspe_kernel`'s
    results, or status 5 when an argument has the wrong size."""
    n = a.K0.shape[1]
    if x.shape[0] != n or xd.shape[0] != n or x1.shape[0] != n or xd1.shape[0] != n or u.shape[0] != a.K0.shape[0]:
        return 0.0, 0, n_eff, 0.0, 0.0, 5
    ai, af, ci, cf = a.ci, a.cf, c.ci, c.cf
    have_phi = ai[7] == 1
    if have_phi:
        for i in range(n):
            if not (a.X[i] == x[i] - xd[i] and a.X[n + i] == xd[i]):
                have_phi = False
    ai[7] = 0
    return learn_lspe_kernel(
        x, xd, u, x1, xd1, c.g, cf[6], c.Q, a.R, a.R_inv, cf[0], a.K0, ai[2] != 0,
        c.iu0, c.iu1, ci[0] != 0, c.w_c, c.Sff, c.Sfd, c.SfL, n_eff, cf[1], cf[2], cf[3], ci[1], critic_on,
        ci[2] != 0, c.acc, ci[3] != 0, cf[4], c.F, c.anchor,
        ai[4] != 0, a.W_a, a.Va, ai[0], a.acts, ai[1] != 0, a.Ha, a.Aa, a.B_a, af[0], ai[3],
        learn, af[1], af[2], ai[6] != 0, a.acc, ai[5], a.F, a.W_star, af[3], af[4],
        cf[5], ut, c.M, c.Wk, have_phi, af[5], c.scr, a.scr, a.Lp, a.FWp)


# ----------------------------------------------------------------------------- the dispatcher
def _direct(kernel, *args):
    """The compiled overload of ``kernel`` for arguments typed like ``args``, as a callable that
    skips the dispatcher's per-call type resolution (~0.9 us a call for the structrefs, more than
    the actor's arithmetic).  It trusts its arguments' types: callers pass only arrays they made
    or checked (float64, C-contiguous, the right shape).  Falls back to ``kernel`` itself where
    numba does not hand out the overload."""
    try:
        return kernel.compile(tuple(numba_typeof(a) for a in args))
    except Exception:  # pragma: no cover - numba internals changed: the dispatcher still works
        return kernel


NOISE_BLOCK = 256  # probing-noise samples drawn per call of the generator


def _c(a):
    return np.ascontiguousarray(a, dtype=np.float64)


class FastStep:
    """act() and learn() of an :class:`~lhl_mujoco.core.controller.LHLController` through the kernels.

    It holds no learning state of its own: the kernels read the arrays of ``ctrl.state`` (a
    :class:`~lhl_mujoco.core.controller.ControllerState`: weights, sums, buffer, Fisher, anchors)
    and update them in place, and the counters, rank and feed-forward are written back there, so
    checkpoints, task switches and the numpy helpers (rank check, divergence messages) see one and
    the same state.  Besides the state it reads only the controller's public constants (config,
    network structure, K0, Q, R, g(x), the noise generator) and calls its public helpers.

    The references to those arrays and the per-controller constants are bound once into an
    :class:`ActorState` and a :class:`CriticState`; act() / learn() bind them again whenever the
    state may have replaced an array: after ``task_switch()`` / ``load_state_dict()`` (they bump
    ``state.epoch``) or when ``w_c``, ``W_a`` or the sums object were reassigned."""

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.st = ctrl.state
        cfg = self.cfg = ctrl.config
        cc, ac = cfg.critic, cfg.actor
        d = ctrl.d
        self.lspe = cc.law == "lspe"
        self.residual = cfg.policy == "residual"
        self.dummy2 = np.zeros((1, 1))
        self.dummy1 = np.zeros(1)
        # actor layers
        self.nla = len(self.st.V_a)
        self.bias_a = bool(getattr(ctrl.afeat, "input_bias", False))
        self.acts_a = np.array([ACT_CODES[a] for a in ac.activation[: self.nla]] or [0], np.int64)
        wa = [d + 1] + [V.shape[1] for V in self.st.V_a]
        self.Ha = np.zeros((self.nla + 1, max(wa)))
        self.Aa = np.zeros((max(self.nla, 1), max(wa)))
        self.form_a = {"frozen": -1, "literal": 0, "normalized": 1}[ac.hidden_law]
        self.sign_a = 1.0 if ac.hidden_law == "literal" else -1.0
        self.implicit = ac.greedy == "implicit"
        self._alpha_u = float(ac.alpha_u)
        # the kernel reads a negative clip as the norm clip (error_clip_mode "norm", D16)
        self._error_clip = -float(ac.error_clip) if ac.error_clip_mode == "norm" else float(ac.error_clip)
        self._cons, self._k_v_a = bool(ac.consolidation), float(ac.k_v)
        self.R_inv = _c(np.linalg.inv(ctrl.R) if self.implicit else ctrl.R_inv)
        # g(x): the paper arm's analytic input matrix is evaluated in the learn kernel
        im = ctrl.input_matrix
        owner = getattr(im, "__self__", None)
        same = owner is not None and getattr(im, "__func__", None) is getattr(type(owner), "input_matrix", None)
        self._g_dt = getattr(owner, "paper_arm_input_dt", None) if same and ctrl.n == 4 and ctrl.m == 2 else None
        self.g = np.zeros((ctrl.n, ctrl.m))
        # critic layers
        if self.lspe:
            self.iu0 = np.ascontiguousarray(ctrl.cfeat.iu[0], dtype=np.int64)
            self.iu1 = np.ascontiguousarray(ctrl.cfeat.iu[1], dtype=np.int64)
            self.quad_const = bool(ctrl.cfeat.constant)
            p = ctrl.cfeat.dim
            self.M, self.Wk = np.zeros((p, p)), np.zeros((p, p))
        else:
            self.nlc = len(self.st.V_c)
            self.bias_c = bool(ctrl.cfeat.input_bias)
            self.acts_c = np.array([ACT_CODES[a] for a in cc.activation], np.int64)
            wc = [d + 1] + [V.shape[1] for V in self.st.V_c]
            self.Hc = np.zeros((self.nlc + 1, max(wc)))
            self.Ac = np.zeros((self.nlc, max(wc)))
            cap = self.st.buffer.capacity
            self.Hp = np.zeros((cap, self.nlc + 1, max(wc)))
            self.Hn = np.zeros((cap, self.nlc + 1, max(wc)))
            self.form_c = {"frozen": -1, "literal": 0, "normalized": 1}[cc.hidden_law]
        self.X = np.zeros(d)
        self._shape_n = (ctrl.n,)
        self._shape_m = (ctrl.m,)
        self._noise_std = float(cfg.noise_std)
        self._noise_steps = int(cfg.noise_steps)
        self._noise_per_task = bool(cfg.noise_per_task)
        self._u0_steps = int(cfg.u0_steps)
        self._only_noise = bool(getattr(cc, "learn_only_with_noise", False))
        self._window = tuple(ac.learn_window) if ac.learn_window else ()
        self._alpha_nz = ac.alpha_u != 0
        self._rank_every = int(ctrl.rank_every)
        self._critic_always = not self._only_noise
        self._ewc_count = bool(cc.ewc)
        self._cons_count = bool(ac.consolidation)
        self._key = None
        self.drop_noise()
        self._bind()

    def _bind(self):
        """Build the bound state from the controller's current arrays."""
        ctrl, cfg = self.ctrl, self.cfg
        cc = cfg.critic
        (W_a, Va, nla, acts_a, bias_a, Ha, Aa, B_a, sign_a, form_a, _, alpha_u, error_clip, cons, acc_a, mode,
         F_a, W_star, lam, k_v_a) = self._actor_args(ctrl)
        ci = np.array([nla, bias_a, self.residual, form_a, self.implicit, mode, cons, 0], np.int64)
        vnorm2 = -1.0  # frozen hidden layers (actor.hidden_law 'frozen'): their sum of squares, once
        if form_a < 0 and self.nla:
            vs = list(self.st.V_a)
            if all(np.all(np.isfinite(V)) and np.max(np.abs(V), initial=0.0) <= cfg.divergence_weights for V in vs):
                vnorm2 = float(sum(float(np.sum(V * V)) for V in vs))
        cf = np.array([sign_a, alpha_u, error_clip, lam, k_v_a, vnorm2])
        st = self.st
        d, m, q = ctrl.d, ctrl.m, st.W_a.shape[0]
        ascr = np.zeros(_actor_scratch_len(d, m, ctrl.n, q, d + 1))
        Lp = FWp = np.zeros((0, 0))
        if mode == 2:  # F_a, lambda_a and the anchor are fixed until the next task switch
            Lp, FWp = np.zeros((q, q)), np.empty((q, m))
            _proximal_factor(F_a, W_star, alpha_u * lam, Lp, FWp)
        self.ast = _new_actor_state(ctrl.K0, W_a, Va, acts_a, B_a, Ha, Aa, self.X, ci, cf, acc_a, F_a, W_star, ctrl.R, self.R_inv,
                              ascr, Lp, FWp)
        if self.lspe:
            S, ew = st.sums, st.critic_ewc
            ewc_on = ew.active and cc.lambda_w > 0
            g_dt = self._g_dt() if self._g_dt is not None else None
            self._plant_g = g_dt is None
            ci = np.array([self.quad_const, cc.inner_iterations, bool(cc.ewc), ewc_on], np.int64)
            cf = np.array([cfg.gamma, S.rho, cc.lspe_delta, cc.lspe_eta, cc.lambda_w, cfg.divergence_weights,
                           0.0 if g_dt is None else g_dt])
            self._cst_cf = cf  # the structref's cf, by reference (a proxy does not expose its fields)
            self.cst = _new_critic_state(ctrl.Q, self.iu0, self.iu1, st.w_c, S.Sff, S.Sfd, S.SfL, ew.acc[0].sum, ew.fisher[0],
                                   ew.anchors[0] if ewc_on else self.dummy1, self.M, self.Wk,
                                   self.g, ci, cf, np.zeros(critic_scratch_len(ctrl.d, len(self.iu0), ctrl.d + 1)))
        v, f = np.zeros(ctrl.n), np.zeros(ctrl.m)
        self._act = _direct(act_entry, self.ast, v, v, True, np.zeros((NOISE_BLOCK, ctrl.m)), 0, 1.0, f, f)
        if self.lspe:
            self._learn = _direct(learn_lspe_entry, self.ast, self.cst, v, v, f, v, v, 1.0, True, True, f)
        self._key = (st.epoch, st.w_c, st.W_a, st.sums)

    # copy.deepcopy / pickle: the structrefs and compiled entry points do not copy; the copy
    # binds its own on first use (its _key matches no controller state)
    _UNBOUND = ("ast", "cst", "_act", "_learn", "_cst_cf")

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in self._UNBOUND}

    def __setstate__(self, state):
        self.__dict__.update(state)  # st: the copy's own ControllerState (copied once, with the controller)
        self._key = (-1, None, None, None)

    def _actor_args(self, ctrl):
        ac = self.cfg.actor
        st = self.st
        Va = tuple(st.V_a) if self.nla else (self.dummy2,)
        B_a = tuple(ctrl.B_a) if self.nla else (self.dummy2,)
        ew = st.actor_ewc
        learn = bool(ctrl.actor_learns() and ac.alpha_u != 0)
        prox = ac.consolidation and ac.consolidation_form == "proximal"
        lam = ew.lam[0]
        if ac.consolidation and not prox and ew.active and lam != 0.0:
            mode = 1
        elif prox and ew.active and ac.lambda_a > 0:
            mode = 2
        else:
            mode = 0
        W_star = ew.anchors[0] if mode else self.dummy2
        return (st.W_a, Va, self.nla, self.acts_a, self.bias_a, self.Ha, self.Aa, B_a, self.sign_a, self.form_a,
                learn, self._alpha_u, self._error_clip, self._cons, ew.acc[0].sum, mode,
                ew.fisher[0], W_star, float(lam), self._k_v_a)

    def act(self, x, xd):
        ctrl, st = self.ctrl, self.st
        if st.epoch != self._key[0] or st.W_a is not self._key[2]:
            self._bind()
        x = np.ascontiguousarray(x, np.float64)
        xd = np.ascontiguousarray(xd, np.float64)
        m = ctrl.m
        u = np.empty(m)
        uh = np.empty(m)
        # one noise draw every step, whether or not the noise is on: the same sequence for every
        # variant.  Drawn NOISE_BLOCK samples at a time (the same numbers as one draw per step)
        i = self._nz_i
        if i == NOISE_BLOCK:
            i = self._draw_noise()
        self._nz_i = i + 1
        kk = st.task_k if self._noise_per_task else st.k
        scale = self._noise_std if kk < self._noise_steps else 0.0
        sn = self._shape_n
        status = self._act(self.ast, x, xd, st.k < self._u0_steps, self._nz, i, scale, u, uh) if x.shape == sn and xd.shape == sn else 1
        if status:
            if x.shape != self._shape_n or xd.shape != self._shape_n:
                raise ValueError(f"state and reference must have shape ({ctrl.n},), got {x.shape} and {xd.shape}")
            raise ValueError(f"state or reference contains NaN/inf at step {st.k}: x={x}, x_d={xd}")
        st.feedforward = uh
        return u

    def _draw_noise(self) -> int:
        rng = self.ctrl.noise_rng
        self._nz_state = rng.bit_generator.state
        self._nz = rng.standard_normal((NOISE_BLOCK, self.ctrl.m))
        return 0

    def noise_state(self) -> dict:
        """noise_rng's state after the draws used so far: the state before the current block,
        advanced by the draws taken from it."""
        if self._nz_state is None:
            return self.ctrl.noise_rng.bit_generator.state
        bg = type(self.ctrl.noise_rng.bit_generator)()
        bg.state = self._nz_state
        rng = np.random.Generator(bg)
        rng.standard_normal((self._nz_i, self.ctrl.m))
        return rng.bit_generator.state

    def drop_noise(self):
        """Forget the pre-drawn block (noise_rng was given a new state)."""
        self._nz, self._nz_i, self._nz_state = None, NOISE_BLOCK, None

    def _check_shapes(self, x, xd, u, x1, xd1):
        n, m = self.ctrl.n, self.ctrl.m
        for name, v, size in (("x", x, n), ("x_d", xd, n), ("u", u, m), ("x_next", x1, n), ("x_d_next", xd1, n)):
            if v.shape != (size,):
                raise ValueError(f"learn(): {name} must have shape ({size},), got {v.shape}")

    def _g(self, x):
        """The plant's g(x), checked, as a contiguous float array."""
        ctrl = self.ctrl
        g = np.asarray(ctrl.input_matrix(x), float)
        if g.shape != (ctrl.n, ctrl.m):
            raise ValueError(f"input_matrix(x) must return shape ({ctrl.n}, {ctrl.m}), got {g.shape}")
        return _c(g)

    def learn(self, x, xd, u, x_next, xd_next, trace=None) -> dict | None:
        """LHLController.learn: the diagnostics dict, or None after ``trace(*values)`` (DIAGNOSTICS order)."""
        if self.lspe:
            return self._learn_lspe(x, xd, u, x_next, xd_next, trace)
        return self._learn_gradient(x, xd, u, x_next, xd_next, trace)

    def _learn_lspe(self, x, xd, u, x1, xd1, trace=None) -> dict | None:
        ctrl, st = self.ctrl, self.st
        key = self._key
        if st.epoch != key[0] or st.w_c is not key[1] or st.W_a is not key[2] or st.sums is not key[3]:
            self._bind()
        c, f64, sn = np.ascontiguousarray, np.float64, self._shape_n
        x, xd, u, x1, xd1 = c(x, f64), c(xd, f64), c(u, f64), c(x1, f64), c(xd1, f64)
        if not (x.shape == sn and xd.shape == sn and x1.shape == sn and xd1.shape == sn and u.shape == self._shape_m):
            self._check_shapes(x, xd, u, x1, xd1)
        k, tk = st.k, st.task_k
        win = self._window
        learn = self._alpha_nz and (not win or win[0] <= tk < win[1])
        rank_now = k % self._rank_every == 0
        critic_on = self._critic_always or (self._noise_std > 0 and (tk if self._noise_per_task else k) < self._noise_steps)
        if self._plant_g:
            self.g[...] = self._g(x)
        S = st.sums
        ut = np.empty(ctrl.m)
        E0, iters, n_eff, cn, an, status = self._learn(self.ast, self.cst, x, xd, u, x1, xd1, S.n_eff, critic_on, learn, ut)
        if status == 5:  # the kernel's own size check; the check above makes it unreachable
            self._check_shapes(x, xd, u, x1, xd1)
            raise ValueError("learn(): argument sizes do not match the controller")
        if status == 3:  # x not finite: the plant's own g(x) (and its error)
            cf = self._cst_cf
            self.g[...] = self._g(x)
            dt, cf[6] = cf[6], 0.0
            try:
                E0, iters, n_eff, cn, an, status = self._learn(self.ast, self.cst, x, xd, u, x1, xd1, S.n_eff, critic_on, learn, ut)
            finally:
                cf[6] = dt
        S.n_eff = n_eff
        if critic_on and self._ewc_count:
            st.critic_ewc.acc[0].count += 1
        if status == 1:
            raise np.linalg.LinAlgError("critic normal matrix is not positive definite even with jitter")
        if self._cons_count:
            st.actor_ewc.acc[0].count += 1
        if rank_now:
            st.rank = ctrl.rank_check()  # the numpy reference (LAPACK), every rank_every steps
        r = st.rank
        ff = st.feedforward
        ff = ff if ff is not None else np.full(ctrl.m, np.nan)
        if status == 2:
            ctrl.check_divergence()
        st.k = k + 1
        st.task_k = tk + 1
        if trace is not None:
            trace(E0, ut, iters, cn, an, r[0], r[1], ff)
            return None
        return {"td": E0, "u_tilde": ut, "inner_iterations": iters, "critic_norm": cn, "actor_norm": an,
                "replay_rank": r[0], "replay_sigma_min": r[1], "feedforward": ff}

    def _learn_gradient(self, x, xd, u, x_next, xd_next, trace=None) -> dict | None:
        ctrl, cfg, st = self.ctrl, self.cfg, self.st
        key = self._key
        if st.epoch != key[0] or st.w_c is not key[1] or st.W_a is not key[2] or st.sums is not key[3]:
            self._bind()
        k, tk = st.k, st.task_k
        ut = np.empty(ctrl.m)
        win = self._window
        learn = self._alpha_nz and (not win or win[0] <= tk < win[1])
        rank_now = k % self._rank_every == 0
        cc = cfg.critic
        x, xd, u, x1, xd1 = _c(x), _c(xd), _c(u), _c(x_next), _c(xd_next)
        self._check_shapes(x, xd, u, x1, xd1)
        actor = self._actor_args(ctrl)
        actor = actor[:10] + (learn,) + actor[11:]
        lim = float(cfg.divergence_weights)
        dt = self._g_dt() if self._g_dt is not None else None
        if dt is not None and np.isfinite(x).all():
            g = self.g
            _paper_arm_g(x, dt, g)  # the paper arm's analytic g(x), compiled
        else:
            g = self._g(x)
        buf = st.buffer
        Xp, Xn, Lj = buf.samples()
        critic_on = not (cc.learn_only_with_noise and not ctrl.noise_active())
        use_replay = cc.replay and buf.size > 0 and not (cc.replay_gate == "full-rank" and st.rank[0] < ctrl.cfeat.dim)
        E0, Lu, admit, cn, an, status = learn_gradient_kernel(
            x, xd, u, x1, xd1, g, ctrl.Q, ctrl.R, self.R_inv, float(cfg.gamma), ctrl.K0, self.residual,
            st.w_c, tuple(st.V_c), self.nlc, self.acts_c, self.bias_c, tuple(ctrl.B_c),
            float(cc.alpha_J), float(cc.k_v), self.form_c, int(cc.inner_iterations), cc.inner_td == "recompute", critic_on,
            bool(use_replay), Xp, Xn, Lj, bool(cc.replay), float(buf.tolerance), self.Hc, self.Ac, self.Hp, self.Hn,
            *actor, lim, ut)
        iters = 1 + cc.inner_iterations if critic_on else 0
        if admit:
            buf.admit(np.concatenate([x - xd, xd]), np.concatenate([x1 - xd1, xd1]), Lu)
        if cfg.actor.consolidation:
            st.actor_ewc.acc[0].count += 1
        if rank_now:
            st.rank = ctrl.rank_check()  # the numpy reference (LAPACK), every rank_every steps
        diag = {
            "td": float(E0), "u_tilde": ut, "inner_iterations": int(iters),
            "critic_norm": cn, "actor_norm": an,
            "replay_rank": st.rank[0], "replay_sigma_min": st.rank[1],
            "feedforward": st.feedforward if st.feedforward is not None else np.full(ctrl.m, np.nan),
        }
        if status == 2:
            ctrl.check_divergence()
        st.k += 1
        st.task_k += 1
        if trace is not None:
            trace(*diag.values())  # DIAGNOSTICS order
            return None
        return diag
