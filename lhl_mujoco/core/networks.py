"""Function approximators of the critic (13)/(34) and the actor (24)/(36).

Both networks of the paper have the form ``output = W^T phi(X)``: a linear output layer on top
of a feature map ``phi`` (the hidden layers).  A feature map here is anything with

* ``dim_in``, ``dim``: input and feature sizes,
* ``__call__(X) -> phi`` for one input (dim_in,) or a batch (B, dim_in),
* ``jacobian(X) -> d phi / d X`` of shape (dim, dim_in),
* ``forward(X) -> list of layer inputs`` (the hidden laws (21), (29), (35), (37) need them).

Two kinds:

* :class:`MLPFeatures` -- the paper's multilayer network: ``N - 1`` hidden layers
  ``h_{i+1} = act_i(V_i^T h_i)`` with ``h_0 = X`` (no biases, as printed; an optional constant
  input can be appended).  ``V_i`` are the hidden weights ``v_ci`` / ``v_ai``.
* :class:`QuadraticFeatures` -- all monomials of degree <= 2 of ``z = [X; 1]``: a critic linear
  in its weights that can hold an affine-quadratic (LQ) value exactly (deviation D12).
"""
from __future__ import annotations

import numpy as np

ACTIVATIONS = ("sigmoid", "tanh", "linear", "square")


def _checked_input(X, dim_in: int, constant: bool):
    """X as floats with its last dimension checked, and a constant 1 appended if asked."""
    X = np.asarray(X, dtype=float)
    if X.shape[-1] != dim_in:
        raise ValueError(f"network input must have {dim_in} entries, got shape {X.shape}")
    if constant:
        X = np.concatenate([X, np.ones(X.shape[:-1] + (1,))], axis=-1)
    return X


def activate(name: str, a: np.ndarray) -> np.ndarray:
    if name == "sigmoid":
        return 1.0 / (1.0 + np.exp(-np.clip(a, -500.0, 500.0)))
    if name == "tanh":
        return np.tanh(a)
    if name == "linear":
        return a
    if name == "square":  # the "polynomial" output activation of Section IV-B
        return a * a
    raise ValueError(f"unknown activation {name!r}; expected one of {ACTIVATIONS}")


def activate_derivative(name: str, a: np.ndarray, y: np.ndarray) -> np.ndarray:
    """d act / d a, given pre-activation a and output y = act(a)."""
    if name == "sigmoid":
        return y * (1.0 - y)
    if name == "tanh":
        return 1.0 - y * y
    if name == "linear":
        return np.ones_like(a)
    if name == "square":
        return 2.0 * a
    raise ValueError(f"unknown activation {name!r}; expected one of {ACTIVATIONS}")


class MLPFeatures:
    """Hidden layers of a multilayer NN, (34)/(36): h_{i+1} = act_i(V_i^T h_i), h_0 = X.

    ``weights[i]`` has shape (width_{i-1}, width_i).  With ``input_bias`` a constant 1 is
    appended to X (the paper prints none; off in the paper presets)."""

    def __init__(self, dim_in: int, widths, activations, rng: np.random.Generator, init_range=(-0.1, 0.1), input_bias: bool = False):
        widths = tuple(int(w) for w in widths)
        if not widths or min(widths) <= 0:
            raise ValueError(f"hidden layer widths must be positive integers, got {widths}")
        if isinstance(activations, str):
            activations = (activations,) * len(widths)
        if len(activations) != len(widths):
            raise ValueError(f"need one activation per hidden layer: {len(widths)} widths, {len(activations)} activations")
        for a in activations:
            if a not in ACTIVATIONS:
                raise ValueError(f"unknown activation {a!r}; expected one of {ACTIVATIONS}")
        lo, hi = float(init_range[0]), float(init_range[1])
        if not lo <= hi:
            raise ValueError(f"init_range must be (low, high) with low <= high, got {init_range}")
        self.dim_in = int(dim_in)
        self.input_bias = bool(input_bias)
        self.activations = tuple(activations)
        sizes = (self.dim_in + int(self.input_bias),) + widths
        self.weights = [rng.uniform(lo, hi, size=(sizes[i], sizes[i + 1])) for i in range(len(widths))]

    @property
    def dim(self) -> int:
        return self.weights[-1].shape[1]

    def _input(self, X):
        return _checked_input(X, self.dim_in, self.input_bias)

    def forward(self, X):
        """Inputs of every layer plus the output: [h_0, h_1, ..., h_{N-1}] and pre-activations."""
        h = self._input(X)
        hs, pre = [h], []
        for V, act in zip(self.weights, self.activations):
            a = h @ V
            h = activate(act, a)
            pre.append(a)
            hs.append(h)
        return hs, pre

    def __call__(self, X):
        return self.forward(X)[0][-1]

    def jacobian(self, X):
        """d phi / d X, shape (dim, dim_in), by the chain rule through every layer."""
        hs, pre = self.forward(X)
        J = np.eye(self.dim_in + int(self.input_bias))[:, : self.dim_in]  # d h_0 / d X
        for V, act, a, h in zip(self.weights, self.activations, pre, hs[1:]):
            J = activate_derivative(act, a, h)[:, None] * (V.T @ J)
        return J

    def weight_gradients(self, X, w_out):
        """d (w_out^T phi(X)) / d V_i for every hidden layer (backpropagation), for the diagonal
        Fisher of the hidden weights in (31)-(33)."""
        hs, pre = self.forward(X)
        grads = [None] * len(self.weights)
        delta = np.asarray(w_out, dtype=float)  # d out / d h_{N-1}
        for i in range(len(self.weights) - 1, -1, -1):
            d_a = delta * activate_derivative(self.activations[i], pre[i], hs[i + 1])
            grads[i] = np.outer(hs[i], d_a)
            delta = self.weights[i] @ d_a
        return grads

    def get_params(self):
        return [V.copy() for V in self.weights]

    def set_params(self, params):
        if len(params) != len(self.weights) or any(p.shape != V.shape for p, V in zip(params, self.weights)):
            raise ValueError("hidden weights have the wrong shapes for this network")
        self.weights = [np.array(p, dtype=float) for p in params]


