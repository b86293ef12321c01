"""Frozen configuration dataclasses of the LHL controller (values in presets.py).

Every field that departs from the paper names the deviation (D-number) of docs/deviations.md.
``validate()`` runs at construction: a bad value is a ValueError that names the field.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import typing
from dataclasses import dataclass, field

import numpy as np
from pydantic import ConfigDict, TypeAdapter, ValidationError

from lhl_mujoco.errors import ConfigError

CRITIC_KINDS = ("mlp", "quadratic")
CRITIC_FEATURES = ("quadratic", "quadratic+trig", "quadratic+rbf")  # CriticConfig.features (docs/lifelong-suite.md)
ACTOR_INPUTS = ("augmented", "reference", "rbf")  # ActorConfig.inputs (docs/lifelong-suite.md)
CRITIC_LAWS = ("gradient", "lspe")
HIDDEN_LAWS = ("literal", "normalized", "frozen")
INNER_TD = ("frozen", "recompute")
REPLAY_GATES = ("none", "full-rank")
GREEDY = ("measured", "implicit")
POLICIES = ("replace", "residual")
CONSOLIDATION_FORMS = ("explicit", "proximal")
CLIP_MODES = ("elementwise", "norm")  # ActorConfig.error_clip_mode (D16)


def _choice(obj, name, options):
    v = getattr(obj, name)
    if v not in options:
        raise ValueError(f"{type(obj).__name__}.{name} must be one of {options}, got {v!r}")


def _positive(obj, name, allow_zero=False):
    v = getattr(obj, name)
    ok = isinstance(v, (int, float, np.floating, np.integer)) and np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise ValueError(f"{type(obj).__name__}.{name} must be a finite {'non-negative' if allow_zero else 'positive'} number, got {v!r}")


def _normalize_network_fields(obj):
    """Tuples for the network fields of a frozen config (TOML and JSON give lists); one
    activation name stands for every hidden layer.  Returns the activations."""
    object.__setattr__(obj, "hidden", tuple(int(h) for h in obj.hidden))
    act = (obj.activation,) * len(obj.hidden) if isinstance(obj.activation, str) else tuple(obj.activation)
    object.__setattr__(obj, "activation", act)
    object.__setattr__(obj, "init_range", tuple(obj.init_range))
    object.__setattr__(obj, "output_init_range", tuple(obj.output_init_range))
    return act


def _range(obj, name):
    v = getattr(obj, name)
    if len(v) != 2 or not (np.isfinite(v[0]) and np.isfinite(v[1]) and v[0] <= v[1]):
        raise ValueError(f"{type(obj).__name__}.{name} must be (low, high) with low <= high, got {v!r}")


# ----------------------------------------------------------------------------- type validation
# One validator for every config field (and so for every scenario / sweep / CLI override that
# reaches a config): pydantic in strict mode against the field's type, so a boolean is a boolean
# ("false" is not False), an integer an integer (2.5 and True are not), a float a number.  A bare
# ``tuple`` annotation takes its element type from the field's default ((11, 11): integers,
# (0.0, 1.0): numbers, ("sigmoid",): names, which also accept one name for every layer).
_STRICT = ConfigDict(strict=True)
MAX_LAYER_WIDTH = 4096  # hidden units per layer
MAX_PARAMETERS = 50_000_000  # weights of one network (8 bytes each: 400 MB)


def _plain(v):
    """Lists / arrays to tuples and numpy scalars to Python scalars (TOML and JSON give lists)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_plain(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v))
    return v


def _tuple_type(default):
    elems = tuple(default)
    if elems and all(isinstance(e, str) for e in elems):
        return typing.Union[str, tuple[str, ...]]
    if elems and all(isinstance(e, int) and not isinstance(e, bool) for e in elems):
        return tuple[int, ...]
    if elems:
        return tuple[float, ...]
    return tuple[int, ...]


