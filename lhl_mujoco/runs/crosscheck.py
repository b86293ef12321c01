"""MuJoCo vs the analytic arm of eqs (38)-(40): is the MJCF the paper's plant?

:func:`crosscheck` compares, for ``n_states`` random states (q in [-pi, pi]^2, q_dot in
[-5, 5]^2):

* the mass matrix M(q) of (39) and the bias N(q, q_dot) of (40) (MuJoCo's ``qfrc_bias``);
* the known input matrix g(x) of (1), [dt^2 M^-1; dt M^-1], from MuJoCo
  (:func:`lhl_mujoco.plants.plant.mujoco_input_matrix`) and in closed form;
* one 10 ms step from each random state with a random torque in [-20, 20]^2, for each
  integrator pairing (``one_step_random``, held to 1e-12);

and, from the paper's x0 = [0, 1, 1, 0], the state gap after one step (``one_step``, held),
1 s and 10 s open loop (u = 0) and under the PD law u0 = -K e, K = [[100, 0, 20, 0],
[0, 100, 0, 20]], tracking eq (41).  Pairings: MuJoCo RK4 / analytic rk4, MuJoCo Euler / analytic semi-implicit
euler, MuJoCo implicitfast / analytic euler (identical maps for an undamped arm), and for
contrast mismatched ones (RK4 / euler, Euler / rk4, implicit / euler -- ``implicit`` also
treats the Coriolis terms implicitly).  Contrast pairs are reported, never held to a
tolerance; nor is the 10 s open-loop gap (the double pendulum is chaotic, so round-off
differences grow without bound).

What limits the agreement is not the integrators but the model: the MJCF's point masses
carry a tiny rotational inertia (MuJoCo needs >= 1e-15) which adds 2 I_yy to M[0, 0] and
I_yy to the other entries.  With the 1e-15 of models/two_link_arm.xml one step from fast
random states with large torques agrees to ~4e-15 (with 1e-12 it was ~3e-12, and ~7e-11
after 1 s open loop).
"""
from __future__ import annotations

from types import MappingProxyType

import mujoco
import numpy as np

from lhl_mujoco.core.problem import DT, PAPER_X0
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants import dynamics
from lhl_mujoco.plants.model import ARM_XML
from lhl_mujoco.plants.plant import AnalyticPlant, MujocoPlant, load_model, mujoco_input_matrix
from lhl_mujoco.runs import schedule as trajectories

__all__ = ["crosscheck", "format_table", "tolerances", "PAIRS", "PD_GAIN"]

#: Tolerances (max abs difference) held by :func:`crosscheck`.
tolerances = MappingProxyType({
    "mass_matrix": 1e-9,     # |M_mujoco - M_(39)|
    "bias": 1e-9,            # |qfrc_bias - N_(40)|
    "input_matrix": 1e-11,   # |g_mujoco - g_analytic| (entries are O(dt) = 1e-2)
    "one_step": 1e-12,       # matching pairs, first sample from x0 (u = 0 and PD)
    "rk4_1s": 1e-10,         # RK4 / rk4, open loop and PD, after 1 s
    "pd_10s": 1e-6,          # matching pairs, PD, after 10 s
})

#: (MuJoCo integrator, analytic integrator, role)
PAIRS = (
    ("rk4", "rk4", "match"),
    ("euler", "euler", "match"),
    ("implicitfast", "euler", "match"),
    ("rk4", "euler", "contrast"),
    ("euler", "rk4", "contrast"),
    ("implicit", "euler", "contrast"),
)

PD_GAIN = np.array([[100.0, 0.0, 20.0, 0.0], [0.0, 100.0, 0.0, 20.0]])
X0 = np.array(PAPER_X0)


def _random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.uniform(-np.pi, np.pi, size=(n, 2))
    qd = rng.uniform(-5.0, 5.0, size=(n, 2))
    return np.concatenate([q, qd], axis=1)