class _FixedFeatures:
    """A feature map without trainable hidden weights (nothing for the hidden laws or EWC);
    subclasses set ``self.weights = []``."""

    def weight_gradients(self, X, w_out):
        return []

    def get_params(self):
        return []

    def set_params(self, params):
        if params:
            raise ValueError(f"{type(self).__name__} has no hidden weights")


class AffineFeatures(_FixedFeatures):
    """phi(X) = [X; 1]: a network without hidden layers (D20).  For the actor this is exactly
    the class of affine policies u = W^T [e; x_d; 1] that contains the LQ optimum of the
    linearised tracking problem, as the quadratic critic contains its value."""

    def __init__(self, dim_in: int):
        self.dim_in = int(dim_in)
        self.weights: list = []

    @property
    def dim(self) -> int:
        return self.dim_in + 1

    def __call__(self, X):
        return _checked_input(X, self.dim_in, True)

    def forward(self, X):
        return [self(X)], []

    def jacobian(self, X):
        return np.eye(self.dim_in + 1)[:, : self.dim_in]



class QuadraticFeatures(_FixedFeatures):
    """All monomials z_i z_j (i <= j) of z = [X; 1]: (d+1)(d+2)/2 features.

    For X in R^8 (the arm's X_a) that is 45 features; ``w^T phi = z^T P z`` with P symmetric,
    so any affine-quadratic value is representable exactly.  ``to_matrix(w)`` gives P."""

    def __init__(self, dim_in: int, constant: bool = True):
        self.dim_in = int(dim_in)
        self.constant = bool(constant)
        d = self.dim_in + int(self.constant)
        self.iu = np.triu_indices(d)
        self.weights: list = []  # no trainable hidden weights

    @property
    def dim(self) -> int:
        return len(self.iu[0])

    def _z(self, X):
        return _checked_input(X, self.dim_in, self.constant)

    def __call__(self, X):
        z = self._z(X)
        return z[..., self.iu[0]] * z[..., self.iu[1]]

    def forward(self, X):
        z = self._z(X)
        return [z, self(X)], []

    def jacobian(self, X):
        z = self._z(X)
        i, j = self.iu
        d = self.dim_in
        nq = len(i)
        J = np.zeros((nq, len(z)))
        rows = np.arange(nq)
        np.add.at(J, (rows, i), z[j])
        np.add.at(J, (rows, j), z[i])
        return J[:, :d]

    def to_matrix(self, w):
        """Symmetric P with w^T phi(X) = z^T P z."""
        d = self.dim_in + int(self.constant)
        P = np.zeros((d, d))
        P[self.iu] = w
        return 0.5 * (P + P.T)

    def from_matrix(self, P):
        P = np.asarray(P, dtype=float)
        Ps = P + P.T - np.diag(np.diag(P))
        return Ps[self.iu]


    def local_matrix(self, w, X):
        """P of the quadratic z^T P z that equals w^T phi(.) in e at the x_d of X (here: to_matrix(w);
        features whose x_d part is not quadratic override it).  The implicit greedy control (D15) uses it."""
        return self.to_matrix(w)


