"""``lhl-mujoco arm MODEL``: inspect an arm and write a scenario for it that the user can edit.

The model is read as it is (a path, a name such as ``jaco``, or ``package://PKG/PATH``); an arm with
no actuators gets a torque motor per joint and the 10 ms RK4 step in memory, never in its file
(:func:`lhl_mujoco.plants.model.compile_model`).  The scenario is a lifelong suite at two operating
points chosen by their holding torques (:func:`lhl_mujoco.plants.arms.operating_points`), x0 = x_d(0),
u0's gains by the D29 rule with the sampled-loop check, and the probing noise scaled like the
inertia; ``lhl-mujoco run`` takes it as it is.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.arms import PAPER_LAMBDA_MIN, SUITE_AMPLITUDE, holding_torques, inspect_arm, noise_scale, propose_gains
from lhl_mujoco.plants.model import MODEL_NAMES, PACKAGE_PREFIX, check_model, compile_model, resolve_model
from lhl_mujoco.runs.suites import SUITES, arm_suite

DEFAULT_STEPS = (3000, 3000, 4000)


def add_parser(sub) -> None:
    ap = sub.add_parser("arm", help="inspect an MJCF arm and write a scenario for it")
    ap.add_argument("model", help="the arm: an MJCF path, a name (" + ", ".join(MODEL_NAMES) + ") or package://PKG/PATH")
    ap.add_argument("--scenario", default=None,
                    help="where to write the scenario (default: NAME.toml in the working directory, NAME the model file's stem)")
    ap.add_argument("--suite", choices=tuple(SUITES), default="conflict",
                    help="the tasks: conflict (two points whose holding torques differ most) or similar (default conflict)")
    ap.add_argument("--seeds", type=int, default=10, help="seeds the scenario runs (default 10)")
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


def scenario_text(model: str, name: str, seeds: int, x0, points, torques, gains, noise: float, suite, steps, how: list) -> str:
    """The scenario file: a lifelong suite at the arm's points, with every choice said in a comment."""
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
         "[controller]", 'preset = "stable"',
         f"kp = {_vec(gains.kp)}   # u0's per-joint gains (D29 rule; the sampled loop's max |lambda| {gains.check.rho:.3f})",
         f"kd = {_vec(gains.kd)}", "",
         "[compare]", "context = true                # and u0 alone", ""]
    names = ("task 1 (A)", "task 2 (B)", "task 3 (A again)")
    for i, (label, k) in enumerate(zip(names, steps)):
        p = points[0] if i != 1 else points[1]
        tau = torques[0] if i != 1 else torques[1]
        L += [f"[[task]]                      # holding torque at the point: {_vec(tau, 3)} N m",
              f'name = "{label}"', 'reference = "sinusoid"', f"frequency = {float(w)!r}", "decay = 0.0",
              f"amplitude = {_vec([SUITE_AMPLITUDE] * nj)}", f"phase = {_vec([0.0] * nj)}",
              f"offset = {_vec(p)}", f"blend = {float(suite.blend)!r}                 # s from the previous task's point (task 1: x0)",
              f"steps = {k}", ""]
    return "\n".join(L)


def run(args) -> int:
    path = resolve_model(args.model)  # a missing file: one line, exit 2
    mj, changes = compile_model(path)
    check_model(mj, name=path.name)
    if args.seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {args.seeds}")
    out = Path(args.scenario or f"{path.stem}.toml")
    if not args.inspect_only and out.exists() and not args.force:  # before anything is computed
        raise FileExistsError(f"--scenario {out} exists; pass --force to replace it, or choose another file")
    info = inspect_arm(path)
    print("\n".join(info.lines()))
    suite = arm_suite(args.suite, path)
    points = suite.points[:2]
    torques = [holding_torques(mj, p) for p in points]
    gains = propose_gains(mj, points)
    base = get_preset("stable")
    noise = float(f"{base.noise_std * noise_scale(mj, points):.3g}")
    x0 = suite.schedule(DEFAULT_STEPS, q0=points[0]).xd_array()[0]
    chosen = suite.description.split(f"{path.name}: ", 1)[-1]
    print(f"operating points ({chosen}):")
    for label, p, tau in zip("AB", points, torques):
        print(f"  {label} = {_vec(p)} rad: holding torque {_vec(tau, 3)} N m")
    print(f"x0 = x_d(0) = {_vec(x0)}")
    print(f"u0: kp = {_vec(gains.kp)}, kd = {_vec(gains.kd)}; {gains.how}")
    print(f"probing noise std {noise:g} N m (stable's {base.noise_std:g} x lambda_min(M) / {PAPER_LAMBDA_MIN:.3f})")
    if args.inspect_only:
        return 0
    named = str(args.model) in MODEL_NAMES or str(args.model).startswith(PACKAGE_PREFIX)
    model = str(args.model) if named else os.path.relpath(path, out.resolve().parent)
    how = [f"changed in memory: {c}" for c in changes] + [
        f"operating points: {chosen}",
        f"u0: {gains.how}",
        f"noise: stable's {base.noise_std:g} N m x lambda_min(M) / {PAPER_LAMBDA_MIN:.3f} (the paper arm's) = {noise:g}"]
    text = scenario_text(model, path.stem.replace("_", "-"), args.seeds, x0, np.asarray(points), torques, gains, noise, suite,
                         DEFAULT_STEPS, how)
    tmp = out.with_name(f".{out.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, out)
    print(f"wrote {out}; run it with: lhl-mujoco run {out}")
    return 0