@functools.cache
def _adapters(cls) -> dict:
    """field name -> (TypeAdapter or the dataclass the field must be, a readable type)."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        t = hints[f.name]
        if dataclasses.is_dataclass(t):
            out[f.name] = (t, t.__name__)
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if t is tuple:
            t = _tuple_type(default)
        words = {bool: "a boolean (true / false)", int: "an integer", float: "a number", str: "a string",
                 tuple[int, ...]: "a list of integers", tuple[float, ...]: "a list of numbers",
                 float | tuple[float, ...]: "a number or a list of numbers (one per joint)"}
        out[f.name] = (TypeAdapter(t, config=_STRICT), words.get(t, "a name or a list of names"))
    return out


def check_types(obj) -> None:
    """Check (strictly) every field of a config dataclass against its type, and store lists as
    tuples; raises ConfigError naming ``Class.field``, the expected type and the value."""
    for name, (adapter, words) in _adapters(type(obj)).items():
        v = getattr(obj, name)
        if isinstance(adapter, type):
            if not isinstance(v, adapter):
                raise ConfigError(f"{type(obj).__name__}.{name} must be a {words} (a table of its keys), got {v!r}")
            continue
        pv = _plain(v)
        try:
            adapter.validate_python(pv)
        except ValidationError as exc:
            err = exc.errors()[0]
            where = "".join(f"[{i}]" for i in err["loc"] if isinstance(i, int))
            raise ConfigError(f"{type(obj).__name__}.{name}{where} must be {words}: {err['msg'].lower()}, got {v!r}") from None
        if pv is not v:
            object.__setattr__(obj, name, pv)


def _check_network_size(obj, inputs: int = 9):
    """Bound the hidden widths and the weight count, with the memory they would take."""
    hidden = tuple(obj.hidden)
    for i, h in enumerate(hidden):
        if not 1 <= h <= MAX_LAYER_WIDTH:
            raise ConfigError(f"{type(obj).__name__}.hidden[{i}] must be in 1..{MAX_LAYER_WIDTH}, got {h!r}")
    widths = (inputs,) + hidden
    params = sum(a * b for a, b in zip(widths, widths[1:])) + widths[-1] * 8
    if params > MAX_PARAMETERS:
        raise ConfigError(f"{type(obj).__name__}.hidden {hidden} has ~{params:.3g} weights (~{params * 8 / 2**30:.1f} GiB with "
                          f"its gradients); at most {MAX_PARAMETERS:.0e}")


def _rbf_fields(obj) -> None:
    """rbf_grid >= 1, rbf_range (low, high) with low < high, rbf_width > 0 (RBF features, round 3)."""
    name = type(obj).__name__
    if int(obj.rbf_grid) != obj.rbf_grid or obj.rbf_grid < 1:
        raise ValueError(f"{name}.rbf_grid must be a positive integer, got {obj.rbf_grid!r}")
    r = obj.rbf_range
    if len(r) != 2 or not (np.isfinite(r[0]) and np.isfinite(r[1]) and r[0] < r[1]):
        raise ValueError(f"{name}.rbf_range must be (low, high) with low < high, got {r!r}")
    if not (np.isfinite(obj.rbf_width) and obj.rbf_width > 0):
        raise ValueError(f"{name}.rbf_width must be a finite number > 0, got {obj.rbf_width!r}")


@dataclass(frozen=True)
class CriticConfig:
    kind: str = "mlp"  # 'mlp': the paper's MNN (34); 'quadratic': linear in weights on monomials of [X_a; 1] (D12)
    # kind 'quadratic' only: 'quadratic' = the 45 monomials; 'quadratic+trig' adds e_i sin/cos(a_j) and sin/cos(a_j),
    # a_j the absolute link angles of q_d, so the feed-forward in the value can follow gravity (docs/lifelong-suite.md)
    features: str = "quadratic"
    hidden: tuple = (11, 11)
    activation: tuple = ("sigmoid", "sigmoid")
    input_bias: bool = False
    init_range: tuple = (0.0, 1.0)  # hidden weights, Sec. IV "critic weights ... within [0, 1]"
    output_init_range: tuple = (0.0, 1.0)
    law: str = "gradient"  # 'gradient': normalised residual gradient (21); 'lspe': least-squares TD (D13)
    alpha_J: float = 0.08
    hidden_law: str = "literal"  # (21) as printed | 'normalized' (D4) | 'frozen' (D10)
    B: float = 0.01  # every entry of B_ci
    k_v: float = 1.0  # never given a value in the paper (D6)
    inner_iterations: int = 0  # L of (23); 0 = time-driven law only
    inner_td: str = "frozen"  # 'frozen': E_TD held within the interval, as printed; 'recompute' (D7)
    replay: bool = True
    replay_capacity: int = 30  # l > number of output neurons
    replay_tolerance: float = 0.05
    replay_gate: str = "none"  # 'full-rank': concurrent term only once rank(Psi) = p (Theorem 1)
    replay_rho: float = 0.999  # forgetting of the LSPE sums (D13)
    lspe_eta: float = 0.5
    lspe_delta: float = 1e-3
    # 'identity': ridge delta * n_eff * I; 'diagonal': delta * diag(S_phiphi) (Marquardt: ridge on
    # standardised features, so small features such as e_i e_j are not swamped; D13)
    lspe_ridge: str = "identity"
    # samples between exact factorisations of the LSPE preconditioner; in between its factor follows
    # the sums by a rank-one update (O(p^2)) and the ridge in it decays by rho per sample (D31).
    # 0 = automatic: the most samples with rho^T >= 1/2 (34 at rho 0.98); 1 = exact every sample
    lspe_refresh: int = 0
    ewc: bool = False  # eqs (31)-(33)
    lambda_w: float = 0.05
    lambda_v: float = 0.05
    ewc_decay: float = 1.0
    # steps between the online rank / sigma_min checks of the replay stack (LAPACK, both backends);
    # the traced values hold in between.  Forced to 1 under replay_gate='full-rank' (the rank gates replay)
    rank_every: int = 100
    # True: the critic (sums and steps) learns only while the probing noise is on; without
    # excitation the least-squares TD problem is ill-posed and a small lspe_delta lets P drift (D13)
    learn_only_with_noise: bool = False
    # features='quadratic+rbf' only: Gaussian RBF gates of q_d on a rbf_grid^n_q lattice over rbf_range
    # (rad, every joint), standard deviation rbf_width rad (D30, docs/lifelong-suite.md round 3)
    rbf_grid: int = 3
    rbf_range: tuple = (-1.0, 2.0)
    rbf_width: float = 0.75

    def __post_init__(self):
        check_types(self)
        act = _normalize_network_fields(self)
        _choice(self, "kind", CRITIC_KINDS)
        _choice(self, "features", CRITIC_FEATURES)
        if self.features != "quadratic" and self.kind != "quadratic":
            raise ValueError("CriticConfig.features other than 'quadratic' needs kind='quadratic'")
        _choice(self, "law", CRITIC_LAWS)
        _choice(self, "hidden_law", HIDDEN_LAWS)
        _choice(self, "inner_td", INNER_TD)
        _choice(self, "replay_gate", REPLAY_GATES)
        _choice(self, "lspe_ridge", ("identity", "diagonal"))
        if self.kind == "mlp" and (len(act) != len(self.hidden) or not self.hidden):
            raise ValueError(f"CriticConfig.activation needs one entry per hidden layer ({len(self.hidden)}), got {act}")
        if self.law == "lspe" and self.kind != "quadratic":
            raise ValueError("CriticConfig.law='lspe' needs kind='quadratic' (a critic linear in its weights)")
        for n in ("alpha_J", "B", "k_v", "lambda_w", "lambda_v", "lspe_delta", "replay_tolerance"):
            _positive(self, n, allow_zero=True)
        _positive(self, "lspe_eta")
        _range(self, "init_range")
        _range(self, "output_init_range")
        if int(self.inner_iterations) != self.inner_iterations or self.inner_iterations < 0:
            raise ValueError(f"CriticConfig.inner_iterations (L) must be an integer >= 0, got {self.inner_iterations!r}")
        if int(self.replay_capacity) != self.replay_capacity or self.replay_capacity < 1:
            raise ValueError(f"CriticConfig.replay_capacity must be a positive integer, got {self.replay_capacity!r}")
        if not 0 <= self.replay_rho < 1:
            raise ValueError(f"CriticConfig.replay_rho must be in [0, 1), got {self.replay_rho!r}")
        if not 0 <= self.ewc_decay <= 1:
            raise ValueError(f"CriticConfig.ewc_decay must be in [0, 1], got {self.ewc_decay!r}")
        if int(self.lspe_refresh) != self.lspe_refresh or not 0 <= self.lspe_refresh <= 10**9:
            raise ConfigError(f"CriticConfig.lspe_refresh must be an integer in 0..1e9 (0: automatic), got {self.lspe_refresh!r}")
        if int(self.rank_every) != self.rank_every or self.rank_every < 1:
            raise ValueError(f"CriticConfig.rank_every must be a positive integer, got {self.rank_every!r}")
        _rbf_fields(self)


ACTOR_KINDS = ("mlp", "affine")


@dataclass(frozen=True)
class ActorConfig:
    kind: str = "mlp"  # 'mlp': the paper's MNN (24)/(36); 'affine': u_hat = W^T [X_a; 1] (D20)
    # kind 'mlp' only: 'augmented' = the MLP of X_a = [e; x_d] (24); 'reference' = of x_d alone, a feed-forward
    # map u_hat(x_d) that adds no feedback on e (docs/lifelong-suite.md)
    inputs: str = "augmented"
    hidden: tuple = (20, 20)
    activation: tuple = ("sigmoid", "sigmoid")
    input_bias: bool = False
    init_range: tuple = (-0.1, 0.1)  # Sec. IV "actor weights ... within [-0.1, 0.1]"
    output_init_range: tuple = (-0.1, 0.1)
    alpha_u: float = 0.02
    hidden_law: str = "literal"  # (29) as printed ('+') | 'normalized' ('-', D5) | 'frozen' (D10)
    B: float = 0.01
    k_v: float = 1.0
    greedy: str = "measured"  # u* of (10) at the measured X_a(k+1) | 'implicit' (D15)
    error_clip: float = float("inf")  # clip of u~ (D16)
    error_clip_mode: str = "elementwise"  # 'elementwise': each component to +-clip | 'norm': |u~| to clip, direction kept (D16)
    learn_window: tuple = ()  # task-local [start, stop) steps in which the actor learns; () = always (D17)
    consolidation: bool = False  # Fisher-weighted consolidation of the actor (extension, D18)
    lambda_a: float = 10.0
    consolidation_decay: float = 1.0
    # 'explicit': penalty gradient alpha_u lambda_a F (W - W*) added to the step (unstable once
    # alpha_u lambda_a lambda_max(F) > 2); 'proximal': the penalty solved implicitly,
    # W+ = (I + alpha_u lambda_a F)^-1 (W_step + alpha_u lambda_a F W*), stable for any lambda_a (D18)
    consolidation_form: str = "explicit"
    # iterate averaging (Polyak-Ruppert, science-notes round 3): -1 = off; else the task-local step
    # from which the actor's output weights are averaged, and at the last step of learn_window W_a is
    # replaced by that average (the kept feed-forward is the mean of a noisy target, not the last iterate)
    average_from: int = -1
    # approximate policy iteration (science-notes round 4): 0 = off (the per-step law (29)); else the
    # task-local steps of learn_window (all steps if ()) are cut into evaluation blocks of pi_block steps;
    # at the start of each block the critic's LSPE sums restart (they then describe one policy) and the
    # critic holds its weights for the first pi_warmup samples; at the last step of the block the actor's
    # output weights move to the batch least-squares fit of (29) over the block's samples,
    # W <- W + pi_beta (W_ls - W), with the greedy targets u*_j (implicit form) recomputed from the stored
    # X_a(k+1), G and u_applied with the block's final critic; pi_ridge: Marquardt ridge toward the current
    # W (times diag of sum phi phi^T); with actor.consolidation the fit adds the Fisher-weighted pull
    # lambda_a n F (W - W*) toward the previous task's W
    pi_block: int = 0
    pi_beta: float = 1.0
    pi_ridge: float = 1e-6
    pi_warmup: int = 0
    # inputs='rbf' only: normalized Gaussian RBFs of q_d on a rbf_grid^n_q lattice over rbf_range (rad,
    # every joint), standard deviation rbf_width rad; hidden / activation unused (D30, docs/lifelong-suite.md round 3)
    rbf_grid: int = 5
    rbf_range: tuple = (-1.0, 2.0)
    rbf_width: float = 0.5
    # with consolidation: True = the actor's Fisher is accumulated only on the steps inside learn_window (the
    # samples the task's weights were fitted on, not the blend from the previous point); False = every step (D18)
    fisher_in_window: bool = False

    def __post_init__(self):
        check_types(self)
        act = _normalize_network_fields(self)
        _choice(self, "consolidation_form", CONSOLIDATION_FORMS)
        _choice(self, "error_clip_mode", CLIP_MODES)
        if self.average_from != -1 and (int(self.average_from) != self.average_from or not self.learn_window
                                        or not self.learn_window[0] <= self.average_from < self.learn_window[1]):
            raise ValueError(f"ActorConfig.average_from must be -1 (off) or a step inside learn_window, got {self.average_from!r}")
        object.__setattr__(self, "learn_window", tuple(int(v) for v in self.learn_window))
        if not self.hidden or len(act) != len(self.hidden):
            raise ValueError(f"ActorConfig.activation needs one entry per hidden layer ({len(self.hidden)}), got {act}")
        _choice(self, "kind", ACTOR_KINDS)
        _choice(self, "inputs", ACTOR_INPUTS)
        if self.inputs != "augmented" and self.kind != "mlp":
            raise ValueError(f"ActorConfig.inputs={self.inputs!r} needs kind='mlp'")
        _rbf_fields(self)
        _choice(self, "hidden_law", HIDDEN_LAWS)
        _choice(self, "greedy", GREEDY)
        for n in ("alpha_u", "B", "k_v", "lambda_a"):
            _positive(self, n, allow_zero=True)
        if not (self.error_clip > 0):
            raise ValueError(f"ActorConfig.error_clip must be > 0 (inf for none), got {self.error_clip!r}")
        if self.learn_window and (len(self.learn_window) != 2 or not 0 <= self.learn_window[0] < self.learn_window[1]):
            raise ValueError(f"ActorConfig.learn_window must be () or (start, stop) with 0 <= start < stop, got {self.learn_window!r}")
        _range(self, "init_range")
        _range(self, "output_init_range")
        if int(self.pi_block) != self.pi_block or self.pi_block < 0 or int(self.pi_warmup) != self.pi_warmup \
                or not 0 <= self.pi_warmup < max(self.pi_block, 1):
            raise ValueError(f"ActorConfig.pi_block must be an integer >= 0 and pi_warmup in [0, pi_block), got {self.pi_block!r}, {self.pi_warmup!r}")
        if not 0 < self.pi_beta <= 1:
            raise ValueError(f"ActorConfig.pi_beta must be in (0, 1], got {self.pi_beta!r}")
        _positive(self, "pi_ridge", allow_zero=True)


@dataclass(frozen=True)
class ControllerConfig:
    name: str = "custom"
    gamma: float = 0.5
    Q: tuple = (1.0, 1.0, 1.0, 1.0)  # diagonal of Q (on e); Qbar is zero on x_d, eq (7)
    R: tuple = (0.01, 0.01)  # diagonal of R
    # u0 = -[diag(kp), diag(kd)] e, Sec. IV: one gain for every joint (the paper's kp I, kd I) or one per joint (D29)
    kp: float | tuple[float, ...] = 100.0
    kd: float | tuple[float, ...] = 20.0
    policy: str = "replace"  # 'replace': u = u_hat once the actor runs; 'residual': u = u0(e) + u_hat (D3)
    u0_steps: int = 200  # 'replace': steps (from the start of the run) on u0 before u_hat takes over
    noise_std: float = float(np.sqrt(0.8))  # probing noise, Sec. IV-A "variance 0.8"
    noise_steps: int = 200  # "for 200 time instants"
    noise_per_task: bool = False  # restart the noise window at every task switch
    critic: CriticConfig = field(default_factory=CriticConfig)
    actor: ActorConfig = field(default_factory=ActorConfig)
    divergence_state: float = 1e3  # |x| above which a run is declared diverged
    divergence_weights: float = 1e8

    def __post_init__(self):
        check_types(self)
        object.__setattr__(self, "Q", tuple(float(v) for v in np.atleast_1d(self.Q)))
        object.__setattr__(self, "R", tuple(float(v) for v in np.atleast_1d(self.R)))
        _choice(self, "policy", POLICIES)
        if not 0 < self.gamma <= 1:
            raise ValueError(f"ControllerConfig.gamma must be in (0, 1], got {self.gamma!r}")
        if any(not (np.isfinite(v) and v >= 0) for v in self.Q):
            raise ValueError(f"ControllerConfig.Q must be a non-negative diagonal, got {self.Q!r}")
        if any(not (np.isfinite(v) and v > 0) for v in self.R):
            raise ValueError(f"ControllerConfig.R must be a positive diagonal (R > 0 in (4)), got {self.R!r}")
        _positive(self, "noise_std", allow_zero=True)
        for n in ("kp", "kd"):
            v = getattr(self, n)
            if isinstance(v, tuple):
                if not v or any(not (math.isfinite(k) and k >= 0) for k in v):
                    raise ConfigError(f"ControllerConfig.{n} must be one finite non-negative number or one per joint, got {v!r}")
                object.__setattr__(self, n, tuple(float(k) for k in v))
            else:
                _positive(self, n, allow_zero=True)
        if isinstance(self.kp, tuple) and isinstance(self.kd, tuple) and len(self.kp) != len(self.kd):
            raise ConfigError(f"ControllerConfig.kp and kd must have one entry per joint each, got {self.kp!r} and {self.kd!r}")
        for n in ("u0_steps", "noise_steps"):
            v = getattr(self, n)
            if int(v) != v or v < 0:
                raise ValueError(f"ControllerConfig.{n} must be an integer >= 0, got {v!r}")
        if self.actor.pi_block and (self.actor.greedy != "implicit" or self.critic.law != "lspe" or self.actor.hidden_law != "frozen"):
            raise ValueError("ActorConfig.pi_block > 0 needs actor.greedy='implicit', critic.law='lspe' and actor.hidden_law='frozen'")
        if self.actor.greedy == "implicit" and self.critic.kind != "quadratic":
            raise ValueError("ActorConfig.greedy='implicit' needs a quadratic critic (CriticConfig.kind='quadratic')")
        # the divergence detection: a NaN or inf threshold would switch it off
        for n in ("divergence_state", "divergence_weights"):
            v = getattr(self, n)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"ControllerConfig.{n} must be a finite positive number, got {v!r}")
        if any(ord(ch) < 32 or ord(ch) == 127 for ch in self.name):
            raise ConfigError(f"ControllerConfig.name contains a control character: {self.name!r}")
        inputs = 2 * len(self.Q) + 1
        for part in (self.critic, self.actor):
            if part.kind == "mlp":
                _check_network_size(part, inputs)
        for n, lim in (("replay_capacity", 100_000), ("inner_iterations", 10_000), ("rank_every", 10**9)):
            if getattr(self.critic, n) > lim:
                raise ConfigError(f"CriticConfig.{n} must be at most {lim}, got {getattr(self.critic, n)!r}")
        if self.actor.pi_block > 10**6:
            raise ConfigError(f"ActorConfig.pi_block must be at most 1000000, got {self.actor.pi_block!r}")

    def replace(self, **changes) -> ControllerConfig:
        """A copy with top-level fields or nested ones ('critic.inner_iterations') changed."""
        top, nested = {}, {"critic": {}, "actor": {}}
        for k, v in changes.items():
            if "." in k:
                head, sub = k.split(".", 1)
                if head not in nested:
                    raise ValueError(f"unknown config section {head!r} in {k!r}")
                valid = {f.name for f in dataclasses.fields(getattr(self, head))}
                if sub not in valid:
                    raise ValueError(f"unknown config key {k!r}; {head} has {sorted(valid)}")
                nested[head][sub] = v
            else:
                valid = {f.name for f in dataclasses.fields(self)}
                if k == "backend":
                    raise ValueError("'backend' is a run option, not a config key: RunSpec(backend=...), --backend, "
                                     "or lhl_mujoco.backends.attach(controller, name)")
                if k not in valid:
                    raise ValueError(f"unknown config key {k!r}; expected one of {sorted(valid)}")
                top[k] = v
        for head, sub in nested.items():
            if sub:
                top[head] = dataclasses.replace(top.get(head, getattr(self, head)), **sub)
        return dataclasses.replace(self, **top)

    def to_dict(self) -> dict:
        def conv(v):
            if isinstance(v, float) and not np.isfinite(v):
                return str(v)
            if isinstance(v, tuple):
                return [conv(x) for x in v]
            if isinstance(v, dict):
                return {k: conv(x) for k, x in v.items()}
            return v

        return conv(dataclasses.asdict(self))

    @staticmethod
    def from_dict(d: dict) -> ControllerConfig:
        def num(v):
            return float(v) if isinstance(v, str) and v in ("inf", "-inf", "nan") else v

        d = dict(d)
        d.pop("backend", None)  # saved before the backend became a run option (RunSpec.backend)
        critic = CriticConfig(**{k: num(v) for k, v in d.pop("critic", {}).items()})
        actor = ActorConfig(**{k: num(v) for k, v in d.pop("actor", {}).items()})
        return ControllerConfig(critic=critic, actor=actor, **{k: num(v) for k, v in d.items()})

    def pretty(self) -> str:
        lines = [f"preset {self.name}"]
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                lines.append(f"  {f.name}:")
                lines += [f"    {g.name} = {getattr(v, g.name)!r}" for g in dataclasses.fields(v)]
            elif f.name != "name":
                lines.append(f"  {f.name} = {v!r}")
        return "\n".join(lines)
