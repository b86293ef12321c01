"""The controller's configuration: three frozen, strictly validated models (values in presets.py).

:class:`ControllerConfig` holds the problem (gamma, Q, R), u0, the probing noise and the two
networks' :class:`CriticConfig` and :class:`ActorConfig`.  Each is a frozen pydantic dataclass:

* strict types: a boolean is a boolean (``"false"`` is not False), an integer an integer (2.5 and
  True are not), a choice one of its ``Literal`` names; lists (TOML, JSON) become tuples;
* bounds on every number (``Field``), finite unless infinity means "off" (``actor.error_clip``);
* ``extra="forbid"``: an unknown key is refused, with the closest valid one suggested;
* one model validator per class for the rules that tie fields together.

Every refusal is a :class:`~lhl_mujoco.errors.ConfigError` of one line that names
``Class.field`` (the scenario and sweep files reach the same models, so their errors read the
same).  Every field that departs from the paper names the deviation (D-number) of
docs/deviations.md in its description.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import typing
from collections.abc import Mapping
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic.dataclasses import dataclass

from lhl_mujoco.errors import ConfigError

__all__ = ["CriticConfig", "ActorConfig", "ControllerConfig", "config_keys", "did_you_mean"]

CriticKind = Literal["mlp", "quadratic"]
CriticFeatures = Literal["quadratic", "quadratic+trig", "quadratic+rbf"]
CriticLaw = Literal["gradient", "lspe"]
HiddenLaw = Literal["literal", "normalized", "frozen"]
InnerTD = Literal["frozen", "recompute"]
ReplayGate = Literal["none", "full-rank"]
LspeRidge = Literal["identity", "diagonal"]
Activation = Literal["sigmoid", "tanh", "linear", "square"]
ActorKind = Literal["mlp", "affine"]
ActorInputs = Literal["augmented", "reference", "rbf"]
Greedy = Literal["measured", "implicit"]
ClipMode = Literal["elementwise", "norm"]
ClipOn = Literal["error", "step"]
ConsolidationForm = Literal["explicit", "proximal"]
Policy = Literal["replace", "residual"]
EeBlock = Literal["learned", "u0"]
ActorTarget = Literal["greedy", "greedy-at-zero-error", "observed-drift"]

# the choices as tuples, for messages and for code that lists them
CRITIC_KINDS, CRITIC_FEATURES, CRITIC_LAWS = typing.get_args(CriticKind), typing.get_args(CriticFeatures), typing.get_args(CriticLaw)
HIDDEN_LAWS, INNER_TD, REPLAY_GATES = typing.get_args(HiddenLaw), typing.get_args(InnerTD), typing.get_args(ReplayGate)
ACTOR_KINDS, ACTOR_INPUTS, GREEDY = typing.get_args(ActorKind), typing.get_args(ActorInputs), typing.get_args(Greedy)
CLIP_MODES, CONSOLIDATION_FORMS, POLICIES = typing.get_args(ClipMode), typing.get_args(ConsolidationForm), typing.get_args(Policy)
EE_BLOCKS, ACTOR_TARGETS = typing.get_args(EeBlock), typing.get_args(ActorTarget)

MAX_LAYER_WIDTH = 4096  # hidden units per layer
MAX_PARAMETERS = 50_000_000  # weights of one network (8 bytes each: 400 MB)

Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
Count = Annotated[int, Field(ge=0)]
Width = Annotated[int, Field(ge=1, le=MAX_LAYER_WIDTH)]
Interval = tuple[Finite, Finite]
Gains = Union[NonNegative, tuple[NonNegative, ...]]

_STRICT = ConfigDict(extra="forbid", strict=True)


def did_you_mean(word: str, options) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``options`` to ``word``, or ``""``.

    Parameters
    ----------
    word : str
        What the user wrote.
    options : iterable of str
        The valid names.

    Returns
    -------
    str
        The suggestion, ready to append to a message.
    """
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _plain(v):
    """Lists and arrays to tuples, numpy scalars to Python scalars (TOML and JSON give lists)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_plain(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v))
    return v


#: the words for a field whose type is a union (pydantic reports one error per member)
_UNION_WORDS = {
    "kp": "must be one finite non-negative number or one per joint",
    "kd": "must be one finite non-negative number or one per joint",
    "learn_window": "must be () or (start, stop) with 0 <= start < stop",
}
_WORDS = {
    "bool_type": "must be a boolean (true / false)",
    "int_type": "must be an integer",
    "float_type": "must be a number",
    "string_type": "must be a string",
    "tuple_type": "must be a list",
    "finite_number": "must be finite",
    "dataclass_exact_type": "must be a table of its keys",
}


def _message(cls_name: str, exc: ValidationError) -> str:
    """One line for the first error of a validation: ``Class.field[i] must be ..., got value``."""
    err = exc.errors()[0]
    kind, ctx, loc = err["type"], err.get("ctx") or {}, err["loc"]
    key = ""
    for part in loc:
        if isinstance(part, str) and ("[" in part or "-" in part):
            continue  # a union member's tag
        key += f"[{part}]" if isinstance(part, int) else ("." if key else "") + str(part)
    if kind == "unexpected_keyword_argument":
        fields = [f.name for f in dataclasses.fields(_CLASSES[cls_name])]
        return f"unknown key {cls_name}.{key}" + (did_you_mean(key, fields) or f"; {cls_name} has {', '.join(fields)}")
    field = str(loc[0]) if loc else ""
    if field in _UNION_WORDS and len(exc.errors()) > 1:
        return f"{cls_name}.{field} {_UNION_WORDS[field]}, got {err.get('input')!r}"
    if kind in ("value_error", "assertion_error") or not key:
        msg = str(ctx.get("error") or err["msg"])
        return msg.removeprefix("Value error, ")
    what = _WORDS.get(kind)
    if kind == "literal_error":
        what = f"must be one of {ctx.get('expected')}"
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        what = f"must be {op} {next(iter(ctx.values()))}"
    elif what is None:
        what = err["msg"][0].lower() + err["msg"][1:]
    got = err.get("input")
    return f"{cls_name}.{key} {what}, got {got!r}"


def _config(cls):
    """Finish a config class: a pydantic dataclass (frozen, strict, no extra keys) whose refusals
    are one-line ConfigErrors naming ``Class.field``."""
    cls = dataclass(frozen=True, config=_STRICT)(cls)
    init = cls.__init__

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        try:
            init(self, *args, **kwargs)
        except ValidationError as exc:
            raise ConfigError(_message(cls.__name__, exc)) from None

    cls.__init__ = __init__
    _CLASSES[cls.__name__] = cls
    return cls


_CLASSES: dict = {}


def _check_network(name: str, hidden, activation, inputs: int) -> None:
    if not hidden:
        raise ConfigError(f"{name}.hidden needs at least one layer")
    if len(activation) != len(hidden):
        raise ConfigError(f"{name}.activation needs one entry per hidden layer ({len(hidden)}), got {activation}")
    widths = (inputs,) + tuple(hidden)
    params = sum(a * b for a, b in zip(widths, widths[1:])) + widths[-1] * 8
    if params > MAX_PARAMETERS:
        raise ConfigError(f"{name}.hidden {tuple(hidden)} has ~{params:.3g} weights (~{params * 8 / 2**30:.1f} GiB with "
                         f"its gradients); at most {MAX_PARAMETERS:.0e}")


def _ordered(name: str, field: str, v, strict: bool = False) -> None:
    if v[0] > v[1] or (strict and v[0] == v[1]):
        raise ConfigError(f"{name}.{field} must be (low, high) with low {'<' if strict else '<='} high, got {v!r}")


class _Normalise:
    """Shared before-validators: lists to tuples; one activation name for every hidden layer."""

    @field_validator("*", mode="before")
    @classmethod
    def _as_plain(cls, v):
        return _plain(v)

    @field_validator("activation", mode="before", check_fields=False)
    @classmethod
    def _one_per_layer(cls, v, info: ValidationInfo):
        if isinstance(v, str):
            return (v,) * max(1, len(info.data.get("hidden", ()) or ()))
        return v


@_config
class CriticConfig(_Normalise):
    """The critic J_hat(X_a) = w_c^T phi_c(X_a), eqs (13)/(34), and its learning laws.

    Parameters
    ----------
    kind : {'mlp', 'quadratic'}
        'mlp': the paper's multilayer network (34); 'quadratic': linear in its weights on the
        monomials of [X_a; 1] (D12).
    features : {'quadratic', 'quadratic+trig', 'quadratic+rbf'}
        kind 'quadratic' only: the 45 monomials; + e_i sin/cos and sin/cos of the absolute link
        angles of q_d; or + Gaussian RBF gates of q_d (D30, docs/lifelong-suite.md).
    hidden : tuple of int
        Hidden-layer widths of the MLP (1-4096 each).
    activation : str or tuple of str
        One of 'sigmoid', 'tanh', 'linear', 'square' per hidden layer (one name: every layer).
    input_bias : bool
        Append a constant 1 to the MLP's input (the paper prints none).
    init_range, output_init_range : (float, float)
        Uniform ranges of the hidden and output weights (Sec. IV: [0, 1]).
    law : {'gradient', 'lspe'}
        'gradient': the normalised residual-gradient law (21); 'lspe': least-squares TD (D13).
    alpha_J : float
        Learning rate of (21), >= 0.
    hidden_law : {'literal', 'normalized', 'frozen'}
        The hidden-layer law: (21) as printed, normalised (D4), or frozen (D10).
    B, k_v : float
        Every entry of B_ci, and the gain k_v the paper never gives a value (D6); >= 0.
    inner_iterations : int
        L of (23): inner iterations per sample (0-10000; 0 = the time-driven law only).
    inner_td : {'frozen', 'recompute'}
        E_TD held within the interval as printed, or recomputed each inner step (D7).
    replay : bool
        Concurrent-learning replay (19)-(22).
    replay_capacity : int
        Samples l in the replay stack (1-100000; l > number of output neurons).
    replay_tolerance : float
        Relative residual above which a sample enters the stack (22), >= 0.
    replay_gate : {'none', 'full-rank'}
        'full-rank': the concurrent term only once rank(Psi) = p (Theorem 1).
    replay_rho : float
        Forgetting factor of the LSPE sums (D13), in [0, 1).
    lspe_eta : float
        LSPE step, > 0 (D13).
    lspe_delta : float
        LSPE ridge, >= 0 (D13).
    lspe_ridge : {'identity', 'diagonal'}
        Ridge delta n_eff I, or delta diag(S_phiphi) (Marquardt, on standardised features; D13).
    lspe_tolerance : float
        How far the regulariser (ridge, consolidation term) inside the LSPE preconditioner's factor
        may drift from its exact value, as a factor tau: the factor follows the sums by rank-one
        updates, O(p^2) per sample, and is refactored exactly (with sqrt(tau) times the exact
        regulariser) whenever the one inside it falls below 1/sqrt(tau) of the exact (D32).
        0: automatic, max(1.21, rho^(-p/20)) (within 10 % up to p ~ 90); 1: the exact factor every
        sample; otherwise >= 1.
    ewc : bool
        Online EWC of the critic, eqs (31)-(33).
    lambda_w, lambda_v : float
        EWC strengths of the output and hidden weights, >= 0.
    ewc_decay : float
        Online-EWC decay of the running Fisher, in [0, 1].
    rank_every : int
        Steps between the rank / sigma_min checks of the replay stack (forced to 1 under
        replay_gate 'full-rank').
    learn_only_with_noise : bool
        The critic learns only while the probing noise is on (D13).
    rbf_grid, rbf_range, rbf_width : int, (float, float), float
        features 'quadratic+rbf' only: a rbf_grid^n_q lattice of Gaussian gates over rbf_range
        (rad, every joint) with standard deviation rbf_width rad (D30).
    ee_block : {'learned', 'u0'}
        The weights of the e-e monomials of a quadratic critic: fitted by the law ('learned', the
        paper), or pinned at every critic update to the value of u0's closed loop on the sampled
        double integrator with the known g(x), P_ee = dlyap(sqrt(gamma) (A_kin - g(x) K0)^T,
        Q + K0^T R K0), A_kin = [[I, dt I], [0, I]], the LSPE fitting the other features with the
        pinned part moved into its target (D33; needs law 'lspe' and policy 'residual').
    """

    kind: CriticKind = "mlp"
    features: CriticFeatures = "quadratic"
    hidden: tuple[Width, ...] = (11, 11)
    activation: tuple[Activation, ...] = ("sigmoid", "sigmoid")
    input_bias: bool = False
    init_range: Interval = (0.0, 1.0)
    output_init_range: Interval = (0.0, 1.0)
    law: CriticLaw = "gradient"
    alpha_J: NonNegative = 0.08
    hidden_law: HiddenLaw = "literal"
    B: NonNegative = 0.01
    k_v: NonNegative = 1.0
    inner_iterations: Annotated[int, Field(ge=0, le=10_000)] = 0
    inner_td: InnerTD = "frozen"
    replay: bool = True
    replay_capacity: Annotated[int, Field(ge=1, le=100_000)] = 30
    replay_tolerance: NonNegative = 0.05
    replay_gate: ReplayGate = "none"
    replay_rho: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.999
    lspe_eta: Positive = 0.5
    lspe_delta: NonNegative = 1e-3
    lspe_ridge: LspeRidge = "identity"
    lspe_tolerance: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.0
    ewc: bool = False
    lambda_w: NonNegative = 0.05
    lambda_v: NonNegative = 0.05
    ewc_decay: Fraction = 1.0
    rank_every: Annotated[int, Field(ge=1, le=10**9)] = 100
    learn_only_with_noise: bool = False
    rbf_grid: Annotated[int, Field(ge=1)] = 3
    rbf_range: Interval = (-1.0, 2.0)
    rbf_width: Positive = 0.75
    ee_block: EeBlock = "learned"

    @model_validator(mode="after")
    def _rules(self):
        n = "CriticConfig"
        _ordered(n, "init_range", self.init_range)
        _ordered(n, "output_init_range", self.output_init_range)
        _ordered(n, "rbf_range", self.rbf_range, strict=True)
        if self.features != "quadratic" and self.kind != "quadratic":
            raise ValueError("CriticConfig.features other than 'quadratic' needs kind='quadratic'")
        if self.law == "lspe" and self.kind != "quadratic":
            raise ValueError("CriticConfig.law='lspe' needs kind='quadratic' (a critic linear in its weights)")
        if self.ee_block != "learned" and self.law != "lspe":
            raise ValueError(f"CriticConfig.ee_block={self.ee_block!r} needs law='lspe' (and kind='quadratic')")
        if 0 < self.lspe_tolerance < 1:
            raise ValueError(f"CriticConfig.lspe_tolerance must be 0 (automatic) or >= 1, got {self.lspe_tolerance!r}")
        if self.kind == "mlp":
            _check_network(n, self.hidden, self.activation, 9)
        return self


@_config
class ActorConfig(_Normalise):
    """The actor u_hat(X_a) = W_a^T phi_a(X_a), eqs (24)/(36), and its law (25)/(29).

    Parameters
    ----------
    kind : {'mlp', 'affine'}
        'mlp': the paper's multilayer network (24)/(36); 'affine': u_hat = W^T [X_a; 1] (D20).
    inputs : {'augmented', 'reference', 'rbf'}
        kind 'mlp' only: the MLP of X_a = [e; x_d] (24); of x_d alone (a feed-forward map); or
        normalised Gaussian RBFs of q_d (D30, docs/lifelong-suite.md).
    hidden, activation, input_bias, init_range, output_init_range
        As in :class:`CriticConfig` (Sec. IV: weights within [-0.1, 0.1]).
    alpha_u : float
        Learning rate of (29), >= 0.
    hidden_law : {'literal', 'normalized', 'frozen'}
        (29) as printed ('+'), normalised ('-', D5), or frozen (D10).
    B, k_v : float
        As in :class:`CriticConfig`.
    greedy : {'measured', 'implicit'}
        u* of (10) at the measured X_a(k+1), or its implicit form with the known g (D15).
    error_clip : float
        Clip of u~ (D16), > 0; ``inf`` for none.
    error_clip_mode : {'elementwise', 'norm'}
        Each component to +-clip, or |u~| to clip with its direction kept (D16).
    error_clip_on : {'error', 'step'}
        What the clip caps when the actor's consolidation (D18) adds a step: u~ alone, the penalty
        added after ('error', D16), or the sum of (29) with the unclipped u~ and the consolidation
        step, capped to what (29) with u~ at the clip would move ('step', D37), so the penalty cannot
        out-pull a clipped data term. Without a consolidation step the two are the same law.
    window_solve : bool
        With the actor's consolidation active (D18, from the task after the first): at the window's
        last step W_a is set to the anchored law's fixed point over the window's samples,
        (sum w phi phi^T / N + lambda_a F_a) W = sum w phi t^T / N + lambda_a F_a W*, w = 1 / (phi^T phi + 1),
        t the step's target for u_hat (D37); the window's sums are not checkpointed. Default off.
    learn_window : tuple
        Task-local [start, stop) steps in which the actor learns; () = always (D17).
    consolidation : bool
        Fisher-weighted consolidation of the actor (extension, D18).
    lambda_a : float
        Its strength, >= 0.
    consolidation_decay : float
        Online decay of the actor's running Fisher, in [0, 1].
    consolidation_form : {'explicit', 'proximal'}
        The penalty gradient added to the step (unstable once alpha_u lambda_a lambda_max(F) > 2),
        or solved implicitly, stable for any lambda_a (D18).
    average_from : int
        Iterate averaging: -1 = off; else the task-local step inside learn_window from which W_a is
        averaged, replaced by the average at the window's last step (science-notes round 3).
    average_last : float
        Iterate averaging relative to the window: 0 = off; else the last fraction of learn_window over
        which W_a is averaged (0.25 = its last quarter; the start is stop - round(average_last (stop -
        start))), so that moving learn_window moves the average with it. Exclusive with average_from.
    pi_block, pi_beta, pi_ridge, pi_warmup : int, float, float, int
        Approximate policy iteration (science-notes round 4): 0 = off; else evaluation blocks of
        pi_block steps, after each a damped (pi_beta in (0, 1]) batch fit of (29) with a Marquardt
        ridge pi_ridge >= 0; the critic holds its weights for the first pi_warmup steps of a block.
    rbf_grid, rbf_range, rbf_width : int, (float, float), float
        inputs 'rbf' only: the lattice, its range (rad) and the Gaussians' width (D30).
    velocity_features : tuple
        inputs 'rbf' only: () = off (the RBFs of q_d alone); (v0, scale) = append
        scale tanh(qd_d_j / v0) and scale qd_d_j (qd_d the reference velocity, rad/s; v0 > 0 rad/s,
        scale > 0) for every joint to the RBF features, so the output layer can carry a torque
        with the sign of the velocity (dry friction) and one proportional to it (D39).
    fisher_in_window : bool
        With consolidation: the actor's Fisher only from the steps inside learn_window (D18).
    rehearsal, rehearsal_memory, rehearsal_tasks : int
        Rehearsal (core/rehearsal.py, D31): 0 = off; else at each actor step that many samples of
        earlier tasks are replayed through (29) toward the actor's own output when that task was
        left; the memory keeps rehearsal_memory states (reservoir-sampled from each task's learning
        window) of each of the last rehearsal_tasks tasks.
    target : {'greedy', 'greedy-at-zero-error', 'observed-drift'}
        What u~ of (25) compares: the policy u0(e) + u_hat(X_a) with the critic's greedy control at
        X_a(k+1) ('greedy', the paper), or u_hat(X_a) with the greedy control at the transition
        whose error is zero, X_a(k+1) - [A_kin e(k); 0] (A_kin as in ``CriticConfig.ee_block``), so
        the critic's own gain on e leaves the target (D33), or u_hat(X_a) with the torque that the
        measured transition and the known g ask for, u(k) - g^+ (e(k+1) - A_kin e(k))
        ('observed-drift', D34: the feed-forward is learned from the observed f, the critic does
        not enter the actor's target). Both but 'greedy' need policy 'residual'.
    """

    kind: ActorKind = "mlp"
    inputs: ActorInputs = "augmented"
    hidden: tuple[Width, ...] = (20, 20)
    activation: tuple[Activation, ...] = ("sigmoid", "sigmoid")
    input_bias: bool = False
    init_range: Interval = (-0.1, 0.1)
    output_init_range: Interval = (-0.1, 0.1)
    alpha_u: NonNegative = 0.02
    hidden_law: HiddenLaw = "literal"
    B: NonNegative = 0.01
    k_v: NonNegative = 1.0
    greedy: Greedy = "measured"
    error_clip: Annotated[float, Field(gt=0)] = math.inf
    error_clip_mode: ClipMode = "elementwise"
    error_clip_on: ClipOn = "error"
    window_solve: bool = False
    learn_window: Union[tuple[()], tuple[Count, Count]] = ()
    consolidation: bool = False
    lambda_a: NonNegative = 10.0
    consolidation_decay: Fraction = 1.0
    consolidation_form: ConsolidationForm = "explicit"
    average_from: Annotated[int, Field(ge=-1)] = -1
    average_last: Fraction = 0.0
    pi_block: Annotated[int, Field(ge=0, le=10**6)] = 0
    pi_beta: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 1.0
    pi_ridge: NonNegative = 1e-6
    pi_warmup: Count = 0
    rbf_grid: Annotated[int, Field(ge=1)] = 5
    rbf_range: Interval = (-1.0, 2.0)
    rbf_width: Positive = 0.5
    velocity_features: Union[tuple[()], tuple[Positive, Positive]] = ()  # D39
    fisher_in_window: bool = False
    rehearsal: Annotated[int, Field(ge=0, le=100_000)] = 0
    rehearsal_memory: Annotated[int, Field(ge=1, le=100_000)] = 200
    rehearsal_tasks: Annotated[int, Field(ge=1, le=100_000)] = 1
    target: ActorTarget = "greedy"

    @model_validator(mode="after")
    def _rules(self):
        n = "ActorConfig"
        _ordered(n, "init_range", self.init_range)
        _ordered(n, "output_init_range", self.output_init_range)
        _ordered(n, "rbf_range", self.rbf_range, strict=True)
        if math.isnan(self.error_clip):
            raise ValueError(f"ActorConfig.error_clip must be > 0 (inf for none), got {self.error_clip!r}")
        if self.learn_window and not self.learn_window[0] < self.learn_window[1]:
            raise ValueError(f"ActorConfig.learn_window must be () or (start, stop) with 0 <= start < stop, got {self.learn_window!r}")
        if self.average_from != -1 and (not self.learn_window or not self.learn_window[0] <= self.average_from < self.learn_window[1]):
            raise ValueError(f"ActorConfig.average_from must be -1 (off) or a step inside learn_window, got {self.average_from!r}")
        if self.average_last > 0:
            if self.average_from != -1:
                raise ValueError(f"ActorConfig.average_last needs average_from -1 (one of the two), got average_from {self.average_from!r}")
            if not self.learn_window or round(self.average_last * (self.learn_window[1] - self.learn_window[0])) < 1:
                raise ValueError(f"ActorConfig.average_last must cover at least one step of learn_window, got {self.average_last!r} "
                                 f"with learn_window {self.learn_window!r}")
        if self.velocity_features and self.inputs != "rbf":
            raise ValueError(f"ActorConfig.velocity_features needs inputs='rbf', got inputs={self.inputs!r}")
        if self.inputs != "augmented" and self.kind != "mlp":
            raise ValueError(f"ActorConfig.inputs={self.inputs!r} needs kind='mlp'")
        if not self.pi_warmup < max(self.pi_block, 1):
            raise ValueError(f"ActorConfig.pi_warmup must be in [0, pi_block), got {self.pi_warmup!r} with pi_block {self.pi_block!r}")
        if self.kind == "mlp":
            _check_network(n, self.hidden, self.activation, 9)
        return self

    @property
    def average_start(self) -> int:
        """The task-local step from which the actor's iterates are averaged: ``average_from``, or the
        start that ``average_last`` gives inside ``learn_window``; -1 when neither is set.

        Returns
        -------
        int
        """
        if self.average_from >= 0:
            return self.average_from
        if self.average_last > 0:
            start, stop = self.learn_window
            return stop - round(self.average_last * (stop - start))
        return -1


@_config
class ControllerConfig(_Normalise):
    """One complete configuration of the LHL controller (a preset, or a preset with overrides).

    Parameters
    ----------
    name : str
        The preset's name (no control characters).
    gamma : float
        Discount factor of the cost (7), in (0, 1].
    Q : tuple of float
        Diagonal of Q on e (Qbar is zero on x_d, eq (7)); >= 0, one entry per state.
    R : tuple of float
        Diagonal of R, > 0 (R > 0 in (4)), one entry per input.
    kp, kd : float or tuple of float
        u0 = -[diag(kp), diag(kd)] e (Sec. IV): one gain for every joint or one per joint (D29).
    policy : {'replace', 'residual'}
        u = u_hat once the actor runs, or u = u0(e) + u_hat (D3).
    u0_steps : int
        'replace': steps (from the start of the run) on u0 before u_hat takes over.
    noise_std : float
        Probing-noise standard deviation, N m (Sec. IV-A: variance 0.8).
    noise_steps : int
        Steps with probing noise (Sec. IV-A: 200).
    noise_per_task : bool
        Restart the noise window at every task switch.
    critic : CriticConfig
        The critic (a table of its keys in a file; ``replace(critic={...})`` in code).
    actor : ActorConfig
        The actor.
    divergence_state : float
        |x| above which a run is declared diverged, finite > 0.
    divergence_weights : float
        |w| above which the learning is declared diverged, finite > 0.
    switch_detect : {'given', 'reference', 'td'}
        Who decides when a task ends (core/switching.py, D31): 'given' = the schedule tells
        task_switch() (an oracle); 'reference' = a change of the reference generator, detected from
        x_d; 'td' = a surge of the TD error.  With a detector, task_switch() (consolidation, the
        task-local noise and learning windows) runs at the detected switches.
    switch_threshold : float
        The detector's alarm ratio, > 1; 0 = its own default.
    switch_holdoff : int
        Steps after the run's start and after each alarm in which no alarm is raised, >= 1.
    """

    name: str = "custom"
    gamma: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 0.5
    Q: tuple[NonNegative, ...] = (1.0, 1.0, 1.0, 1.0)
    R: tuple[Positive, ...] = (0.01, 0.01)
    kp: Gains = 100.0
    kd: Gains = 20.0
    policy: Policy = "replace"
    u0_steps: Count = 200
    noise_std: NonNegative = float(np.sqrt(0.8))
    noise_steps: Count = 200
    noise_per_task: bool = False
    critic: CriticConfig = dataclasses.field(default_factory=CriticConfig)
    actor: ActorConfig = dataclasses.field(default_factory=ActorConfig)
    divergence_state: Positive = 1e3
    divergence_weights: Positive = 1e8
    switch_detect: Literal["given", "reference", "td"] = "given"
    switch_threshold: NonNegative = 0.0
    switch_holdoff: Annotated[int, Field(ge=1, le=10**7)] = 500

    @field_validator("Q", "R", mode="before")
    @classmethod
    def _diagonal(cls, v):
        return (v,) if isinstance(v, (int, float)) and not isinstance(v, bool) else v

    @field_validator("critic", "actor", mode="before")
    @classmethod
    def _section(cls, v, info: ValidationInfo):
        if isinstance(v, Mapping):
            return (CriticConfig if info.field_name == "critic" else ActorConfig)(**v)
        return v

    @model_validator(mode="after")
    def _rules(self):
        if any(ord(ch) < 32 or ord(ch) == 127 for ch in self.name):
            raise ValueError(f"ControllerConfig.name contains a control character: {self.name!r}")
        if not self.Q:
            raise ValueError("ControllerConfig.Q needs one entry per state")
        if not self.R:
            raise ValueError("ControllerConfig.R needs one entry per input")
        if isinstance(self.kp, tuple) and isinstance(self.kd, tuple) and len(self.kp) != len(self.kd):
            raise ValueError(f"ControllerConfig.kp and kd must have one entry per joint each, got {self.kp!r} and {self.kd!r}")
        for n in ("kp", "kd"):
            if getattr(self, n) == ():
                raise ValueError(f"ControllerConfig.{n} must be one finite non-negative number or one per joint, got ()")
        ac, cc = self.actor, self.critic
        if ac.pi_block and (ac.greedy != "implicit" or cc.law != "lspe" or ac.hidden_law != "frozen"):
            raise ValueError("ActorConfig.pi_block > 0 needs actor.greedy='implicit', critic.law='lspe' and actor.hidden_law='frozen'")
        if ac.greedy == "implicit" and cc.kind != "quadratic":
            raise ValueError("ActorConfig.greedy='implicit' needs a quadratic critic (CriticConfig.kind='quadratic')")
        if cc.ee_block != "learned" and self.policy != "residual":
            raise ValueError(f"CriticConfig.ee_block={cc.ee_block!r} needs policy='residual' (the pinned block is u0's value)")
        if ac.target != "greedy" and self.policy != "residual":
            raise ValueError(f"ActorConfig.target={ac.target!r} needs policy='residual' (u_hat is the feed-forward beside u0)")
        if 0 < self.switch_threshold <= 1:
            raise ValueError(f"ControllerConfig.switch_threshold must be 0 (the detector's default) or > 1, got {self.switch_threshold!r}")
        inputs = 2 * len(self.Q) + 1
        for part, name in ((cc, "CriticConfig"), (ac, "ActorConfig")):
            if part.kind == "mlp":
                _check_network(name, part.hidden, part.activation, inputs)
        return self

    def replace(self, **changes) -> ControllerConfig:
        """A validated copy with some fields changed.

        Parameters
        ----------
        **changes
            Top-level fields (``gamma=0.9``), whole sections as mappings of their keys
            (``critic={"inner_iterations": 3}``, merged into the current section) or dotted keys
            (``**{"critic.inner_iterations": 3}``).

        Returns
        -------
        ControllerConfig
            The new configuration (this one is frozen).

        Raises
        ------
        ConfigError
            An unknown key (with the closest valid one) or an invalid value, naming it.
        """
        top: dict = {}
        nested: dict = {"critic": {}, "actor": {}}
        for k, v in changes.items():
            if k == "backend":
                raise ConfigError("'backend' is a run option, not a config key: RunSpec(backend=...), --backend, "
                                  "or lhl_mujoco.backends.attach(controller, name)")
            if k in nested and isinstance(v, Mapping):
                for sub, val in v.items():
                    nested[k][_known(f"{k}.{sub}").split(".", 1)[1]] = val
            elif "." in k:
                head, sub = _known(k).split(".", 1)
                nested[head][sub] = v
            else:
                top[_known(k)] = v
        for head, sub in nested.items():
            if sub:
                top[head] = dataclasses.replace(top.get(head, getattr(self, head)), **sub)
        return dataclasses.replace(self, **top)

    def to_dict(self) -> dict:
        """The configuration as JSON-ready nested dicts (lists for tuples, ``"inf"`` for infinity)."""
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
    def from_dict(d: Mapping) -> ControllerConfig:
        """The inverse of :meth:`to_dict` (also reads files written before ``backend`` became a run option).

        Parameters
        ----------
        d : mapping
            As :meth:`to_dict` writes it.

        Returns
        -------
        ControllerConfig
        """
        def num(v):
            return float(v) if isinstance(v, str) and v in ("inf", "-inf", "nan") else v

        d = dict(d)
        d.pop("backend", None)
        critic = CriticConfig(**{k: num(v) for k, v in dict(d.pop("critic", {})).items()})
        actor = ActorConfig(**{k: num(v) for k, v in dict(d.pop("actor", {})).items()})
        return ControllerConfig(critic=critic, actor=actor, **{k: num(v) for k, v in d.items()})

    def pretty(self) -> str:
        """Every field, one per line, sections indented (what ``lhl-mujoco presets NAME`` prints)."""
        lines = [f"preset {self.name}"]
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                lines.append(f"  {f.name}:")
                lines += [f"    {g.name} = {getattr(v, g.name)!r}" for g in dataclasses.fields(v)]
            elif f.name != "name":
                lines.append(f"  {f.name} = {v!r}")
        return "\n".join(lines)


def config_keys() -> list[str]:
    """Every key a configuration has, top-level and dotted (``critic.inner_iterations``).

    Returns
    -------
    list of str
        In field order; the sections themselves (``critic``, ``actor``) are not listed.
    """
    out = []
    for f in dataclasses.fields(ControllerConfig):
        if f.name in ("critic", "actor"):
            cls = CriticConfig if f.name == "critic" else ActorConfig
            out += [f"{f.name}.{g.name}" for g in dataclasses.fields(cls)]
        else:
            out.append(f.name)
    return out


def _known(key: str) -> str:
    """``key`` if it is a configuration key (top-level or dotted), else a ConfigError suggesting one."""
    keys = config_keys()
    if key in keys:
        return key
    head = key.split(".", 1)[0]
    if "." in key and head not in ("critic", "actor"):
        raise ConfigError(f"unknown config section {head!r} in {key!r}; the sections are 'critic' and 'actor'"
                          + did_you_mean(head, ("critic", "actor")))
    return _unknown(key, keys)


def _unknown(key: str, keys) -> typing.NoReturn:
    scope = [k for k in keys if "." in key and k.startswith(key.split(".", 1)[0] + ".")] or [k for k in keys if "." not in k]
    raise ConfigError(f"unknown config key {key!r}" + (did_you_mean(key, keys) or f"; expected one of {', '.join(scope)}"))