class QuadraticTrigFeatures(QuadraticFeatures):
    """The quadratic monomials of z = [e; x_d; 1] plus gravity-like terms in the reference pose:
    t(q_d) = [sin a_1, cos a_1, sin a_2, cos a_2, ...] with a_j = q_d,1 + ... + q_d,j (the absolute
    link angles of a serial arm), appended as e_i t_j (all i, j) and t_j.

    The value of a tracking problem carries a term linear in e whose coefficient is the feed-forward
    the plant needs at q_d; for the arm that is g(q_d) ~ cos a_1, cos a_2, which the 45 quadratic
    monomials (affine in x_d) cannot hold across operating points (docs/lifelong-suite.md).  The added
    features are linear in e, so at fixed x_d the value stays a quadratic in e: ``local_matrix``
    folds them into P and the implicit greedy control (D15) stays exact."""

    def __init__(self, dim_in: int, constant: bool = True):
        super().__init__(dim_in, constant)
        if self.dim_in % 4:
            raise ValueError(f"quadratic+trig features need X_a = [e; x_d] with x = [q; q_dot], got dim {self.dim_in}")
        self.n_e = self.dim_in // 2  # e, then x_d = [q_d; q_d_dot]
        self.n_q = self.dim_in // 4
        self.n_quad = len(self.iu[0])
        self.n_t = 2 * self.n_q

    @property
    def dim(self) -> int:
        return self.n_quad + self.n_e * self.n_t + self.n_t

    def _trig(self, X):
        """t(q_d) (..., n_t) and d t / d q_d (..., n_t, n_q)."""
        qd = X[..., self.n_e: self.n_e + self.n_q]
        a = np.cumsum(qd, axis=-1)
        s, c = np.sin(a), np.cos(a)
        t = np.stack([s, c], axis=-1).reshape(X.shape[:-1] + (self.n_t,))  # sin a1, cos a1, sin a2, ...
        dt_da = np.stack([c, -s], axis=-1).reshape(X.shape[:-1] + (self.n_t,))  # d t_j / d a_(j // 2)
        tri = np.tril(np.ones((self.n_q, self.n_q)))  # d a_k / d q_d,l = 1 for l <= k
        D = dt_da[..., :, None] * tri[np.arange(self.n_t) // 2][None, :, :] if X.ndim > 1 else dt_da[:, None] * tri[np.arange(self.n_t) // 2]
        return t, D

    def __call__(self, X):
        X = np.asarray(X, dtype=float)
        quad = super().__call__(X)
        t, _ = self._trig(X)
        e = X[..., : self.n_e]
        cross = (e[..., :, None] * t[..., None, :]).reshape(X.shape[:-1] + (self.n_e * self.n_t,))
        return np.concatenate([quad, cross, t], axis=-1)

    def forward(self, X):
        return [self._z(X), self(X)], []

    def jacobian(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 1:
            raise ValueError("jacobian takes one input")
        Jq = super().jacobian(X)
        t, D = self._trig(X)
        e = X[: self.n_e]
        ne, nt, nq = self.n_e, self.n_t, self.n_q
        Jc = np.zeros((ne * nt, self.dim_in))
        Jt = np.zeros((nt, self.dim_in))
        for i in range(ne):
            Jc[i * nt:(i + 1) * nt, i] = t
            Jc[i * nt:(i + 1) * nt, ne: ne + nq] = e[i] * D
        Jt[:, ne: ne + nq] = D
        return np.vstack([Jq, Jc, Jt])

    def to_matrix(self, w):
        """P of the quadratic part alone (the trig weights are left out; see local_matrix)."""
        return super().to_matrix(np.asarray(w)[: self.n_quad])

    def from_matrix(self, P):
        return np.concatenate([super().from_matrix(P), np.zeros(self.dim - self.n_quad)])

    def local_matrix(self, w, X):
        w = np.asarray(w, dtype=float)
        X = np.asarray(X, dtype=float)
        if not self.constant:
            raise ValueError("local_matrix needs the constant feature")
        P = super().to_matrix(w[: self.n_quad])
        t, _ = self._trig(X)
        ne, nt = self.n_e, self.n_t
        b = w[self.n_quad: self.n_quad + ne * nt].reshape(ne, nt) @ t  # the coefficient of e in w^T phi
        d = self.dim_in
        P[:ne, d] += 0.5 * b
        P[d, :ne] += 0.5 * b
        P[d, d] += float(w[self.n_quad + ne * nt:] @ t)
        return P


class ReferenceMLPFeatures(MLPFeatures):
    """An MLP of the reference x_d alone: X_a = [e; x_d] is taken, e is dropped (ActorConfig.inputs =
    'reference').  An actor on these features is a feed-forward map u_hat(x_d) -- what gravity and
    inertia compensation needs at each operating point -- and adds no feedback on e to u0's
    (docs/lifelong-suite.md).  ``jacobian`` is d phi / d X_a with zero columns for e."""

    def __init__(self, dim_in: int, widths, activations, rng: np.random.Generator, init_range=(-0.1, 0.1), input_bias: bool = False):
        if int(dim_in) % 2:
            raise ValueError(f"reference features need X_a = [e; x_d] of even size, got {dim_in}")
        self.n_skip = int(dim_in) // 2
        super().__init__(int(dim_in) - self.n_skip, widths, activations, rng, init_range, input_bias)
        self.dim_in_augmented = int(dim_in)

    def _input(self, X):
        X = np.asarray(X, dtype=float)
        if X.shape[-1] != self.dim_in_augmented:
            raise ValueError(f"network input must have {self.dim_in_augmented} entries, got shape {X.shape}")
        return _checked_input(X[..., self.n_skip:], self.dim_in, self.input_bias)

    def jacobian(self, X):
        J = super().jacobian(X)
        return np.hstack([np.zeros((J.shape[0], self.n_skip)), J])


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
        raise ValueError(f"an RBF grid needs grid >= 1 and low < high, got {grid}, ({low}, {high})")
    axis = np.linspace(low, high, int(grid)) if int(grid) > 1 else np.array([0.5 * (low + high)])
    mesh = np.meshgrid(*([axis] * int(n_q)), indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=-1)


def gaussian_rbf(q, centres, width: float, normalized: bool = True):
    """Gaussian radial basis functions of q and their Jacobian.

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
        raise ValueError(f"RBF width must be > 0, got {width!r}")
    q = np.asarray(q, dtype=float)
    diff = q[..., None, :] - centres  # (..., K, n_q)
    logg = -0.5 * np.sum(diff * diff, axis=-1) / width**2
    dlog = -diff / width**2  # d log g_k / d q
    if not normalized:
        g = np.exp(logg)
        return g, g[..., None] * dlog
    g = np.exp(logg - np.max(logg, axis=-1, keepdims=True))
    phi = g / np.sum(g, axis=-1, keepdims=True)
    mean_dlog = np.sum(phi[..., None] * dlog, axis=-2, keepdims=True)
    return phi, phi[..., None] * (dlog - mean_dlog)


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

    def __init__(self, dim_in: int, grid: int = 5, low: float = -1.0, high: float = 2.0, width: float = 0.5):
        if int(dim_in) % 4:
            raise ValueError(f"RBF reference features need X_a = [e; x_d] with x = [q; q_dot], got dim {dim_in}")
        self.dim_in = int(dim_in)
        self.n_e = self.dim_in // 2
        self.n_q = self.dim_in // 4
        self.centres = rbf_centres(self.n_q, grid, low, high)
        self.width = float(width)
        self.weights: list = []

    @property
    def dim(self) -> int:
        return len(self.centres)

    def _q(self, X):
        return _checked_input(X, self.dim_in, False)[..., self.n_e: self.n_e + self.n_q]

    def __call__(self, X):
        return gaussian_rbf(self._q(X), self.centres, self.width)[0]

    def forward(self, X):
        return [self(X)], []

    def jacobian(self, X):
        """d phi / d X_a, shape (K, dim_in): zero but for the q_d columns."""
        _, D = gaussian_rbf(self._q(X), self.centres, self.width)
        J = np.zeros((self.dim, self.dim_in))
        J[:, self.n_e: self.n_e + self.n_q] = D
        return J


class QuadraticRBFFeatures(QuadraticTrigFeatures):
    """The quadratic monomials of z = [e; x_d; 1] plus a local feed-forward term per region of q_d
    (CriticConfig.features = 'quadratic+rbf'): Gaussian RBFs r_k(q_d) (not normalized, so they are not
    collinear with the constant and linear monomials), appended as e_i r_k (all i, k) and r_k.

    The term linear in e then carries a coefficient b(q_d) = sum_k w_ik r_k(q_d), right at every
    operating point the grid covers (the 45 monomials give an affine b, the trig features a fixed
    cos/sin shape).  Still linear in e, so ``local_matrix`` (inherited) folds them into P at fixed x_d
    and the implicit greedy control (D15) stays exact (an option, D30)."""

    def __init__(self, dim_in: int, constant: bool = True, grid: int = 3, low: float = -1.0, high: float = 2.0,
                 width: float = 0.75):
        super().__init__(dim_in, constant)
        self.centres = rbf_centres(self.n_q, grid, low, high)
        self.width = float(width)
        self.n_t = len(self.centres)

    def _trig(self, X):
        """r(q_d) (..., K) and d r / d q_d (..., K, n_q) (the gate of the local terms)."""
        return gaussian_rbf(X[..., self.n_e: self.n_e + self.n_q], self.centres, self.width, normalized=False)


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
        return RBFReferenceFeatures(dim_in, ac.rbf_grid, ac.rbf_range[0], ac.rbf_range[1], ac.rbf_width)
    net = ReferenceMLPFeatures if ac.inputs == "reference" else MLPFeatures
    return net(dim_in, ac.hidden, ac.activation, rng, ac.init_range, ac.input_bias)
