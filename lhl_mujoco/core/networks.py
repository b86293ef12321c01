"""Function approximators of the critic (13)/(34) and the actor (24)/(36).

Both networks of the paper have the form ``output = W^T phi(X)``: a linear output layer on top
of a feature map ``phi`` (the hidden layers).  Each feature map is written once, as a kernel of
one sample with output arguments (:mod:`lhl_mujoco.core.kernel`): the controller step calls the
kernels (compiled or not), and the classes below wrap them for users, figures and tests.  A class
has

* ``dim_in``, ``dim``: input and feature sizes,
* ``__call__(X) -> phi`` for one input (dim_in,) or a batch (B, dim_in),
* ``jacobian(X) -> d phi / d X`` of shape (dim, dim_in),
* ``forward(X) -> (layer inputs, pre-activations)`` (the hidden laws (21), (29), (35), (37) need them).

Kinds:

* :class:`MLPFeatures` -- the paper's multilayer network: ``N - 1`` hidden layers
  ``h_{i+1} = act_i(V_i^T h_i)`` with ``h_0 = X`` (no biases, as printed; an optional constant
  input can be appended).  ``V_i`` are the hidden weights ``v_ci`` / ``v_ai``.
* :class:`QuadraticFeatures` -- all monomials of degree <= 2 of ``z = [X; 1]``: a critic linear
  in its weights that can hold an affine-quadratic (LQ) value exactly (deviation D12); with gates of
  q_d (:class:`QuadraticTrigFeatures`, :class:`QuadraticRBFFeatures`, D30).
* :class:`AffineFeatures`, :class:`ReferenceMLPFeatures`, :class:`RBFReferenceFeatures` -- actor inputs.
"""
from __future__ import annotations

import numpy as np

from lhl_mujoco.core.kernel import kernel
from lhl_mujoco.core.linalg import matvec, rank1, vecmat
from lhl_mujoco.errors import ConfigError

ACT_CODES = {"sigmoid": 0, "tanh": 1, "linear": 2, "square": 3}
ACTIVATIONS = tuple(ACT_CODES)

#: codes of the critic's fixed feature maps (CriticConfig.features) and of the actor's inputs
CRITIC_CODES = {"quadratic": 0, "quadratic+trig": 1, "quadratic+rbf": 2}
ACTOR_AFFINE, ACTOR_MLP, ACTOR_REFERENCE, ACTOR_RBF = 0, 1, 2, 3
#: gate kinds of :func:`gates`
GATE_TRIG, GATE_RBF, GATE_RBF_NORMALIZED = 1, 2, 3


def _checked_input(X, dim_in: int):
    """X as floats with its last dimension checked."""
    X = np.asarray(X, dtype=float)
    if X.shape[-1] != dim_in:
        raise ConfigError(f"network input must have {dim_in} entries, got shape {X.shape}")
    return X


def _code(name: str) -> int:
    if name not in ACT_CODES:
        raise ConfigError(f"unknown activation {name!r}; expected one of {ACTIVATIONS}")
    return ACT_CODES[name]


# ----------------------------------------------------------------------------- kernels: activations
@kernel
def activate_into(code, a, out):
    """out = act(a) elementwise; ``code`` of :data:`ACT_CODES` (sigmoid clipped at |a| = 500)."""
    if code == 0:
        out[:] = 1.0 / (1.0 + np.exp(-np.minimum(np.maximum(a, -500.0), 500.0)))
    elif code == 1:
        out[:] = np.tanh(a)
    elif code == 2:
        out[:] = a
    else:  # 'square', the "polynomial" output activation of Section IV-B
        out[:] = a * a
    return out


@kernel
def activate_derivative_into(code, a, y, out):
    """out = d act / d a at pre-activation ``a`` with output ``y = act(a)``."""
    if code == 0:
        out[:] = y * (1.0 - y)
    elif code == 1:
        out[:] = 1.0 - y * y
    elif code == 2:
        out[:] = 1.0
    else:
        out[:] = 2.0 * a
    return out


def activate(name: str, a: np.ndarray) -> np.ndarray:
    """act(a) for an activation ``name`` of :data:`ACTIVATIONS`."""
    a = np.asarray(a, dtype=float)
    return activate_into(_code(name), a, np.empty_like(a))


def activate_derivative(name: str, a: np.ndarray, y: np.ndarray) -> np.ndarray:
    """d act / d a, given pre-activation a and output y = act(a)."""
    a = np.asarray(a, dtype=float)
    return activate_derivative_into(_code(name), a, np.asarray(y, dtype=float), np.empty_like(a))