def _model_terms(states: np.ndarray, model_path) -> dict:
    """max |dM|, |dN|, |dg| over ``states``."""
    model = load_model(model_path)
    data = mujoco.MjData(model)
    M = np.zeros((2, 2))
    dM = dN = dg = 0.0
    M_ref, N_ref = dynamics.mass_matrix(states[:, :2]), dynamics.bias_forces(states)
    g_ref = dynamics.input_matrix(states, DT, method="euler")
    for i, x in enumerate(states):
        data.qpos[:], data.qvel[:] = x[:2], x[2:]
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)  # qfrc_bias = Coriolis/centrifugal + gravity
        mujoco.mj_fullM(model, data, M)
        dM = max(dM, np.abs(M - M_ref[i]).max())
        dN = max(dN, np.abs(data.qfrc_bias - N_ref[i]).max())
        dg = max(dg, np.abs(mujoco_input_matrix(model, data, x, DT) - g_ref[i]).max())
    return {"mass_matrix": float(dM), "bias": float(dN), "input_matrix": float(dg)}


def _one_step_random(mj: MujocoPlant, an: AnalyticPlant, states: np.ndarray, controls: np.ndarray) -> float:
    nxt = dynamics.step(states, controls, DT, an.integrator)
    gap = 0.0
    for x, u, x1 in zip(states, controls, nxt):
        mj.reset(x)
        gap = max(gap, np.abs(mj.step(u) - x1).max())
    return float(gap)


def _gaps(mj: MujocoPlant, an: AnalyticPlant, xd: np.ndarray | None, steps: int, marks: dict) -> dict:
    """Run both plants ``steps`` samples from X0 (u = 0, or PD on ``xd``); gap at each mark."""
    xm, xa = mj.reset(X0), an.reset(X0)
    out = {}
    for k in range(steps):
        um = np.zeros(2) if xd is None else -PD_GAIN @ (xm - xd[k])
        ua = np.zeros(2) if xd is None else -PD_GAIN @ (xa - xd[k])
        xm, xa = mj.step(um), an.step(ua)
        for name, kk in marks.items():
            if k + 1 == kk:
                out[name] = float(np.abs(xm - xa).max())
    return out


