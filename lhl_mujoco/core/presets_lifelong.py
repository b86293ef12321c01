"""The ``lifelong-conflict`` preset family: the lifelong study on a suite whose tasks conflict
(runs/suites.py, docs/lifelong-suite.md).

Pinned in full (not derived from ``stable``, which is still being re-tuned), so the suite's numbers
stay reproducible.  Relative to ``stable`` as of 2026-12-16 (rho 0.98, delta 1e-5, norm clip):

* ``critic.features = 'quadratic+trig'``: the value's linear-in-e term can follow g(q_d) ~ cos q_d,
  which the 45 quadratic monomials (affine in x_d) cannot across operating points;
* the actor's hidden units are tanh with an input bias, weights in [-1, 1]: sigmoid units with
  weights in [-0.1, 0.1] are ~0.5 everywhere, so the actor is one constant and cannot hold a
  feed-forward per operating point (feature cosine similarity of the two points 1.00 vs 0.34);
* ``critic.rank_every = 100`` (a diagnostic only; the numpy path runs these features).

Rows, as the ``stable`` ablations: ``lifelong-conflict`` (hybrid L = 10 + actor consolidation, the
method), ``-no-lhl`` (L = 0, no consolidation), ``-hybrid-only`` (L = 10, no consolidation: the fair
test of consolidation), ``-critic-ewc`` (the method + critic EWC (31)-(33)), ``-actor-consolidation-only``
(L = 0 + actor consolidation), and the design ablations ``-quadratic`` / ``-quadratic-no-lhl`` (the
plain 45-monomial critic), ``-sigmoid`` / ``-sigmoid-no-lhl`` (stable's actor units), and round 2's
``-xd*``: the same rows with an actor of x_d alone (``actor.inputs = 'reference'``, a feed-forward map).
Measured results: docs/lifelong-suite.md (consolidation keeps task 1's feed-forward but costs task 2;
LHL beats no-LHL on task 3 through the hybrid iterations, not through consolidation).

Round 3's ``lifelong-rbf`` family (below): the actor on normalized Gaussian RBFs of q_d, with the same
rows plus ``-qrbf*`` (the critic's feed-forward term gated per region, ``critic.features =
'quadratic+rbf'``), with D34's learner (the feed-forward learned from the observed drift, its iterates averaged over the
last quarter of the window; the critic's e-e block pinned to u0's value, D33) and beside it ``-d33``
(D33's target at zero error, the family before D34), ``-drift-no-average`` / ``-d33-average`` (one
change at a time), ``-paper-learner`` (the paper's learned block and greedy target, the family before
D33: its feed-forward overshoots the holding torque, issue 17) and ``-e0`` (D33's target alone);
measured results: docs/lifelong-suite.md.
"""
from __future__ import annotations

import math

from lhl_mujoco.core.config import ActorConfig, ControllerConfig, CriticConfig

LIFELONG_CONFLICT = ControllerConfig(
    name="lifelong-conflict",
    gamma=0.99, Q=(1.0, 1.0, 1.0, 1.0), R=(1e-4, 1e-4),
    policy="residual", noise_std=1.0, noise_steps=2000, noise_per_task=True,
    critic=CriticConfig(kind="quadratic", features="quadratic+trig", output_init_range=(0.0, 0.0), law="lspe",
                        inner_iterations=10, replay=True, replay_rho=0.98, lspe_eta=0.5, lspe_delta=1e-5,
                        learn_only_with_noise=True, ewc=False, lambda_w=0.05, rank_every=100),
    actor=ActorConfig(hidden=(20, 20), activation="tanh", input_bias=True, init_range=(-1.0, 1.0),
                      output_init_range=(0.0, 0.0), alpha_u=0.02, hidden_law="frozen", greedy="implicit",
                      error_clip=3.0, error_clip_mode="norm", learn_window=(1000, 2000), consolidation=True,
                      lambda_a=10.0, consolidation_form="proximal"),
)

