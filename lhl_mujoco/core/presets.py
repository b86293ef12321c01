"""Named configurations.  Each is a frozen ControllerConfig, printed in full in every run.

* ``paper-hybrid``   Section IV-A as printed: 4-layer critic (11-11 sigmoid) and actor (20-20
                      sigmoid), gamma 0.5, R 0.01, alpha_u 0.02, alpha_J 0.08, B 0.01, L = 10,
                      every law literal (hidden laws as printed, TDE frozen within the interval).
* ``paper-lifelong`` Section IV-B: 2-layer critic (36 tanh hidden... see D19), polynomial
                      output, alpha_J 0.01, lambda 0.05, L = 10, EWC on the critic.
* ``aotc``           paper-hybrid without inner iterations (L = 0): the AOTC baseline [2].
* ``no-lhl``         paper-lifelong without EWC and inner iterations: the baseline [21].
* ``stable``         the well-posed configuration (docs/deviations.md D10-D18, D40): a quadratic LSTD
                      critic (hybrid L = 10, replay, LSPE ridge delta 1e-5, forgetting rho 0.98) whose e-e
                      block is pinned to u0's value (D33), and a residual actor trained toward the torque
                      the observed drift asks for, its iterates averaged over the window's last quarter
                      (D34), with actor consolidation in its proximal form; probing sigma 1 N m, the norm
                      clip of u~ (D16).  The learner of ``lifelong-rbf`` on the paper arm's actor.
* ``stable-*``       its ablations, each differing from ``stable`` in one feature (``stable-drift``: the
                      critic's e-e block learned, as printed).
* ``stable-critic``  the paper's critic-driven learner (``stable`` before D40: the e-e block learned, the
                      actor trained toward the critic's greedy control); the row of the hybrid study, because
                      only there do the inner iterations (and critic EWC) change the control.  Its research
                      variants ``stable-ridge``, ``stable-early-actor``, ``stable-pi*`` and ``stable-d33`` (D33's
                      pinned block with the actor's target at zero error) derive from it.

The paper never says how u0 enters once the actor runs (D3): the ``paper-*`` presets replace u0
by u_hat after the 200-step probing period; the ``stable`` family adds u_hat to u0 (residual).
"""
from __future__ import annotations

from lhl_mujoco.core.config import ActorConfig, ControllerConfig, CriticConfig, did_you_mean
from lhl_mujoco.core.presets_lifelong import LIFELONG_PRESETS
from lhl_mujoco.errors import ConfigError

PAPER_HYBRID = ControllerConfig(
    name="paper-hybrid",
    gamma=0.5, Q=(1.0, 1.0, 1.0, 1.0), R=(0.01, 0.01),
    policy="replace", u0_steps=200, noise_std=0.8**0.5, noise_steps=200,
    critic=CriticConfig(kind="mlp", hidden=(11, 11), activation="sigmoid", init_range=(0.0, 1.0),
                        output_init_range=(0.0, 1.0), law="gradient", alpha_J=0.08, hidden_law="literal",
                        B=0.01, k_v=1.0, inner_iterations=10, inner_td="frozen", replay=True, replay_capacity=30),
    actor=ActorConfig(hidden=(20, 20), activation="sigmoid", init_range=(-0.1, 0.1), output_init_range=(-0.1, 0.1),
                      alpha_u=0.02, hidden_law="literal", B=0.01, k_v=1.0, greedy="measured"),
)

AOTC = PAPER_HYBRID.replace(name="aotc", **{"critic.inner_iterations": 0})

PAPER_LIFELONG = ControllerConfig(
    name="paper-lifelong",
    gamma=0.5, Q=(1.0, 1.0, 1.0, 1.0), R=(0.01, 0.01),
    policy="replace", u0_steps=200, noise_std=0.8**0.5, noise_steps=200, noise_per_task=True,
    critic=CriticConfig(kind="mlp", hidden=(36,), activation="tanh", init_range=(0.0, 1.0), output_init_range=(0.0, 1.0),
                        law="gradient", alpha_J=0.01, hidden_law="literal", B=0.01, k_v=1.0, inner_iterations=10,
                        inner_td="frozen", replay=True, replay_capacity=60, ewc=True, lambda_w=0.05, lambda_v=0.05),
    actor=ActorConfig(hidden=(20,), activation="sigmoid", init_range=(-0.1, 0.1), output_init_range=(-0.1, 0.1),
                      alpha_u=0.02, hidden_law="literal", B=0.01, k_v=1.0, greedy="measured"),
)

NO_LHL = PAPER_LIFELONG.replace(name="no-lhl", **{"critic.ewc": False, "critic.inner_iterations": 0})