def crosscheck(seed: int = 0, n_states: int = 1000, model_path=ARM_XML) -> dict:
    """Compare MuJoCo with (38)-(40); returns a JSON-ready dict with ``passed``.

    Parameters
    ----------
    seed : int
        Seed of the random states and controls (default 0).
    n_states : int
        Random states the model terms are compared at (default 1000).
    model_path : str or path-like
        The MJCF of the arm (default the paper arm's); it must be the arm of (38)-(40).

    Returns
    -------
    dict
        ``passed``, ``checks`` (name, value, tolerance, ok) and the per-integrator ``pairs``.
    """
    if int(n_states) != n_states or n_states < 1:
        raise ConfigError(f"n_states must be a positive integer, got {n_states!r}")
    rng = np.random.default_rng(seed)
    states = _random_states(rng, int(n_states))
    controls = rng.uniform(-20.0, 20.0, size=(int(n_states), 2))
    terms = _model_terms(states, model_path)

    steps_1s, steps_10s = round(1.0 / DT), round(10.0 / DT)
    xd = trajectories.single_task_schedule(steps_10s).xd_array()
    marks = {"step": 1, "1s": steps_1s, "10s": steps_10s}
    pairs = []
    for mj_name, an_name, role in PAIRS:
        mj = MujocoPlant(model_path, integrator=mj_name)
        an = AnalyticPlant(an_name, DT)
        open_loop = _gaps(mj, an, None, steps_10s, marks)
        pd = _gaps(mj, an, xd, steps_10s, marks)
        pairs.append({
            "mujoco": mj_name, "analytic": an_name, "role": role,
            "one_step": max(open_loop["step"], pd["step"]),
            "one_step_random": _one_step_random(mj, an, states, controls),
            "open_loop_1s": open_loop["1s"], "open_loop_10s": open_loop["10s"],
            "pd_1s": pd["1s"], "pd_10s": pd["10s"],
        })

    checks = [
        {"name": "max |M_mujoco - M(39)|", "value": terms["mass_matrix"], "tolerance": tolerances["mass_matrix"]},
        {"name": "max |qfrc_bias - N(40)|", "value": terms["bias"], "tolerance": tolerances["bias"]},
        {"name": "max |g_mujoco - g_analytic|", "value": terms["input_matrix"], "tolerance": tolerances["input_matrix"]},
    ]
    for p in pairs:
        if p["role"] != "match":
            continue
        tag = f"{p['mujoco']} vs {p['analytic']}"
        checks.append({"name": f"{tag}: one step from x0", "value": p["one_step"], "tolerance": tolerances["one_step"]})
        checks.append({"name": f"{tag}: one step, random states", "value": p["one_step_random"], "tolerance": tolerances["one_step"]})
        if p["mujoco"] == "rk4" and p["analytic"] == "rk4":
            checks.append({"name": f"{tag}: open loop 1 s", "value": p["open_loop_1s"], "tolerance": tolerances["rk4_1s"]})
            checks.append({"name": f"{tag}: PD 1 s", "value": p["pd_1s"], "tolerance": tolerances["rk4_1s"]})
        checks.append({"name": f"{tag}: PD 10 s", "value": p["pd_10s"], "tolerance": tolerances["pd_10s"]})
    for c in checks:
        c["ok"] = bool(np.isfinite(c["value"]) and c["value"] <= c["tolerance"])

    return {
        "seed": seed,
        "n_states": int(n_states),
        "model": str(model_path),
        "dt": DT,
        "mujoco_version": mujoco.__version__,
        "terms": terms,
        "pairs": pairs,
        "checks": checks,
        "tolerances": dict(tolerances),
        "passed": all(c["ok"] for c in checks),
    }


def format_table(result: dict) -> str:
    """The crosscheck result as a plain-text table.

    Parameters
    ----------
    result : dict
        What :func:`crosscheck` returned.

    Returns
    -------
    str
    """
    lines = [f"MuJoCo {result['mujoco_version']} vs analytic arm (38)-(40): seed {result['seed']}, "
             f"{result['n_states']} random states, dt = {result['dt']} s", ""]
    w = max(len(c["name"]) for c in result["checks"])
    lines.append(f"  {'check':<{w}}  {'value':>9}  {'tolerance':>9}")
    for c in result["checks"]:
        lines.append(f"  {c['name']:<{w}}  {c['value']:9.2e}  {c['tolerance']:9.0e}  {'ok' if c['ok'] else 'FAIL'}")
    lines += ["", "  state gap max|x_mujoco - x_analytic| (open loop u = 0 and PD u0 = -K e on eq (41), from x0 = [0, 1, 1, 0])"]
    head = ("mujoco", "analytic", "role", "1 step rnd", "1 step x0", "open 1 s", "open 10 s", "PD 1 s", "PD 10 s")
    lines.append("  " + f"{head[0]:<13}{head[1]:<9}{head[2]:<9}" + "".join(f"{h:>11}" for h in head[3:]))
    for p in result["pairs"]:
        vals = (p["one_step_random"], p["one_step"], p["open_loop_1s"], p["open_loop_10s"], p["pd_1s"], p["pd_10s"])
        lines.append("  " + f"{p['mujoco']:<13}{p['analytic']:<9}{p['role']:<9}" + "".join(f"{v:11.2e}" for v in vals))
    lines += ["", "  (reported, not held to a tolerance: contrast pairs and the 10 s open-loop gap -- the double",
              "   pendulum is chaotic, so round-off differences grow without bound)",
              f"passed: {'yes' if result['passed'] else 'NO'}"]
    return "\n".join(lines)