_NO_LHL = {"critic.inner_iterations": 0, "actor.consolidation": False}
_QUAD = {"critic.features": "quadratic"}
_XD = {"actor.inputs": "reference"}
_SIG = {"actor.activation": "sigmoid", "actor.input_bias": False, "actor.init_range": (-0.1, 0.1)}


def _v(suffix: str, **changes) -> ControllerConfig:
    return LIFELONG_CONFLICT.replace(name=f"lifelong-conflict{suffix}", **changes)


LIFELONG_PRESETS = {
    c.name: c
    for c in (
        LIFELONG_CONFLICT,
        _v("-no-lhl", **_NO_LHL),
        _v("-hybrid-only", **{"actor.consolidation": False}),
        _v("-critic-ewc", **{"critic.ewc": True}),
        _v("-actor-consolidation-only", **{"critic.inner_iterations": 0}),
        _v("-quadratic", **_QUAD),
        _v("-quadratic-no-lhl", **_QUAD, **_NO_LHL),
        _v("-sigmoid", **_SIG),
        _v("-sigmoid-no-lhl", **_SIG, **_NO_LHL),
        # round 2: the actor on x_d alone (a feed-forward map), the same rows
        _v("-xd", **_XD),
        _v("-xd-no-lhl", **_XD, **_NO_LHL),
        _v("-xd-hybrid-only", **_XD, **{"actor.consolidation": False}),
        _v("-xd-critic-ewc", **_XD, **{"critic.ewc": True}),
    )
}

#: the rows of ``reproduce lifelong --suite``: (label, preset); the first is the method, the second its no-LHL baseline
LIFELONG_CONFLICT_ROWS = ("lifelong-conflict", "lifelong-conflict-no-lhl", "lifelong-conflict-hybrid-only",
                          "lifelong-conflict-critic-ewc", "lifelong-conflict-actor-consolidation-only",
                          "lifelong-conflict-quadratic", "lifelong-conflict-quadratic-no-lhl",
                          "lifelong-conflict-sigmoid", "lifelong-conflict-sigmoid-no-lhl",
                          "lifelong-conflict-xd", "lifelong-conflict-xd-no-lhl", "lifelong-conflict-xd-hybrid-only",
                          "lifelong-conflict-xd-critic-ewc")

# ---------------------------------------------------------------------------------------- round 3
#: ``lifelong-rbf``: the actor on normalized Gaussian RBFs of q_d (``actor.inputs = 'rbf'``, a 5 x 5 grid
#: over [-1, 2] rad, width 0.5 rad): task 1's and task 2's points share few features (cosine 0.02), so
#: the full-Fisher consolidation leaves task 2 free and the actor's output at a new point starts at 0
#: (u = u0).  alpha_u 0.1: the features' squared norm is ~0.2 (tanh: ~10), so the normalised step (29)
#: needs a larger gain for the same rate (docs/lifelong-suite.md, round 3)
#: The learner converges at every operating point (D33): the critic's e-e block pinned to u0's value
#: (``critic.ee_block = 'u0'``), so its greedy gain on e has the true sign, and the actor trained toward
#: the greedy control of the zero-error transition (``actor.target = 'greedy-at-zero-error'``), so the
#: critic's gain leaves the actor's target.  ``-paper-learner`` is the same controller with the paper's
#: learned block and target (what the family was before D33), ``-e0`` the target alone.
#: The feed-forward is learned from the observed drift (D34): with g known and x(k), u(k), x(k+1)
#: measured, the torque that would have held the arm on the reference at x(k) is observed, free of
#: the probing noise (``actor.target = 'observed-drift'``), and the actor's iterates are averaged over
#: the last quarter of its window (``actor.average_last = 0.25``: steps 1750-1999), so that u_hat at a point is a
#: regression over the reference's sweep and not the torque of the last ~60 steps.  The critic (its
#: pinned block, D33) no longer enters the actor's target.  ``-d33`` is the family before D34 (D33's
#: target, no averaging), ``-drift-no-average`` / ``-d33-average`` the two changes one at a time.
LIFELONG_RBF = LIFELONG_CONFLICT.replace(name="lifelong-rbf", **{"actor.inputs": "rbf", "actor.alpha_u": 0.1,
                                                                "actor.rbf_grid": 5, "actor.rbf_range": (-1.0, 2.0),
                                                                "actor.rbf_width": 0.5, "critic.ee_block": "u0",
                                                                "actor.target": "observed-drift",
                                                                "actor.average_last": 0.25})