STABLE_CRITIC = ControllerConfig(
    name="stable-critic",
    gamma=0.99, Q=(1.0, 1.0, 1.0, 1.0), R=(1e-4, 1e-4),
    policy="residual", noise_std=1.0, noise_steps=2000, noise_per_task=True,
    critic=CriticConfig(kind="quadratic", output_init_range=(0.0, 0.0), law="lspe", inner_iterations=10,
                        replay=True, replay_rho=0.98, lspe_eta=0.75, lspe_delta=1e-5, learn_only_with_noise=True,
                        ewc=False, lambda_w=0.05),  # rank_every: the default (100), a LAPACK check
    actor=ActorConfig(hidden=(20, 20), activation="sigmoid", init_range=(-0.1, 0.1), output_init_range=(0.0, 0.0),
                      alpha_u=0.02, hidden_law="frozen", greedy="implicit", error_clip=3.0, error_clip_mode="norm",
                      learn_window=(1000, 2000), consolidation=True, lambda_a=10.0,
                      consolidation_form="proximal"),
)

# D40: the default learner is D33's pinned e-e block with D34's target and average (the lifelong-rbf learner's
# two parts on the paper arm's actor): at rest its critic gain has the true sign and its feed-forward is within
# 10 % of gravity on 10/10 seeds, where STABLE_CRITIC's has the wrong sign on 9/10 and is within 10 % on 2/10
STABLE = STABLE_CRITIC.replace(name="stable", **{"critic.ee_block": "u0", "actor.target": "observed-drift",
                                                 "actor.average_last": 0.25})

STABLE_PI = STABLE_CRITIC.replace(
    name="stable-pi", **{"actor.kind": "affine", "actor.learn_window": (0, 2000), "actor.pi_block": 1000,
                         "actor.pi_warmup": 50, "actor.pi_ridge": 10.0, "actor.pi_beta": 0.5})

PRESETS = {
    c.name: c
    for c in (
        PAPER_HYBRID, AOTC, PAPER_LIFELONG, NO_LHL, STABLE,
        STABLE.replace(name="stable-no-lhl", **{"critic.inner_iterations": 0, "actor.consolidation": False}),
        STABLE.replace(name="stable-hybrid-only", **{"actor.consolidation": False}),
        STABLE.replace(name="stable-critic-ewc-only", **{"critic.inner_iterations": 0, "actor.consolidation": False, "critic.ewc": True}),
        STABLE.replace(name="stable-actor-consolidation-only", **{"critic.inner_iterations": 0}),
        STABLE.replace(name="stable-replay-off", **{"critic.replay": False}),
        STABLE.replace(name="stable-paper-ewc", **{"critic.ewc": True}),
        # D34 alone (docs/deviations.md D40's "before" table): the critic's e-e block learned, as printed
        STABLE.replace(name="stable-drift", **{"critic.ee_block": "learned"}),
        # the paper's critic-driven learner (stable before D40) and its research variants
        STABLE_CRITIC,
        # round 1 of docs/science-notes.md: a ridge-biased critic (delta 1e-3 swamps the e-e features)
        # that needed sigma = 3 noise; kept for comparison (D13)
        STABLE_CRITIC.replace(name="stable-ridge", **{"noise_std": 3.0, "critic.lspe_delta": 1e-3,
                                                      "critic.learn_only_with_noise": False}),
        # round 3 of docs/science-notes.md: actor learns on task-local steps 500-1999 (not 1000-1999):
        # task-1 RMS 0.232 -> 0.190 and a smaller seed spread, noise-free tail unchanged (0.110), so not the default
        STABLE_CRITIC.replace(name="stable-early-actor", **{"actor.learn_window": (500, 2000)}),
        # round 4 of docs/science-notes.md: approximate policy iteration with an affine actor
        # (evaluate 1000 steps on restarted LSPE sums, then a damped batch fit of (29) to the greedy
        # targets); the evaluation is too ill-posed to reach the LQ gains, see the notes; not the default
        STABLE_PI,
        STABLE_PI.replace(name="stable-pi-no-lhl", **{"critic.inner_iterations": 0, "actor.consolidation": False}),
        # D33 on the paper arm: the critic's e-e block pinned to u0's value and the actor's target the critic's
        # greedy control at zero error; the actor is of X_a, so the pinned block is exact only up to the actor's
        # own small feedback on e (docs/deviations.md D33 gives the 10-seed comparison)
        STABLE_CRITIC.replace(name="stable-d33", **{"critic.ee_block": "u0", "actor.target": "greedy-at-zero-error"}),
    )
}

PRESETS.update(LIFELONG_PRESETS)  # the lifelong-conflict family of the suite study (docs/lifelong-suite.md)


def get_preset(name: str) -> ControllerConfig:
    """A named configuration (``lhl-mujoco presets`` lists them).

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS`, e.g. ``'stable'`` or ``'paper-lifelong'``.

    Returns
    -------
    ControllerConfig
        Frozen; derive variants with ``.replace(critic={"inner_iterations": 3})``.

    Raises
    ------
    ConfigError
        An unknown name; the message suggests the closest known one.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown preset {name!r}" + (did_you_mean(name, PRESETS) or "; `lhl-mujoco presets` lists them")) from None
