"""``lhl-mujoco arm MODEL``: inspect an arm and write a scenario for it that the user can edit.

The model is read as it is (a path, a name such as ``jaco``, or ``package://PKG/PATH``); an arm with
no actuators gets a torque motor per joint and the 10 ms RK4 step in memory, never in its file
(:func:`lhl_mujoco.plants.model.compile_model`).  The scenario is a lifelong suite at two operating
points chosen by their holding torques (:func:`lhl_mujoco.plants.arms.operating_points`), x0 = x_d(0),
u0's gains by the D29 rule with the sampled-loop check over the whole reference, and the probing noise scaled like the
inertia; each task long enough that its noise-free tail (the last 1000 steps) starts a settling margin after the
probing noise stops (:func:`settle_steps`, :func:`task_steps`, D41); the learner ``lifelong-rbf`` (``--preset``), an RBF actor laid over the points by
:func:`rbf_overrides` (D36), with a velocity block when the arm has dry friction (D39); ``lhl-mujoco
run`` takes it as it is.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from lhl_mujoco.analysis.metrics import DEFAULT_FINAL_WINDOW
from lhl_mujoco.core.config import did_you_mean
from lhl_mujoco.core.networks import gaussian_rbf, rbf_centres
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.core.problem import DT
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.arms import PAPER_LAMBDA_MIN, SUITE_AMPLITUDE, holding_torques, inspect_arm, noise_scale, propose_gains
from lhl_mujoco.plants.model import MODEL_NAMES, PACKAGE_PREFIX, check_model, compile_model, resolve_model
from lhl_mujoco.runs.suites import SUITES, arm_suite, get_suite

#: the conflict suite's samples per task (the paper arm's); each is lengthened by :func:`task_steps` where
#: the noise-free tail would start before the probing noise's effect has settled (D41)
DEFAULT_STEPS = (3000, 3000, 4000)
#: time constants of u0's slowest sampled-loop mode between the probing noise's end and the tail (D41):
#: 4, the 2 % settling time (e^-4 = 1.8 %)
SETTLE_TIME_CONSTANTS = 4.0
#: the settling margin is rounded up to a multiple of this many samples
SETTLE_ROUND = 100
#: the longest settling margin written (samples); a slower u0 gets this and a note
MAX_SETTLE = 2000
#: the learner of the scenario: D34's, which learns the holding torque at every operating point
#: (docs/lifelong-suite.md; README "Other arms" for what it measured on each arm)
DEFAULT_PRESET = "lifelong-rbf"
#: the lattice of an RBF actor (``actor.inputs = 'rbf'``): at most this many centres (grid ** joints)
MAX_RBF_CENTRES = 1000
#: rad beyond the sweep of either operating point that the lattice covers
RBF_MARGIN = 0.5


#: Samples between the reference poses u0's gains are checked at (as ``lhl-mujoco run`` checks them).
GAIN_POSE_EVERY = 100


def rbf_lattice(points, amplitude: float = SUITE_AMPLITUDE) -> tuple[int, tuple[float, float], float]:
    """The RBF lattice of an ``actor.inputs = 'rbf'`` preset laid over an arm's operating points:
    (grid, (low, high), width).  ``low``/``high`` cover every joint's sweep (point +- amplitude) of
    every point with ``RBF_MARGIN`` to spare (one interval for every joint, as the configuration
    takes it); the grid is the finest of 5, 4, 3, 2 per joint with at most ``MAX_RBF_CENTRES`` centres
    in all; the width is 2/3 of the spacing, as ``lifelong-rbf``'s 0.5 rad on its 0.75 rad spacing.

    Parameters
    ----------
    points : array_like, shape (P, nq)
        The operating points (rad).
    amplitude : float
        The sinusoid's amplitude on every joint (rad).

    Returns
    -------
    tuple
        ``(grid, (low, high), width)``.
    """
    pts = np.asarray(points, float)
    nq = pts.shape[1]
    low = float(np.floor((pts.min() - amplitude - RBF_MARGIN) * 100) / 100)
    high = float(np.ceil((pts.max() + amplitude + RBF_MARGIN) * 100) / 100)
    grid = next(g for g in (5, 4, 3, 2) if g ** nq <= MAX_RBF_CENTRES or g == 2)
    width = float(f"{2.0 / 3.0 * (high - low) / (grid - 1):.3g}")
    return grid, (low, high), width


def rbf_clip(config, torques) -> float:
    """The actor's error clip (D16, N m) raised for an arm whose torques swing further than the paper
    arm's: ``config``'s clip times the ratio of the holding-torque swing between the arm's two
    operating points, |tau(A) - tau(B)|, to the paper arm's between its conflict points (42.7 N m),
    when that ratio is above 1.  Law (29) moves u_hat at a point by at most its rate x the clip per
    step, so with the paper arm's 3 N m the feed-forward of an arm whose torques swing twice as far
    cannot cross its window (the heavy-tip arm's B ends 41 % short).  It is never lowered: on a light
    arm a smaller clip only slows the actor (the yaw-pitch arm's tails, 10 seeds: 0.0076 / 0.0048 /
    0.0069 with 0.22 N m against 0.0027 / 0.0043 / 0.0011 with 3).

    Parameters
    ----------
    config : ControllerConfig
        The preset.
    torques : array_like, shape (2, m)
        The holding torques at the arm's two operating points.

    Returns
    -------
    float
        The clip, three significant digits.
    """
    tau = np.asarray(torques, float)
    paper, _ = compile_model(resolve_model("paper"))
    ref = np.asarray([holding_torques(paper, p) for p in get_suite("conflict").points[:2]])
    swing = float(np.linalg.norm(tau[0] - tau[1])) / float(np.linalg.norm(ref[0] - ref[1]))
    return float(f"{config.actor.error_clip * max(1.0, swing):.3g}")


def rbf_overrides(config, points, torques, model=None) -> tuple:
    """The configuration keys that lay an RBF actor (``actor.inputs = 'rbf'``) over an arm's operating
    points (D36): its lattice (:func:`rbf_lattice`), its gain (:func:`rbf_alpha`) and its error clip
    (:func:`rbf_clip`), and, for a ``model`` with dry friction, the velocity block
    (:func:`rbf_velocity`, D39); empty for another actor.

    Parameters
    ----------
    config : ControllerConfig
        The preset.
    points : array_like, shape (2, nq)
        The arm's two operating points.
    torques : array_like, shape (2, m)
        The holding torques there.
    model : mujoco.MjModel, optional
        The arm; without it no velocity block.

    Returns
    -------
    tuple of (str, object)
    """
    if config.actor.inputs != "rbf":
        return ()
    grid, rng, width = rbf_lattice(points)
    out = (("actor.alpha_u", rbf_alpha(config, points, (grid, rng, width))), ("actor.error_clip", rbf_clip(config, torques)),
           ("actor.rbf_grid", grid), ("actor.rbf_range", rng), ("actor.rbf_width", width))
    vel = rbf_velocity(model, points, (grid, rng, width)) if model is not None else ()
    return out + ((("actor.velocity_features", vel),) if vel else ())


def rbf_velocity(model, points, lattice, amplitude: float = SUITE_AMPLITUDE, frequency: float | None = None) -> tuple:
    """The actor's velocity block (``actor.velocity_features``, D39) for an arm with dry friction:
    ``(v0, scale)``, or ``()`` when no joint has a friction loss.  The RBFs see q_d alone and the
    sinusoid passes every pose twice, once each way, so an actor of q_d alone cannot give a torque
    with the sign of the velocity, which a joint's friction loss asks for; the block appends
    scale tanh(qd_d / v0) and scale qd_d per joint.  v0 is a tenth of the reference's peak speed
    (amplitude x frequency), so the smooth sign is near +-1 but around the turns; the scale makes
    the block's squared norm at the peak speed equal the RBFs' |phi|^2 at the points
    (:func:`_phi2`), so law (29)'s normalization by |phi|^2 + 1 keeps the RBFs' rate (:func:`rbf_alpha`)
    and the block learns at the same rate.

    Parameters
    ----------
    model : mujoco.MjModel
        The arm (its ``dof_frictionloss``).
    points : array_like, shape (P, nq)
        The operating points.
    lattice : tuple
        :func:`rbf_lattice`'s ``(grid, (low, high), width)``.
    amplitude, frequency : float
        The reference's (rad, rad/s); the frequency defaults to the conflict suite's.

    Returns
    -------
    tuple
        ``(v0, scale)``, three significant digits each, or ``()``.
    """
    if not np.any(np.asarray(model.dof_frictionloss) > 0):
        return ()
    return velocity_block(points, lattice, amplitude, frequency)


def velocity_block(points, lattice, amplitude: float = SUITE_AMPLITUDE, frequency: float | None = None) -> tuple:
    """:func:`rbf_velocity`'s ``(v0, scale)`` for any arm (with or without friction)."""
    w = get_suite("conflict").tasks[0].frequency if frequency is None else frequency
    peak = float(amplitude * w)
    v0 = float(f"{0.1 * peak:.3g}")
    nq = np.asarray(points).shape[1]
    block = nq * (np.tanh(peak / v0) ** 2 + peak ** 2)  # the block's |.|^2 / scale^2 at the peak speed
    scale = float(f"{np.sqrt(_phi2(points, *lattice) / block):.3g}")
    return (v0, scale)


def _rate(alpha: float, phi2: float) -> float:
    """The fraction of u~ that one step of law (29) takes off u_hat at its own point:
    alpha |phi|^2 / (|phi|^2 + 1)."""
    return alpha * phi2 / (phi2 + 1.0)


def _phi2(points, grid: int, rng: tuple, width: float) -> float:
    """The mean squared norm of the normalized RBF features at ``points``."""
    pts = np.asarray(points, float)
    centres = rbf_centres(pts.shape[1], grid, rng[0], rng[1])
    return float(np.mean([np.sum(gaussian_rbf(p, centres, width)[0] ** 2) for p in pts]))


def rbf_alpha(config, points, lattice) -> float:
    """The actor gain alpha_u that gives the RBF actor on ``lattice`` at the arm's ``points`` the rate
    per step (:func:`_rate`) that ``config`` has on its own lattice at the paper arm's conflict
    points.  Law (29) normalizes by |phi|^2 + 1, not by |phi|^2, so the rate falls with |phi|^2, and
    |phi|^2 of a normalized lattice falls with the joints (about 0.19 for 2 joints, 0.08 for 3, 0.009
    for 6 on :func:`rbf_lattice`'s): with the preset's alpha_u the actor of a 6-joint arm would learn
    about 20 times slower than on the paper arm, and not finish inside its window.

    Parameters
    ----------
    config : ControllerConfig
        The preset (an ``actor.inputs = 'rbf'`` one).
    points : array_like, shape (P, nq)
        The arm's operating points.
    lattice : tuple
        :func:`rbf_lattice`'s ``(grid, (low, high), width)``.

    Returns
    -------
    float
        alpha_u, three significant digits.
    """
    a = config.actor
    target = _rate(a.alpha_u, _phi2(get_suite("conflict").points[:2], a.rbf_grid, a.rbf_range, a.rbf_width))
    phi2 = _phi2(points, *lattice)
    return float(f"{target * (phi2 + 1.0) / phi2:.3g}")


def gain_poses(points, xd, every: int = GAIN_POSE_EVERY) -> np.ndarray:
    """The poses u0's gains are proposed and checked at: the operating points and every ``every``-th
    sample of the scenario's whole reference, the poses ``lhl-mujoco run`` checks u0 at
    (:func:`lhl_mujoco.plants.linear.u0_warning`).  The points alone miss the sweeps between them,
    where an arm's inertia can be lighter: on the 7-DoF chain the points' gains left u0's sampled
    loop unstable in task 2 (|lambda| 1.12 on joint 1), so every learning row's pinned e-e block
    (D33) had no value to pin there.

    Parameters
    ----------
    points : array_like, shape (P, nq)
        The operating points.
    xd : array_like, shape (K, 2 nq)
        The reference states (``ReferenceSchedule.xd_array()``).
    every : int
        Stride through the reference's samples.

    Returns
    -------
    numpy.ndarray, shape (P + ceil(K / every), nq)
    """
    points = np.atleast_2d(np.asarray(points, float))
    return np.vstack([points, np.asarray(xd, float)[::max(1, int(every)), :points.shape[1]]])


def settle_steps(rho: float, n_tau: float = SETTLE_TIME_CONSTANTS, every: int = SETTLE_ROUND,
                 most: int = MAX_SETTLE) -> int:
    """The settling margin (samples) between the probing noise's end and the noise-free tail (D41):
    ``n_tau`` time constants of u0's slowest sampled-loop mode, whose eigenvalue modulus is ``rho``
    (tau = -1 / ln rho samples), rounded up to a multiple of ``every``, at most ``most``.  After it the
    state the noise left decays by e^-n_tau or more on every mode of the loop linearised where u0
    was checked; u0 alone (the comparison row) runs without the noise, so a tail that began as the
    noise stopped would score the learner on the noise's decay and u0 on none.

    Parameters
    ----------
    rho : float
        The sampled loop's largest eigenvalue modulus (:class:`lhl_mujoco.plants.linear.PDCheck`'s ``rho``).
    n_tau : float
        Time constants.
    every, most : int
        The rounding step and the cap (samples); a loop with ``rho >= 1`` (unstable) gets ``most``.

    Returns
    -------
    int
    """
    if not rho < 1.0:
        return int(most)
    if rho <= 0.0:
        return 0
    tau = -1.0 / np.log(float(rho))
    return int(min(most, every * np.ceil(n_tau * tau / every - 1e-9)))


def noise_windows(config, n_tasks: int) -> list:
    """The probing noise's samples in each task, counted from the task's start: ``config.noise_steps``
    in every task where the noise restarts at each switch (``noise_per_task``), else in task 1 only."""
    k = int(config.noise_steps)
    return [k if (config.noise_per_task or i == 0) else 0 for i in range(n_tasks)]


def task_steps(config, settle: int, base=DEFAULT_STEPS, tail: int = DEFAULT_FINAL_WINDOW, period: int = 1) -> tuple:
    """Samples per task: ``base``, each lengthened where needed so that the task's noise-free tail (its
    last ``tail`` samples, as the reports score it) starts ``settle`` samples or more after the
    probing noise stops (D41), by a whole number of ``period``s: the next task's blend starts from this
    task's centre, where the sinusoid is only after whole periods (a task that ended mid-period would
    make the reference jump by up to its amplitude at the switch).  The learning windows are task-local
    and end with the noise, so the longer task only adds samples without noise or learning before the tail.

    Parameters
    ----------
    config : ControllerConfig
        The learner (its ``noise_steps``, ``noise_per_task``).
    settle : int
        The margin (:func:`settle_steps`); 0 lets the tail start as the noise stops.
    base : sequence of int
        The suite's samples per task (whole periods of the reference).
    tail : int
        The tail the metrics score (``analysis.metrics.DEFAULT_FINAL_WINDOW``).
    period : int
        The reference's period in samples (:func:`period_steps`).

    Returns
    -------
    tuple of int
    """
    noise = noise_windows(config, len(base))
    p = max(1, int(period))
    out = []
    for b, n in zip(base, noise):
        short = (n + int(settle) + int(tail) - int(b)) if n else 0
        out.append(int(b) + (p * int(np.ceil(short / p)) if short > 0 else 0))
    return tuple(out)


def period_steps(frequency: float, dt: float = DT) -> int:
    """The sinusoid's period, 2 pi / frequency, in samples of ``dt`` (rounded)."""
    return int(round(2.0 * np.pi / float(frequency) / float(dt)))


def settled_gains(mj, suite, points, config, settle=None, base=DEFAULT_STEPS):
    """u0's gains (proposed over the points and the whole reference) and the tasks' steps (``base``
    lengthened by :func:`task_steps`), the margin from those gains' eigenvalues unless ``settle`` is
    given; the steps move the reference's poses, so the gains are proposed again over the longer
    reference until the margin stops growing.  Returns (gains, margin, steps, x_d)."""
    base = tuple(int(b) for b in base)
    steps = base
    for _ in range(4):
        xd = suite.schedule(steps, q0=points[0]).xd_array()
        gains = propose_gains(mj, gain_poses(points, xd))
        margin = settle_steps(gains.check.rho) if settle is None else int(settle)
        new = task_steps(config, margin, base, period=period_steps(suite.tasks[0].frequency))
        if new == steps:
            return gains, margin, steps, xd
        steps = new
    xd = suite.schedule(steps, q0=points[0]).xd_array()
    return propose_gains(mj, gain_poses(points, xd)), margin, steps, xd


def add_parser(sub) -> None:
    ap = sub.add_parser("arm", help="inspect an MJCF arm and write a scenario for it")
    ap.add_argument("model", help="the arm: an MJCF path, a name (" + ", ".join(MODEL_NAMES) + ") or package://PKG/PATH")
    ap.add_argument("--scenario", default=None,
                    help="where to write the scenario (default: NAME.toml in the working directory, NAME the model file's stem)")
    ap.add_argument("--suite", choices=tuple(SUITES), default="conflict",
                    help="the tasks: conflict (two points whose holding torques differ most) or similar (default conflict)")
    ap.add_argument("--seeds", type=int, default=10, help="seeds the scenario runs (default 10)")
    ap.add_argument("--preset", default=DEFAULT_PRESET,
                    help=f"the learner (default {DEFAULT_PRESET}); a preset whose actor reads RBFs of q_d gets its lattice "
                         "laid over the arm's operating points, and its no-LHL row beside it when the preset has one")
    ap.add_argument("--settle", type=int, default=None, metavar="STEPS",
                    help="samples without probing noise between the noise's end and each task's noise-free tail (its last "
                         f"{DEFAULT_FINAL_WINDOW} steps); default: {SETTLE_TIME_CONSTANTS:g} time constants of u0's slowest "
                         f"sampled-loop mode, rounded up to {SETTLE_ROUND} (D41); 0: the tail starts as the noise stops")
    ap.add_argument("--force", action="store_true", help="replace an existing scenario file (default: refuse)")
    ap.add_argument("--inspect-only", action="store_true", help="print the inspection, write nothing (default: write the scenario)")
    ap.set_defaults(handler=run)


def _vec(v, digits: int = 4) -> str:
    """``[1.5, 0.0, ...]``: TOML floats (a decimal point always), values below 1e-9 as 0.0; ``digits``
    17: the shortest text that reads back as the same float."""
    def one(x):
        x = 0.0 if abs(float(x)) < 1e-9 else float(x)
        t = repr(x) if digits >= 17 else f"{x:.{digits}g}"
        return t if any(c in t for c in ".en") else t + ".0"
    return "[" + ", ".join(one(x) for x in v) + "]"


def scenario_text(model: str, name: str, seeds: int, x0, points, torques, gains, noise: float, suite, steps, how: list,
                  preset: str = DEFAULT_PRESET, actor: dict | None = None, compare: tuple = (), friction=(0.0,),
                  noise_steps=None) -> str:
    """The scenario file: a lifelong suite at the arm's points, with every choice said in a comment;
    ``actor`` (:func:`rbf_overrides` as a dict) for a preset whose actor reads RBFs of q_d, ``compare``
    the rows run beside it (u0 always), ``friction`` the joints' friction loss (N m) the velocity block's
    comment quotes, ``noise_steps`` the probing noise's samples in each task (:func:`noise_windows`),
    which each task's comment sets against its noise-free tail (D41)."""
    nj = len(points[0])
    w = suite.tasks[0].frequency
    L = [f"# Scenario for {model}, written by `lhl-mujoco arm`; edit freely, then `lhl-mujoco run THIS.toml`.",
         *(f"# {h}" for h in how), "",
         f'name = "{name}"', f"seeds = {seeds}",
         f"x0 = {_vec(list(x0), 17)}   # x_d(0): task 1's point at the sinusoid's initial velocity", "",
         "[noise]                       # probing noise, scaled like the inertia (docs/deviations.md, D29)",
         f"std = {float(noise)!r}", "",
         "[plant]",
         f'model = "{model}"   # a path is read relative to this file; motors are added in memory when the model has none',
         'engine = "mujoco"', 'g_source = "mujoco"           # g(x) from MuJoCo\'s mass matrix', "",
         "[controller]", f'preset = "{preset}"            # `lhl-mujoco presets {preset}` prints it',
         f"kp = {_vec(gains.kp)}   # u0's per-joint gains (D29 rule; the sampled loop's max |lambda| {gains.check.rho:.3f})",
         f"kd = {_vec(gains.kd)}", ""]
    if actor:
        grid, (low, high), width = actor["actor.rbf_grid"], actor["actor.rbf_range"], actor["actor.rbf_width"]
        L += ["[controller.actor]            # the actor laid over the operating points (cli/arm.py rbf_overrides)",
              f"rbf_grid = {grid}                  # centres per joint ({grid}^{nj} = {grid ** nj} in all)",
              f"rbf_range = {_vec([low, high])}   # rad, every joint: both points' sweeps with {RBF_MARGIN} rad to spare",
              f"rbf_width = {width!r}              # rad: 2/3 of the spacing",
              f"alpha_u = {actor['actor.alpha_u']!r}               # the preset's rate per step at its own points, here",
              f"error_clip = {actor['actor.error_clip']!r}            # N m: the preset's, scaled by this arm's torque swing "
              "between the points"]
        if "actor.velocity_features" in actor:
            v0, scale = actor["actor.velocity_features"]
            L += [f"velocity_features = {_vec([v0, scale])}   # D39: the arm has dry friction (frictionloss up to "
                  f"{max(friction):g} N m), which needs a torque with the sign of qd_d: scale tanh(qd_d / v0) and scale qd_d "
                  "per joint beside the RBFs; v0 a tenth of the reference's peak speed, scale for the RBFs' |phi|^2"]
        L += [""]
    L += ["[compare]", f"presets = {json.dumps(list(compare))}"
          + ("   # the paper's baseline: the same learner without LHL" if compare else ""),
          "context = true                # and u0 alone", ""]
    names = ("task 1 (A)", "task 2 (B)", "task 3 (A again)")
    for i, (label, k) in enumerate(zip(names, steps)):
        p = points[0] if i != 1 else points[1]
        tau = torques[0] if i != 1 else torques[1]
        L += [f"[[task]]                      # holding torque at the point: {_vec(tau, 3)} N m",
              f'name = "{label}"', 'reference = "sinusoid"', f"frequency = {float(w)!r}", "decay = 0.0",
              f"amplitude = {_vec([SUITE_AMPLITUDE] * nj)}", f"phase = {_vec([0.0] * nj)}",
              f"offset = {_vec(p)}", f"blend = {float(suite.blend)!r}                 # s from the previous task's point (task 1: x0)"]
        if noise_steps is not None:
            n = int(noise_steps[i])
            L += [f"# probing noise in the first {n} steps, then {k - n - DEFAULT_FINAL_WINDOW} without it before the "
                  f"noise-free tail (the last {DEFAULT_FINAL_WINDOW}, D41)" if n else
                  f"# no probing noise in this task; the noise-free tail: the last {DEFAULT_FINAL_WINDOW} steps"]
        L += [f"steps = {k}", ""]
    return "\n".join(L)


def run(args) -> int:
    path = resolve_model(args.model)  # a missing file: one line, exit 2
    mj, changes = compile_model(path)
    check_model(mj, name=path.name)
    if args.seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {args.seeds}")
    if args.settle is not None and args.settle < 0:
        raise ConfigError(f"--settle must be >= 0 samples, got {args.settle}")
    if args.preset not in PRESETS:
        raise ConfigError(f"--preset: unknown preset {args.preset!r}" + (did_you_mean(args.preset, PRESETS) or
                                                                         "; `lhl-mujoco presets` lists them"))
    out = Path(args.scenario or f"{path.stem}.toml")
    if not args.inspect_only and out.exists() and not args.force:  # before anything is computed
        raise FileExistsError(f"--scenario {out} exists; pass --force to replace it, or choose another file")
    info = inspect_arm(path)
    print("\n".join(info.lines()))
    suite = arm_suite(args.suite, path)
    points = suite.points[:2]
    torques = [holding_torques(mj, p) for p in points]
    base = get_preset(args.preset)
    gains, settle, steps, xd = settled_gains(mj, suite, points, base, args.settle)
    x0 = xd[0]
    noise_steps = noise_windows(base, len(steps))
    rho = gains.check.rho
    why = (f"{SETTLE_TIME_CONSTANTS:g} time constants of u0's slowest sampled-loop mode (max |lambda| {rho:.3f}, tau "
           f"{-1.0 / np.log(rho):.0f} samples), rounded up to {SETTLE_ROUND}" if args.settle is None and 0 < rho < 1 else
           "as --settle asked" if args.settle is not None else f"the cap {MAX_SETTLE}: u0's sampled loop is not stable")
    if args.settle is None and 0 < rho < 1 and settle == MAX_SETTLE:
        why += f", capped at {MAX_SETTLE} (u0's loop is slow: its decay may reach into the tail; stiffer gains or --settle)"
    tail_line = (f"noise-free tail: each task's last {DEFAULT_FINAL_WINDOW} steps, which start {settle} steps or more after "
                 f"the probing noise stops ({why}; D41): tasks {' / '.join(str(k) for k in steps)} steps, lengthened by whole periods "
                 "of the reference")
    actor = dict(rbf_overrides(base, points, torques, model=mj))
    compare = tuple(c for c in (f"{args.preset}-no-lhl",) if c in PRESETS)
    noise = float(f"{base.noise_std * noise_scale(mj, points):.3g}")
    chosen = suite.description.split(f"{path.name}: ", 1)[-1]
    print(f"operating points ({chosen}):")
    for label, p, tau in zip("AB", points, torques):
        print(f"  {label} = {_vec(p)} rad: holding torque {_vec(tau, 3)} N m")
    print(f"x0 = x_d(0) = {_vec(x0)}")
    print(f"u0: kp = {_vec(gains.kp)}, kd = {_vec(gains.kd)}; {gains.how}")
    print(f"probing noise std {noise:g} N m ({args.preset}'s {base.noise_std:g} x lambda_min(M) / {PAPER_LAMBDA_MIN:.3f})")
    print(tail_line)
    print(f"learner: {args.preset}" + (f", its actor's RBF lattice {actor['actor.rbf_grid']}^{len(points[0])} over "
                                       f"{list(actor['actor.rbf_range'])} rad, width {actor['actor.rbf_width']:g}, alpha_u "
                                       f"{actor['actor.alpha_u']:g}, error clip {actor['actor.error_clip']:g} N m" if actor else "")
          + (f", velocity block (v0, scale) = {actor['actor.velocity_features']} (dry friction, D39)"
             if "actor.velocity_features" in actor else "")
          + (f"; beside it {', '.join(compare)} and u0" if compare else "; beside it u0"))
    if args.inspect_only:
        return 0
    named = str(args.model) in MODEL_NAMES or str(args.model).startswith(PACKAGE_PREFIX)
    model = str(args.model) if named else os.path.relpath(path, out.resolve().parent)
    how = [f"changed in memory: {c}" for c in changes] + [
        f"operating points: {chosen}",
        f"u0: {gains.how}",
        f"noise: {args.preset}'s {base.noise_std:g} N m x lambda_min(M) / {PAPER_LAMBDA_MIN:.3f} (the paper arm's) = {noise:g}",
        tail_line]
    text = scenario_text(model, path.stem.replace("_", "-"), args.seeds, x0, np.asarray(points), torques, gains, noise, suite,
                         steps, how, preset=args.preset, actor=actor, compare=compare,
                         friction=tuple(float(f) for f in mj.dof_frictionloss), noise_steps=noise_steps)
    tmp = out.with_name(f".{out.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, out)
    print(f"wrote {out}; run it with: lhl-mujoco run {out}")
    return 0