# ----------------------------------------------------------------------------- kernels: MLP (34)/(36)
@kernel
def mlp_forward(x, Vs, nl, acts, bias, H, A):
    """The hidden layers of the MLP at one input: H[0, :a_0] = [x (, 1)], then
    A[i, :b_i] = V_i^T H[i, :a_i] and H[i + 1, :b_i] = act_i(A[i, :b_i]) for the ``nl`` layers.
    Returns the feature size (the width of H[nl])."""
    d = x.shape[0]
    H[0, :d] = x
    w = d
    if bias:
        H[0, d] = 1.0
        w = d + 1
    for i in range(nl):
        V = Vs[i]
        b = V.shape[1]
        vecmat(H[i, :w], V, A[i, :b])
        activate_into(acts[i], A[i, :b], H[i + 1, :b])
        w = b
    return w


@kernel
def mlp_backward(Vs, nl, acts, H, A, w_out, delta, da, grads, want_grads):
    """Backpropagation of ``w_out^T phi`` through the layers H, A of :func:`mlp_forward`: leaves
    d(w_out^T phi)/d h_0 in ``delta[:a_0]`` and, with ``want_grads``, d(w_out^T phi)/d V_i in
    ``grads[i]`` (the diagonal Fisher of the hidden weights, (31)-(33))."""
    b = w_out.shape[0]
    delta[:b] = w_out
    for i in range(nl - 1, -1, -1):
        V = Vs[i]
        a_in = V.shape[0]
        b = V.shape[1]
        activate_derivative_into(acts[i], A[i, :b], H[i + 1, :b], da[:b])
        da[:b] *= delta[:b]
        if want_grads:
            G = grads[i]
            G[:, :] = 0.0
            rank1(G, 1.0, H[i, :a_in], da[:b])
        matvec(V, da[:b], delta[:a_in])


# ----------------------------------------------------------------------------- kernels: fixed features
@kernel
def quadratic_features(z, iu0, iu1, out):
    """out[f] = z[iu0[f]] z[iu1[f]]: the monomials of degree <= 2 of z (D12)."""
    for f in range(iu0.shape[0]):
        out[f] = z[iu0[f]] * z[iu1[f]]
    return out


@kernel
def gates(kind, q, centres, width, t, D, jac):
    """Gate functions of the reference pose q_d (D30) into ``t`` and, with ``jac``, their Jacobian
    D = dt / dq_d (n_t, n_q):

    * GATE_TRIG: t = [sin a_1, cos a_1, sin a_2, ...], a_j = q_1 + ... + q_j (the absolute link
      angles of a serial arm);
    * GATE_RBF: Gaussian RBFs r_k = exp(-|q - c_k|^2 / (2 width^2)) of the centres;
    * GATE_RBF_NORMALIZED: r_k / sum_j r_j (a partition of unity; shifted by the largest exponent)."""
    n_q = q.shape[0]
    if kind == 1:
        a = 0.0
        for j in range(n_q):
            a += q[j]
            s, c = np.sin(a), np.cos(a)
            t[2 * j] = s
            t[2 * j + 1] = c
            if jac:
                D[2 * j, :] = 0.0
                D[2 * j + 1, :] = 0.0
                D[2 * j, : j + 1] = c  # d a_j / d q_l = 1 for l <= j
                D[2 * j + 1, : j + 1] = -s
        return t
    diff = q - centres  # (K, n_q)
    logg = -0.5 * np.sum(diff * diff, axis=1) / (width * width)
    dlog = -diff / (width * width)  # d log r_k / d q
    if kind == 2:
        t[:] = np.exp(logg)
        if jac:
            D[:, :] = t[:, None] * dlog
        return t
    g = np.exp(logg - np.max(logg))
    t[:] = g / np.sum(g)
    if jac:
        mean = np.empty(n_q)
        vecmat(t, dlog, mean)
        D[:, :] = t[:, None] * (dlog - mean)
    return t