_QRBF = {"critic.features": "quadratic+rbf"}
_D33 = {"actor.target": "greedy-at-zero-error", "actor.average_last": 0.0}
_PAPER_LEARNER = {"critic.ee_block": "learned", "actor.target": "greedy", "actor.average_last": 0.0}


def _r(suffix: str, **changes) -> ControllerConfig:
    return LIFELONG_RBF.replace(name=f"lifelong-rbf{suffix}", **changes)


LIFELONG_RBF_PRESETS = {
    c.name: c
    for c in (
        LIFELONG_RBF,
        _r("-no-lhl", **_NO_LHL),
        _r("-hybrid-only", **{"actor.consolidation": False}),
        _r("-critic-ewc", **{"critic.ewc": True}),
        _r("-actor-consolidation-only", **{"critic.inner_iterations": 0}),
        _r("-qrbf", **_QRBF),
        _r("-qrbf-no-lhl", **_QRBF, **_NO_LHL),
        _r("-qrbf-hybrid-only", **_QRBF, **{"actor.consolidation": False}),
        _r("-paper-learner", **_PAPER_LEARNER),
        _r("-e0", **_D33, **{"critic.ee_block": "learned"}),
        _r("-d33", **_D33),
        _r("-drift-no-average", **{"actor.average_last": 0.0}),
        _r("-d33-average", **{"actor.target": "greedy-at-zero-error"}),
    )
}
LIFELONG_PRESETS.update(LIFELONG_RBF_PRESETS)

#: the rows of ``reproduce lifelong --suite ... --preset lifelong-rbf``: the method first, its no-LHL baseline second
LIFELONG_RBF_ROWS = tuple(LIFELONG_RBF_PRESETS)

# ---------------------------------------------------------------------------------------- round 4
#: ``lifelong-cl``: the continual-learning study on the revisit suites (runs/suites.py: revisit,
#: revisit-conflict, revisit-three; docs/lifelong-suite.md, round 4).  ``lifelong-rbf`` on a coarser
#: basis (a 3 x 3 grid of width 0.8 rad: neighbouring operating points share features, so learning one
#: moves the others' feed-forward -- with the 5 x 5 grid of width 0.5 nothing is forgotten), derived
#: from ``lifelong-rbf`` so that a fix of the learner there carries over.  Rows, each differing from
#: ``-hybrid-only`` in one feature: ``lifelong-cl`` = LHL as the paper, online EWC with the Fisher
#: summed over every task (decay 1), on the critic (31)-(33) and the actor (D18); ``-just-left`` = the
#: same consolidation of the task just left only (decay 0, the actor's Fisher from its learning
#: window); ``-rehearsal`` = replay of the task just left (core/rehearsal.py); ``-no-lhl`` = L = 0.
#: D35: on this basis the actor's iterates are averaged over the window's last 600 steps (``actor.average_last =
#: 0.6``), one whole period of the suites' reference (W1, 6 s): the point's features are shared by the whole
#: sweep, so u_hat there follows the target along it, and an average over part of a period is biased toward the
#: part it saw (round 13: A' ends at (7.96, -0.07) N m with the last quarter, (9.45, 0.64) with one period,
#: against (9.58, 0.69)).
LIFELONG_CL = LIFELONG_RBF.replace(name="lifelong-cl", **{"actor.rbf_grid": 3, "actor.rbf_width": 0.8, "critic.ewc": True,
                                                          "actor.average_last": 0.6})
_NO_CONS = {"actor.consolidation": False, "critic.ewc": False}
_JUST_LEFT = {"actor.consolidation_decay": 0.0, "actor.fisher_in_window": True, "critic.ewc_decay": 0.0}
_REHEARSAL = {**_NO_CONS, "actor.rehearsal": 1}
#: the switch detectors of core/switching.py, as preset suffixes
SWITCH_SUFFIXES = {"given": "", "reference": "-detect-ref", "td": "-detect-td"}


#: ``lifelong-cl-no-clip``: the same family without D16's clip of u~ (a research family, science-notes round 14: under
#: the online EWC the clip caps the data's pull on W_a but not the penalty's, and the actor is held off B′)
NO_CLIP = {"actor.error_clip": math.inf}


def _cl_rows(detect: str = "given", infix: str = "", base: dict | None = None) -> dict:
    suffix = SWITCH_SUFFIXES[detect]
    sw = {} if detect == "given" else {"switch_detect": detect}

    def c(row, **changes):
        return LIFELONG_CL.replace(name=f"lifelong-cl{infix}{row}{suffix}", **(base or {}), **changes, **sw)

    return {p.name: p for p in (c(""), c("-no-lhl", **{**_NO_LHL, **_NO_CONS}), c("-hybrid-only", **_NO_CONS),
                                c("-just-left", **_JUST_LEFT), c("-rehearsal", **_REHEARSAL))}


#: ``lifelong-cl-clip-step`` / ``lifelong-rbf-clip-step``: research families (D37) with D16's
#: clip on the sum of the data step and the consolidation step (``actor.error_clip_on = 'step'``), so the penalty
#: cannot out-pull a clipped data term; the rows without actor consolidation are the same law as their family's
CLIP_STEP = {"actor.error_clip_on": "step"}
#: ``lifelong-rbf-clip-step``'s rows: the ones with actor consolidation and the two baselines
RBF_CLIP_STEP_ROWS = {"": {}, "-no-lhl": _NO_LHL, "-hybrid-only": {"actor.consolidation": False},
                      "-actor-consolidation-only": {"critic.inner_iterations": 0}, "-critic-ewc": {"critic.ewc": True}}


def _rbf_clip_step_rows() -> dict:
    return {p.name: p for p in (LIFELONG_RBF.replace(name=f"lifelong-rbf-clip-step{row}", **CLIP_STEP, **changes)
                                for row, changes in RBF_CLIP_STEP_ROWS.items())}


#: ``lifelong-cl-window-solve``: a research family (D37): with the actor's consolidation active,
#: W_a at the window's stop is the anchored law's fixed point over the window's samples (``actor.window_solve``)
WINDOW_SOLVE = {"actor.window_solve": True}

LIFELONG_CL_PRESETS = {k: v for d in SWITCH_SUFFIXES for k, v in _cl_rows(d).items()}
LIFELONG_CL_PRESETS.update(_cl_rows("given", "-no-clip", NO_CLIP))
LIFELONG_CL_PRESETS.update(_cl_rows("given", "-clip-step", CLIP_STEP))
LIFELONG_CL_PRESETS.update(_rbf_clip_step_rows())
LIFELONG_CL_PRESETS.update(_cl_rows("given", "-window-solve", WINDOW_SOLVE))
LIFELONG_PRESETS.update(LIFELONG_CL_PRESETS)

#: the rows of ``reproduce lifelong --suite ... --preset lifelong-cl[-detect-ref|-detect-td]``, per family
LIFELONG_CL_ROWS = {f"lifelong-cl{s}": tuple(_cl_rows(d)) for d, s in SWITCH_SUFFIXES.items()}
LIFELONG_CL_ROWS["lifelong-cl-no-clip"] = tuple(_cl_rows("given", "-no-clip", NO_CLIP))
LIFELONG_CL_ROWS["lifelong-cl-clip-step"] = tuple(_cl_rows("given", "-clip-step", CLIP_STEP))
LIFELONG_CL_ROWS["lifelong-rbf-clip-step"] = tuple(_rbf_clip_step_rows())
LIFELONG_CL_ROWS["lifelong-cl-window-solve"] = tuple(_cl_rows("given", "-window-solve", WINDOW_SOLVE))