@kernel
def critic_phi(kind, X, iu0, iu1, centres, width, z, t, D, phi):
    """phi_c(X_a) of the critic's fixed features (13), D12, D30, into ``phi`` (z = [X; 1]): the quadratic monomials
    (kind 0, D12), then for kind 1 (trig) / 2 (RBF) the gated terms e_i t_j (all i, j) and t_j of
    t(q_d) (:func:`gates`; X_a = [e; x_d], x_d = [q_d; q_d_dot])."""
    d = X.shape[0]
    z[:d] = X
    z[d] = 1.0
    nquad = iu0.shape[0]
    quadratic_features(z, iu0, iu1, phi[:nquad])
    if kind == 0:
        return phi
    n_e = d // 2
    gates(kind, X[n_e: n_e + d // 4], centres, width, t, D, False)
    n_t = t.shape[0]
    o = nquad
    for i in range(n_e):
        phi[o: o + n_t] = X[i] * t
        o += n_t
    phi[o: o + n_t] = t
    return phi


@kernel
def quadratic_jacobian(z, iu0, iu1, J):
    """J[f, i] = d (z_a z_b) / d z_i for the monomials f = (a, b) = (iu0[f], iu1[f]) and the
    first J.shape[1] entries of z (the constant last entry, if any, is not a variable)."""
    d = J.shape[1]
    J[:, :] = 0.0
    for f in range(iu0.shape[0]):
        a, b = iu0[f], iu1[f]
        if a < d:
            J[f, a] += z[b]
        if b < d:
            J[f, b] += z[a]
    return J


@kernel
def critic_jacobian(kind, X, iu0, iu1, centres, width, z, t, D, J):
    """J = d phi_c / d X_a (p, d) of :func:`critic_phi`."""
    d = X.shape[0]
    z[:d] = X
    z[d] = 1.0
    nquad = iu0.shape[0]
    quadratic_jacobian(z, iu0, iu1, J[:nquad])
    if kind == 0:
        return J
    n_e, n_q = d // 2, d // 4
    gates(kind, X[n_e: n_e + n_q], centres, width, t, D, True)
    n_t = t.shape[0]
    J[nquad:, :] = 0.0
    o = nquad
    for i in range(n_e):
        J[o: o + n_t, i] = t
        J[o: o + n_t, n_e: n_e + n_q] = X[i] * D
        o += n_t
    J[o: o + n_t, n_e: n_e + n_q] = D
    return J


@kernel
def quadratic_matrix(w, iu0, iu1, P):
    """The symmetric P with sum_f w_f z_a z_b = z^T P z over the monomials f = (iu0[f], iu1[f])."""
    P[:, :] = 0.0
    for f in range(iu0.shape[0]):
        a, b = iu0[f], iu1[f]
        if a == b:
            P[a, a] = w[f]
        else:
            P[a, b] = 0.5 * w[f]
            P[b, a] = 0.5 * w[f]
    return P


@kernel
def critic_local_matrix(kind, w, X, iu0, iu1, centres, width, t, D, P):
    """P (d+1, d+1) with w^T phi_c(X') = z'^T P z' for every X' with the x_d of X (z' = [X'; 1]):
    the symmetric matrix of the quadratic weights, with the gated terms (linear in e) folded in at
    X's q_d (they keep the value quadratic in e, so the implicit greedy control (D15) is exact)."""
    nquad = iu0.shape[0]
    quadratic_matrix(w[:nquad], iu0, iu1, P)
    if kind == 0:
        return P
    d = X.shape[0]
    n_e = d // 2
    gates(kind, X[n_e: n_e + d // 4], centres, width, t, D, False)
    n_t = t.shape[0]
    o = nquad
    for i in range(n_e):
        b = 0.5 * (w[o: o + n_t] @ t)  # half the coefficient of e_i in w^T phi
        P[i, d] += b
        P[d, i] += b
        o += n_t
    P[d, d] += w[o: o + n_t] @ t
    return P


@kernel
def velocity_features(v, v0, scale, out, D, jac):
    """The actor's velocity block (D39) of the reference velocity v = qd_d (n_q,) into ``out`` (2 n_q):
    out[j] = scale tanh(v_j / v0) (a smooth sign, the shape of dry friction) and out[n_q + j] =
    scale v_j (viscous); with ``jac`` its Jacobian d out / d v into D (2 n_q, n_q), diagonal blocks."""
    n_q = v.shape[0]
    for j in range(n_q):
        t = np.tanh(v[j] / v0)
        out[j] = scale * t
        out[n_q + j] = scale * v[j]
    if jac:
        D[:, :] = 0.0
        for j in range(n_q):
            t = np.tanh(v[j] / v0)
            D[j, j] = scale * (1.0 - t * t) / v0
            D[n_q + j, j] = scale
    return out


@kernel
def actor_phi(kind, X, Vs, nl, acts, bias, centres, width, vel, D, H, A):
    """phi_a(X_a) into H[nl] (returns its size): kind ACTOR_AFFINE [X; 1] (D20), ACTOR_MLP the MLP
    of X_a (24)/(36), ACTOR_REFERENCE the MLP of x_d alone, ACTOR_RBF normalized RBFs of q_d (D30),
    followed, when vel = (v0, scale) has v0 > 0, by :func:`velocity_features` of qd_d (D39)."""
    d = X.shape[0]
    if kind == 0:
        H[0, :d] = X
        H[0, d] = 1.0
        return d + 1
    if kind == 1:
        return mlp_forward(X, Vs, nl, acts, bias, H, A)
    n_e = d // 2
    if kind == 2:
        return mlp_forward(X[n_e:], Vs, nl, acts, bias, H, A)
    K = centres.shape[0]
    n_q = d // 4
    gates(3, X[n_e: n_e + n_q], centres, width, H[0, :K], D, False)
    if vel[0] > 0.0:
        velocity_features(X[n_e + n_q: n_e + 2 * n_q], vel[0], vel[1], H[0, K: K + 2 * n_q], D, False)
        return K + 2 * n_q
    return K


# ----------------------------------------------------------------------------- the classes
def _batch(f, X, dim_in, dim):
    """Apply the one-sample map ``f(x, out)`` to X (dim_in,) or (..., dim_in)."""
    X = _checked_input(X, dim_in)
    if X.ndim == 1:
        return f(X, np.empty(dim))
    flat = X.reshape(-1, dim_in)
    out = np.empty((len(flat), dim))
    for i, x in enumerate(flat):
        f(np.ascontiguousarray(x), out[i])
    return out.reshape(X.shape[:-1] + (dim,))


class MLPFeatures:
    """Hidden layers of a multilayer NN, (34)/(36): h_{i+1} = act_i(V_i^T h_i), h_0 = X.

    ``weights[i]`` has shape (width_{i-1}, width_i).  With ``input_bias`` a constant 1 is
    appended to X (the paper prints none; off in the paper presets)."""

    def __init__(self, dim_in: int, widths, activations, rng: np.random.Generator, init_range=(-0.1, 0.1), input_bias: bool = False):
        widths = tuple(int(w) for w in widths)
        if not widths or min(widths) <= 0:
            raise ConfigError(f"hidden layer widths must be positive integers, got {widths}")
        if isinstance(activations, str):
            activations = (activations,) * len(widths)
        if len(activations) != len(widths):
            raise ConfigError(f"need one activation per hidden layer: {len(widths)} widths, {len(activations)} activations")
        codes = [_code(a) for a in activations]
        lo, hi = float(init_range[0]), float(init_range[1])
        if not lo <= hi:
            raise ConfigError(f"init_range must be (low, high) with low <= high, got {init_range}")
        self.dim_in = int(dim_in)
        self.input_bias = bool(input_bias)
        self.activations = tuple(activations)
        self.codes = np.array(codes, np.int64)
        sizes = (self._net_in + int(self.input_bias),) + widths
        self.weights = [rng.uniform(lo, hi, size=(sizes[i], sizes[i + 1])) for i in range(len(widths))]

    @property
    def _net_in(self) -> int:
        """Inputs the first layer reads (before the bias)."""
        return self.dim_in

    @property
    def dim(self) -> int:
        return self.weights[-1].shape[1]

    def scratch(self):
        """(H, A): the layer buffers :func:`mlp_forward` writes, (layers + 1, widest) and (layers, widest)."""
        w = max([self._net_in + 1] + [V.shape[1] for V in self.weights])
        return np.zeros((len(self.weights) + 1, w)), np.zeros((len(self.weights), w))

    def _net_input(self, X):
        return X

    def _run(self, x):
        H, A = self.scratch()
        mlp_forward(self._net_input(x), tuple(self.weights), len(self.weights), self.codes, self.input_bias, H, A)
        return H, A

    def forward(self, X):
        """Inputs of every layer plus the output, [h_0, h_1, ..., h_{N-1}], and the pre-activations,
        at one input X (h_0 carries the constant 1 with ``input_bias``)."""
        x = np.ascontiguousarray(_checked_input(X, self.dim_in))
        if x.ndim != 1:
            raise ConfigError("forward takes one input")
        H, A = self._run(x)
        widths = [V.shape[0] for V in self.weights] + [self.dim]
        return [H[i, :w].copy() for i, w in enumerate(widths)], [A[i, :V.shape[1]].copy() for i, V in enumerate(self.weights)]

    def _one(self, x, out):
        out[:] = self._run(x)[0][len(self.weights), :self.dim]
        return out

    def __call__(self, X):
        return _batch(self._one, X, self.dim_in, self.dim)

    def _backward(self, X, w_out, want_grads):
        X = _checked_input(X, self.dim_in)
        H, A = self._run(X)
        w = H.shape[1]
        delta, da = np.zeros(w), np.zeros(w)
        grads = tuple(np.zeros_like(V) for V in self.weights)
        mlp_backward(tuple(self.weights), len(self.weights), self.codes, H, A, np.asarray(w_out, float), delta, da, grads, want_grads)
        return delta[:self._net_in], list(grads)

    def input_gradient(self, X, w_out):
        """d (w_out^T phi(X)) / d X (backpropagation), shape (dim_in,)."""
        return self._backward(X, w_out, False)[0][: self.dim_in]

    def jacobian(self, X):
        """d phi / d X, shape (dim, dim_in): one backward pass per feature."""
        return np.stack([self.input_gradient(X, e) for e in np.eye(self.dim)])

    def weight_gradients(self, X, w_out):
        """d (w_out^T phi(X)) / d V_i for every hidden layer (backpropagation), for the diagonal
        Fisher of the hidden weights in (31)-(33)."""
        return self._backward(X, w_out, True)[1]

    def get_params(self):
        return [V.copy() for V in self.weights]

    def set_params(self, params):
        """Copy ``params`` into the hidden weights (in place: the controller step holds the arrays)."""
        if len(params) != len(self.weights) or any(np.shape(p) != V.shape for p, V in zip(params, self.weights)):
            raise ConfigError("hidden weights have the wrong shapes for this network")
        for V, p in zip(self.weights, params):
            V[...] = p


class _FixedFeatures:
    """A feature map without trainable hidden weights (nothing for the hidden laws or EWC)."""

    weights: list

    def weight_gradients(self, X, w_out):
        return []

    def get_params(self):
        return []

    def set_params(self, params):
        if params:
            raise ConfigError(f"{type(self).__name__} has no hidden weights")

    def __call__(self, X):
        return _batch(self._one, X, self.dim_in, self.dim)

    def forward(self, X):
        return [self(X)], []


class AffineFeatures(_FixedFeatures):
    """phi(X) = [X; 1]: a network without hidden layers (D20).  For the actor this is exactly
    the class of affine policies u = W^T [e; x_d; 1] that contains the LQ optimum of the
    linearised tracking problem, as the quadratic critic contains its value."""

    kind = ACTOR_AFFINE

    def __init__(self, dim_in: int):
        self.dim_in = int(dim_in)
        self.weights: list = []

    @property
    def dim(self) -> int:
        return self.dim_in + 1

    def _one(self, x, out):
        H = np.zeros((1, self.dim))
        actor_phi(ACTOR_AFFINE, x, (np.zeros((1, 1)),), 0, np.zeros(1, np.int64), False, np.zeros((1, 1)), 1.0,
                  np.zeros(2), np.zeros((1, 1)), H, np.zeros((1, 1)))
        out[:] = H[0]
        return out

    def jacobian(self, X):
        return np.eye(self.dim_in + 1)[:, : self.dim_in]


class QuadraticFeatures(_FixedFeatures):
    """All monomials z_i z_j (i <= j) of z = [X; 1]: (d+1)(d+2)/2 features.

    For X in R^8 (the arm's X_a) that is 45 features; ``w^T phi = z^T P z`` with P symmetric,
    so any affine-quadratic value is representable exactly.  ``to_matrix(w)`` gives P."""

    kind = 0  # CRITIC_CODES['quadratic']

    def __init__(self, dim_in: int, constant: bool = True):
        self.dim_in = int(dim_in)
        self.constant = bool(constant)
        d = self.dim_in + int(self.constant)
        iu = np.triu_indices(d)
        self.iu = (iu[0].astype(np.int64), iu[1].astype(np.int64))
        self.weights: list = []  # no trainable hidden weights
        self.n_quad = len(self.iu[0])
        self.n_t = 0
        self.centres = np.zeros((1, 1))
        self.width = 1.0

    @property
    def dim(self) -> int:
        return len(self.iu[0])

    def scratch(self):
        """(z, t, D): the buffers the feature kernels write."""
        n_q = max(self.dim_in // 4, 1)
        return np.zeros(self.dim_in + 1), np.zeros(max(self.n_t, 1)), np.zeros((max(self.n_t, 1), n_q))

    def _one(self, x, out):
        if not self.constant:
            return quadratic_features(x, self.iu[0], self.iu[1], out)
        z, t, D = self.scratch()
        return critic_phi(self.kind, x, self.iu[0], self.iu[1], self.centres, self.width, z, t[:self.n_t], D[:self.n_t], out)

    def jacobian(self, X):
        x = np.ascontiguousarray(_checked_input(X, self.dim_in))
        if x.ndim != 1:
            raise ConfigError("jacobian takes one input")
        if not self.constant:
            return quadratic_jacobian(x, self.iu[0], self.iu[1], np.zeros((self.dim, self.dim_in)))
        z, t, D = self.scratch()
        return critic_jacobian(self.kind, x, self.iu[0], self.iu[1], self.centres, self.width, z, t[:self.n_t], D[:self.n_t],
                               np.zeros((self.dim, self.dim_in)))

    def to_matrix(self, w):
        """Symmetric P with w^T phi(X) = z^T P z (the quadratic weights alone)."""
        d = self.dim_in + int(self.constant)
        return quadratic_matrix(np.asarray(w, float)[: self.n_quad], self.iu[0], self.iu[1], np.zeros((d, d)))

    def from_matrix(self, P):
        P = np.asarray(P, dtype=float)
        Ps = P + P.T - np.diag(np.diag(P))
        return np.concatenate([Ps[self.iu], np.zeros(self.dim - self.n_quad)])

    def local_matrix(self, w, X):
        """P of the quadratic z^T P z that equals w^T phi(.) in e at the x_d of X (for the plain
        quadratic features: to_matrix(w)).  The implicit greedy control (D15) uses it."""
        if not self.constant:
            raise ConfigError("local_matrix needs the constant feature")
        x = np.ascontiguousarray(_checked_input(X, self.dim_in))
        d = self.dim_in
        z, t, D = self.scratch()
        return critic_local_matrix(self.kind, np.asarray(w, float), x, self.iu[0], self.iu[1], self.centres, self.width,
                                   t[:self.n_t], D[:self.n_t], np.zeros((d + 1, d + 1)))


class QuadraticTrigFeatures(QuadraticFeatures):
    """The quadratic monomials of z = [e; x_d; 1] plus gravity-like terms in the reference pose:
    t(q_d) = [sin a_1, cos a_1, sin a_2, cos a_2, ...] with a_j = q_d,1 + ... + q_d,j (the absolute
    link angles of a serial arm), appended as e_i t_j (all i, j) and t_j.

    The value of a tracking problem carries a term linear in e whose coefficient is the feed-forward
    the plant needs at q_d; for the arm that is g(q_d) ~ cos a_1, cos a_2, which the 45 quadratic
    monomials (affine in x_d) cannot hold across operating points (docs/lifelong-suite.md).  The added
    features are linear in e, so at fixed x_d the value stays a quadratic in e: ``local_matrix``
    folds them into P and the implicit greedy control (D15) stays exact."""

    kind = 1  # CRITIC_CODES['quadratic+trig']

    def __init__(self, dim_in: int, constant: bool = True):
        super().__init__(dim_in, constant)
        if self.dim_in % 4:
            raise ConfigError(f"quadratic+trig features need X_a = [e; x_d] with x = [q; q_dot], got dim {self.dim_in}")
        if not self.constant:
            raise ConfigError("quadratic+trig features need the constant feature")
        self.n_e = self.dim_in // 2  # e, then x_d = [q_d; q_d_dot]
        self.n_q = self.dim_in // 4
        self.n_t = 2 * self.n_q

    @property
    def dim(self) -> int:
        return self.n_quad + self.n_e * self.n_t + self.n_t


class ReferenceMLPFeatures(MLPFeatures):
    """An MLP of the reference x_d alone: X_a = [e; x_d] is taken, e is dropped (ActorConfig.inputs =
    'reference').  An actor on these features is a feed-forward map u_hat(x_d) -- what gravity and
    inertia compensation needs at each operating point -- and adds no feedback on e to u0's
    (docs/lifelong-suite.md).  ``jacobian`` is d phi / d X_a with zero columns for e."""

    def __init__(self, dim_in: int, widths, activations, rng: np.random.Generator, init_range=(-0.1, 0.1), input_bias: bool = False):
        if int(dim_in) % 2:
            raise ConfigError(f"reference features need X_a = [e; x_d] of even size, got {dim_in}")
        self.n_skip = int(dim_in) // 2
        super().__init__(int(dim_in), widths, activations, rng, init_range, input_bias)
        self.dim_in_augmented = int(dim_in)

    @property
    def _net_in(self) -> int:
        return self.dim_in - self.n_skip

    def _net_input(self, X):
        return X[self.n_skip:]

    def input_gradient(self, X, w_out):
        g = self._backward(X, w_out, False)[0]
        return np.concatenate([np.zeros(self.n_skip), g])


def rbf_centres(n_q: int, grid: int, low: float, high: float) -> np.ndarray:
    """Centres of a regular ``grid``^n_q lattice over [low, high] per joint, shape (grid**n_q, n_q).

    Parameters
    ----------
    n_q : int
        Number of joints (dimensions of q_d).
    grid : int
        Centres per joint (>= 1; 1 puts one centre at the middle of the range).
    low, high : float
        Range of every joint's centres, rad.

    Returns
    -------
    numpy.ndarray
        The centres, last joint fastest.
    """
    if int(grid) < 1 or not low < high:
        raise ConfigError(f"an RBF grid needs grid >= 1 and low < high, got {grid}, ({low}, {high})")
    axis = np.linspace(low, high, int(grid)) if int(grid) > 1 else np.array([0.5 * (low + high)])
    mesh = np.meshgrid(*([axis] * int(n_q)), indexing="ij")
    return np.ascontiguousarray(np.stack([m.ravel() for m in mesh], axis=-1))


def gaussian_rbf(q, centres, width: float, normalized: bool = True):
    """Gaussian radial basis functions of q and their Jacobian (the :func:`gates` kernel per point).

    ``g_k(q) = exp(-|q - c_k|^2 / (2 width^2))``; normalized, ``phi_k = g_k / sum_j g_j`` (a partition
    of unity: far from the data the map falls back on the nearest centres, never to 0 everywhere).

    Parameters
    ----------
    q : array_like
        Points, shape (..., n_q).
    centres : numpy.ndarray
        Centres, shape (K, n_q).
    width : float
        The Gaussian's standard deviation, rad (> 0).
    normalized : bool
        Divide by the sum over the centres.

    Returns
    -------
    phi : numpy.ndarray
        Shape (..., K).
    dphi : numpy.ndarray
        d phi / d q, shape (..., K, n_q).
    """
    if not width > 0:
        raise ConfigError(f"RBF width must be > 0, got {width!r}")
    q = np.asarray(q, dtype=float)
    centres = np.ascontiguousarray(centres, dtype=float)
    K, n_q = centres.shape
    flat = q.reshape(-1, n_q)
    phi, dphi = np.empty((len(flat), K)), np.empty((len(flat), K, n_q))
    kind = GATE_RBF_NORMALIZED if normalized else GATE_RBF
    for i, x in enumerate(flat):
        gates(kind, np.ascontiguousarray(x), centres, float(width), phi[i], dphi[i], True)
    return phi.reshape(q.shape[:-1] + (K,)), dphi.reshape(q.shape[:-1] + (K, n_q))


class RBFReferenceFeatures(_FixedFeatures):
    """Normalized Gaussian RBFs of the reference pose q_d alone (ActorConfig.inputs = 'rbf').

    X_a = [e; x_d] with x_d = [q_d; q_d_dot] is taken and only q_d is used: an actor
    ``u_hat = W_a^T phi(q_d)`` (the output layer of (24) on a fixed local basis, no trainable hidden
    weights) is a feed-forward map whose value at one operating point is carried by the few centres
    near it.  Two points a few widths apart then share few features (cosine of their feature vectors
    ~ exp(-d^2 / (4 width^2)) for well-resolved centres), so the full-Fisher actor consolidation of
    task 1 (D18) constrains only the directions task 1 used (an option, D30) and leaves a distant task free; the width
    sets how much a new task still overwrites an old one without consolidation
    (docs/lifelong-suite.md, round 3)."""

    kind = ACTOR_RBF

    def __init__(self, dim_in: int, grid: int = 5, low: float = -1.0, high: float = 2.0, width: float = 0.5,
                 velocity: tuple = ()):
        if int(dim_in) % 4:
            raise ConfigError(f"RBF reference features need X_a = [e; x_d] with x = [q; q_dot], got dim {dim_in}")
        if not width > 0:
            raise ConfigError(f"RBF width must be > 0, got {width!r}")
        if velocity and not (len(velocity) == 2 and all(np.isfinite(v) and v > 0 for v in velocity)):
            raise ConfigError(f"RBF velocity features need (v0, scale), both > 0, got {velocity!r}")
        self.dim_in = int(dim_in)
        self.n_e = self.dim_in // 2
        self.n_q = self.dim_in // 4
        self.centres = rbf_centres(self.n_q, grid, low, high)
        self.width = float(width)
        #: (v0, scale) of the velocity block (D39); v0 = 0: none
        self.velocity = np.array([float(v) for v in velocity] if velocity else [0.0, 0.0])
        self.weights: list = []

    @property
    def dim(self) -> int:
        return len(self.centres) + (2 * self.n_q if self.velocity[0] > 0 else 0)

    def _one(self, x, out):
        H = np.zeros((1, self.dim))
        actor_phi(ACTOR_RBF, x, (np.zeros((1, 1)),), 0, np.zeros(1, np.int64), False, self.centres, self.width,
                  self.velocity, np.zeros((1, 1)), H, np.zeros((1, 1)))
        out[:] = H[0]
        return out

    def jacobian(self, X):
        """d phi / d X_a, shape (dim, dim_in): zero but for the q_d columns (the RBFs) and, with the
        velocity block (D39), the qd_d columns."""
        x = np.ascontiguousarray(_checked_input(X, self.dim_in))
        K, nq, ne = len(self.centres), self.n_q, self.n_e
        D = np.zeros((K, nq))
        gates(GATE_RBF_NORMALIZED, x[ne: ne + nq], self.centres, self.width, np.zeros(K), D, True)
        J = np.zeros((self.dim, self.dim_in))
        J[:K, ne: ne + nq] = D
        if self.velocity[0] > 0:
            Dv = np.zeros((2 * nq, nq))
            velocity_features(x[ne + nq: ne + 2 * nq], self.velocity[0], self.velocity[1], np.zeros(2 * nq), Dv, True)
            J[K:, ne + nq: ne + 2 * nq] = Dv
        return J


class QuadraticRBFFeatures(QuadraticTrigFeatures):
    """The quadratic monomials of z = [e; x_d; 1] plus a local feed-forward term per region of q_d
    (CriticConfig.features = 'quadratic+rbf'): Gaussian RBFs r_k(q_d) (not normalized, so they are not
    collinear with the constant and linear monomials), appended as e_i r_k (all i, k) and r_k.

    The term linear in e then carries a coefficient b(q_d) = sum_k w_ik r_k(q_d), right at every
    operating point the grid covers (the 45 monomials give an affine b, the trig features a fixed
    cos/sin shape).  Still linear in e, so ``local_matrix`` (inherited) folds them into P at fixed x_d
    and the implicit greedy control (D15) stays exact (an option, D30)."""

    kind = 2  # CRITIC_CODES['quadratic+rbf']

    def __init__(self, dim_in: int, constant: bool = True, grid: int = 3, low: float = -1.0, high: float = 2.0,
                 width: float = 0.75):
        super().__init__(dim_in, constant)
        if not width > 0:
            raise ConfigError(f"RBF width must be > 0, got {width!r}")
        self.centres = rbf_centres(self.n_q, grid, low, high)
        self.width = float(width)
        self.n_t = len(self.centres)


def critic_features(cc, dim_in: int):
    """The critic's fixed feature map for ``CriticConfig`` ``cc`` with kind 'quadratic' (13), D12.

    Parameters
    ----------
    cc : CriticConfig
        Its ``features`` (and, for 'quadratic+rbf', ``rbf_grid``, ``rbf_range``, ``rbf_width``).
    dim_in : int
        Size of X_a.

    Returns
    -------
    QuadraticFeatures
        Or a subclass with the same ``local_matrix`` contract.
    """
    if cc.features == "quadratic+trig":
        return QuadraticTrigFeatures(dim_in, constant=True)
    if cc.features == "quadratic+rbf":
        return QuadraticRBFFeatures(dim_in, True, cc.rbf_grid, cc.rbf_range[0], cc.rbf_range[1], cc.rbf_width)
    return QuadraticFeatures(dim_in, constant=True)



def actor_features(ac, dim_in: int, rng: np.random.Generator):
    """The actor's feature map for ``ActorConfig`` ``ac`` (24)/(36), D20.

    Parameters
    ----------
    ac : ActorConfig
        Its ``kind`` and ``inputs`` (and the hidden layers' or the RBF grid's fields).
    dim_in : int
        Size of X_a.
    rng : numpy.random.Generator
        Draws the hidden weights (MLP only).

    Returns
    -------
    AffineFeatures, MLPFeatures, ReferenceMLPFeatures or RBFReferenceFeatures
    """
    if ac.kind == "affine":
        return AffineFeatures(dim_in)
    if ac.inputs == "rbf":
        return RBFReferenceFeatures(dim_in, ac.rbf_grid, ac.rbf_range[0], ac.rbf_range[1], ac.rbf_width,
                                    tuple(getattr(ac, "velocity_features", ())))
    net = ReferenceMLPFeatures if ac.inputs == "reference" else MLPFeatures
    return net(dim_in, ac.hidden, ac.activation, rng, ac.init_range, ac.input_bias)
