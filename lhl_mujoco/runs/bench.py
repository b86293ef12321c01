"""``lhl-mujoco bench``: microseconds per controller step and closed-loop real-time factors.

Controller step = act + learn on the states of a real closed loop (the analytic arm under the
preset; at the largest L also the MuJoCo arm), timed after a warm-up (which also absorbs numba's
compile / cache load), for L = 0, 1, 3, 10 inner critic iterations, for both backends ('numpy'
reference, 'numba' kernels of fast.py): inside the loop, and replayed (:func:`time_controller`).
Each figure is the median over ``repeats`` timed blocks (and the best block: noise from other
load only adds time, so the minimum estimates the cost itself).  The real-time factor is simulated
time / wall time of a whole rollout (plant + controller + recording) on each plant.

The loop section (:func:`time_loop`) prices what runs around the controller: a bare Python loop of
``mj_step`` with the PD torque on the MuJoCo arm, :func:`~lhl_mujoco.runs.rollout.rollout` with
that PD controller (u0), and the ``stable`` closed loop at L = 10 (numba, callback route, every
trace recorded), interleaved block by block in one process; the figures are medians over the
blocks of each block's ratio to the bare loop, so load shared with other work cancels out.

``paper-hybrid`` with its literal laws diverges within a few steps (docs/deviations.md D4, D5,
D7), so it is benched with the repaired laws (BENCH_OVERRIDES); if the closed loop still
diverges (the 'replace' policy on the analytic arm does after ~770 steps) the episode restarts
from x0 with a fresh controller, and the restarts are reported.
"""
from __future__ import annotations

import platform
import time

import numpy as np

from lhl_mujoco.backends import attach
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.errors import ControllerDiverged, PlantDiverged
from lhl_mujoco.plants.plant import AnalyticPlant, MujocoPlant, make_plant
from lhl_mujoco.runs.baselines import PDController
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import single_task
from lhl_mujoco.runs.spec import RunSpec, run_spec

BENCH_OVERRIDES = {
    "paper-hybrid": {"critic.hidden_law": "normalized", "critic.inner_td": "recompute", "actor.hidden_law": "normalized"},
}
BACKENDS = ("numpy", "numba")


def bench_config(preset: str, L: int | None = None):
    ov = dict(BENCH_OVERRIDES.get(preset, {}))
    if L is not None:
        ov["critic.inner_iterations"] = int(L)
    return get_preset(preset).replace(**ov)


def time_controller(preset: str, L: int, steps: int = 2000, seed: int = 0, warmup: int = 200, backend: str = "numpy",
                    repeats: int = 9, plant: str = "analytic") -> dict:
    """Microseconds per act + learn, two ways (median over ``repeats`` blocks, after ``warmup``):

    * ``us_per_step``: inside a closed loop with the ``plant`` ('analytic': the numpy RK4 arm,
      'mujoco': the MJCF arm), whose step runs between the controller's calls (and evicts part
      of the CPU caches);
    * ``us_per_step_replay``: the transitions of that loop replayed through a fresh controller
      with nothing in between: the controller's own cost.  The replay repeats the loop's
      arithmetic exactly (same seed, same noise, act() returns the recorded u)."""
    cfg = bench_config(preset, L)
    plant_kind = plant
    plant = make_plant(plant_kind)
    xd = single_task(steps + warmup + 1).xd_array()
    x0 = np.array(PAPER_X0)
    errors = (ControllerDiverged, PlantDiverged, FloatingPointError)

    def fresh():
        return attach(LHLController(cfg, plant.n, plant.m, plant.input_matrix, seed), backend)

    ctrl, x = fresh(), plant.reset(x0)
    fast = ctrl.backend != "numpy"
    block = max(steps // repeats, 1)
    n_steps = block * repeats + warmup
    per_block, restarts, t_ctrl, n_in = [], 0, 0.0, 0
    record = []  # (x, x_d, u, x_next, x_d_next) per sample, None where the episode restarted
    for k in range(n_steps):
        t0 = time.perf_counter()
        try:
            u = ctrl.act(x, xd[k])
            t1 = time.perf_counter()
            x1 = plant.step(u)
            t2 = time.perf_counter()
            ctrl.learn(x, xd[k], u, x1, xd[k + 1])
            t3 = time.perf_counter()
        except errors:
            restarts += 1
            record.append(None)
            ctrl, x = fresh(), plant.reset(x0)
            continue
        record.append((x, xd[k], u, x1, xd[k + 1]))
        if k >= warmup:
            t_ctrl += (t1 - t0) + (t3 - t2)
            n_in += 1
            if n_in == block:
                per_block.append(1e6 * t_ctrl / block)
                t_ctrl, n_in = 0.0, 0
        x = x1
    replay, t_ctrl, n_in = [], 0.0, 0
    ctrl = fresh()
    for k, tr in enumerate(record):
        if tr is None:
            ctrl = fresh()
            continue
        t0 = time.perf_counter()
        try:
            ctrl.act(tr[0], tr[1])
            ctrl.learn(*tr)
        except errors:
            ctrl = fresh()
            continue
        t1 = time.perf_counter()
        if k >= warmup:
            t_ctrl += t1 - t0
            n_in += 1
            if n_in == block:
                replay.append(1e6 * t_ctrl / block)
                t_ctrl, n_in = 0.0, 0
    # the known-g(x) callback alone (plant code, called once per learn on the numpy path)
    t0 = time.perf_counter()
    for _ in range(200):
        plant.input_matrix(x)
    t_g = 1e6 * (time.perf_counter() - t0) / 200
    return {"preset": preset, "L": int(L), "backend": backend, "plant": plant_kind, "compiled": fast,
            "steps": block * len(per_block),
            "us_per_step": float(np.median(per_block)) if per_block else float("nan"),
            "us_per_step_blocks": per_block,
            "us_per_step_best": float(np.min(per_block)) if per_block else float("nan"),
            "us_per_step_replay": float(np.median(replay)) if replay else float("nan"),
            "us_per_step_replay_best": float(np.min(replay)) if replay else float("nan"),
            "us_per_step_replay_blocks": replay,
            "us_input_matrix": t_g, "restarts": restarts, "overrides": BENCH_OVERRIDES.get(preset, {})}


def realtime_factor(preset: str, plant_kind: str, steps: int = 3000, seed: int = 0, backend: str = "numpy") -> dict:
    ov = tuple(sorted(BENCH_OVERRIDES.get(preset, {}).items()))
    spec = RunSpec(label=preset, controller=preset, seed=seed, plant=plant_kind, steps=(steps,), overrides=ov, backend=backend)
    run_spec(RunSpec(label=preset, controller=preset, seed=seed, plant=plant_kind, steps=(50,), overrides=ov, backend=backend))  # warm-up / compile
    t0 = time.perf_counter()
    rec = run_spec(spec)
    wall = time.perf_counter() - t0
    done = steps if rec.diverged_at is None else int(rec.diverged_at) + 1
    return {"preset": preset, "plant": plant_kind, "backend": backend, "steps": done, "wall_s": wall,
            "realtime_factor": done * 0.01 / wall, "diverged_at": rec.diverged_at}


def compile_time() -> dict:
    """First-call cost of the numba kernels in this process (a cache load when fast.py's on-disk
    cache is warm, a full compile otherwise)."""
    out = {}
    for preset in ("stable", "paper-hybrid"):
        plant = AnalyticPlant()
        x = plant.reset(np.array(PAPER_X0))
        t0 = time.perf_counter()  # the controller binds (and compiles) its kernels when it is built
        ctrl = attach(LHLController(bench_config(preset, 1), plant.n, plant.m, plant.input_matrix, 0), "numba")
        u = ctrl.act(x, np.zeros(4))
        ctrl.learn(x, np.zeros(4), u, plant.step(u), np.zeros(4))
        out[preset] = time.perf_counter() - t0
    return out


#: the loop section's aims, as ratios to the bare mj_step + PD loop
LOOP_AIMS = {"u0": 1.5, "stable": 2.5}
LOOP_L = 10


def _bare_pd_loop(plant: MujocoPlant, xd: np.ndarray, K0: np.ndarray) -> np.ndarray:
    """The floor: u = -K0 (x - x_d) written to data.ctrl, one mj_step, the state recorded."""
    import mujoco

    m, d = plant.model, plant.data
    plant.reset(np.array(PAPER_X0))
    steps = len(xd) - 1
    X = np.empty((steps + 1, plant.n))
    X[0] = np.concatenate((d.qpos, d.qvel))
    for k in range(steps):
        d.ctrl[:] = -K0 @ (X[k] - xd[k])
        mujoco.mj_step(m, d)
        X[k + 1] = np.concatenate((d.qpos, d.qvel))
    return X


def time_loop(steps: int = 2000, blocks: int = 9, seed: int = 0, L: int = LOOP_L) -> dict:
    """Microseconds per 10 ms sample of three loops on the MuJoCo arm, interleaved in ``blocks``
    rounds of ``steps`` samples each (after one untimed round: numba's compile / cache load):

    * ``bare``: a Python loop of ``mj_step`` with the PD torque u0 (:func:`_bare_pd_loop`);
    * ``u0``: :func:`rollout` with :class:`~lhl_mujoco.runs.baselines.PDController` (data.ctrl route);
    * ``stable``: :func:`rollout` of the ``stable`` preset at L inner iterations on the numba
      backend, through the control callback, every trace recorded;
    * ``controller``: that closed loop's act() + learn() replayed through a fresh controller with
      nothing in between (the same arithmetic): 1 + its ratio is the floor of ``stable``'s ratio.

    Returns the per-block figures, their medians, and the median over blocks of each block's
    ratio to the bare loop (``ratio``), with the aims of :data:`LOOP_AIMS`."""
    if int(steps) != steps or steps < 1 or int(blocks) != blocks or blocks < 1:
        raise ValueError(f"steps and blocks must be positive integers, got {steps!r} and {blocks!r}")
    steps, blocks = int(steps), int(blocks)
    sched = single_task(steps)
    xd = sched.xd_array()
    cfg = bench_config("stable", L)
    pd = PDController()
    plant = MujocoPlant()
    backend = []
    last = {}

    def bare():
        t0 = time.perf_counter()
        _bare_pd_loop(plant, xd, pd.K)
        return time.perf_counter() - t0, None

    def u0():
        ctrl = PDController()
        t0 = time.perf_counter()
        rec = rollout(plant, ctrl, sched, seed=seed)
        return time.perf_counter() - t0, rec

    def stable():
        ctrl = attach(LHLController(cfg, plant.n, plant.m, plant.input_matrix, seed), "numba")
        backend.append(ctrl.backend)
        t0 = time.perf_counter()
        rec = rollout(plant, ctrl, sched, seed=seed, callback_route=True)
        wall = time.perf_counter() - t0
        last["rec"] = rec
        return wall, rec

    def controller():
        rec = last["rec"]
        X, U = rec.x, rec.u
        n = rec.valid_steps
        ctrl = attach(LHLController(cfg, plant.n, plant.m, plant.input_matrix, seed), "numba")
        xdn = sched.xd_next_array()
        t0 = time.perf_counter()
        for k in range(n):
            ctrl.act(X[k], xd[k], xdn[k])
            ctrl.learn(X[k], xd[k], U[k], X[k + 1], xdn[k])
        return (time.perf_counter() - t0) * steps / max(n, 1), None

    loops = {"bare": bare, "u0": u0, "stable": stable, "controller": controller}
    for f in loops.values():  # warm-up: compile / cache load, first touches
        f()
    us = {k: [] for k in loops}
    diverged = {}
    for b in range(blocks):
        names = ["bare", "u0", "stable"]
        names = names[b % 3:] + names[:b % 3] + ["controller"]  # rotate the order: no loop always runs first
        for name in names:
            wall, rec = loops[name]()
            us[name].append(1e6 * wall / steps)
            if rec is not None and rec.diverged_at is not None:
                diverged[name] = int(rec.diverged_at)
    ratio = {k: float(np.median([v / b for v, b in zip(us[k], us["bare"])])) for k in ("u0", "stable", "controller")}
    return {"steps": steps, "blocks": blocks, "L": int(L), "backend": backend[-1] if backend else None,
            "us_per_step": {k: float(np.median(v)) for k, v in us.items()},
            "us_per_step_best": {k: float(np.min(v)) for k, v in us.items()},
            "us_per_step_blocks": us, "ratio": ratio, "aims": dict(LOOP_AIMS),
            "met": {k: ratio[k] <= LOOP_AIMS[k] for k in LOOP_AIMS}, "diverged_at": diverged}


def format_loop(r: dict) -> list[str]:
    """The loop section of :func:`format_bench`."""
    us, best = r["us_per_step"], r["us_per_step_best"]
    be = r.get("backend") or "numba"
    fb = "" if be == "numba" else f"  (numba not available: ran on {be})"
    lines = [f"loop around the controller, MuJoCo arm, us per 10 ms sample (median of {r['blocks']} interleaved blocks of",
             f"{r['steps']} samples [best block]); ratio = median over blocks of loop / bare in the same block:",
             f"  {'loop':<58}{'us/step':>9}{'[best]':>9}{'ratio':>8}{'aim':>8}"]
    desc = {"bare": "bare Python loop: mj_step + PD torque, state recorded",
            "u0": "rollout, u0 PD controller (data.ctrl route)",
            "stable": f"rollout, stable L={r['L']} {be}, callback route, all traces" + fb,
            "controller": "  of which the controller alone (act + learn replayed)"}
    for k in ("bare", "u0", "stable", "controller"):
        if k not in us:
            continue
        if k == "bare":
            tail = f"{1.0:>7.2f}x{'':>8}"
        elif k == "controller":
            tail = f"{r['ratio'][k]:>7.2f}x{'':>8}  (stable's floor: {1 + r['ratio'][k]:.2f}x)"
        else:
            ok = "met" if r["met"][k] else "NOT met"
            tail = f"{r['ratio'][k]:>7.2f}x{'<= ' + format(r['aims'][k], 'g') + 'x':>8}  {ok}"
        dv = f"  (diverged at step {r['diverged_at'][k]})" if k in r.get("diverged_at", {}) else ""
        lines.append(f"  {desc[k]:<58}{us[k]:>9.1f}{best[k]:>9.1f}{tail}{dv}")
    return lines


def run_bench(presets=("stable", "paper-hybrid"), L_values=(0, 1, 3, 10), steps: int = 2000, backends=BACKENDS,
              repeats: int = 9) -> dict:
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    out = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "overrides": BENCH_OVERRIDES, "first_call_s": compile_time() if "numba" in backends else {},
           "controller": [], "closed_loop": []}
    out["loop"] = time_loop(steps, repeats)
    for p in presets:
        for L in L_values:
            for be in backends:
                out["controller"].append(time_controller(p, L, steps, backend=be, repeats=repeats))
    # the product's own loop: the MuJoCo arm between the calls
    out["controller_mujoco"] = [time_controller(p, max(L_values), steps, backend=be, repeats=repeats, plant="mujoco")
                                for p in presets for be in backends]
    for p in presets:
        for plant in ("mujoco", "analytic"):
            for be in backends:
                out["closed_loop"].append(realtime_factor(p, plant, max(steps, 1000), backend=be))
    return out


def format_bench(res: dict) -> str:
    lines = []
    if any(r.get("restarts") for r in res.get("controller", []) + res.get("controller_mujoco", [])):
        lines.append("note: MuJoCo's 'Nan, Inf or huge value in QACC' warnings, if printed above, are the repaired paper-hybrid "
                     "episodes diverging; each is counted under 'restarts' and its episode restarts from x0")
    for p, ov in res.get("overrides", {}).items():
        lines.append(f"note: {p} benched with " + ", ".join(f"{k}={v!r}" for k, v in ov.items())
                     + " (the literal laws diverge within a few steps)")
    if res.get("first_call_s"):
        lines.append("numba first call (compile, or load from cache): "
                     + ", ".join(f"{k} {v:.2f} s" for k, v in res["first_call_s"].items()))
    rows = {}
    for r in res["controller"]:
        rows.setdefault((r["preset"], r["L"]), {})[r["backend"]] = r
    bes = sorted({r["backend"] for r in res["controller"]}, key=BACKENDS.index)
    lines += ["controller step (act + learn), us/step, median of blocks (for numba also the best block, in",
              "brackets: timing noise from other load only ever adds time):",
              "  loop: inside the closed loop with the analytic arm (its numpy RK4 step runs between the calls);",
              "  replay: the same transitions replayed with nothing in between (the controller's own cost)",
              f"  {'preset':<14}{'L':>4}" + "".join(f"{b + ' ' + w:>14}" for b in bes for w in ("loop", "replay"))
              + f"{'speed-up':>10}{'g(x) us':>9}{'restarts':>10}"]
    for (p, L), d in rows.items():
        vals = [d[b][key] if b in d else float("nan") for b in bes for key in ("us_per_step", "us_per_step_replay")]
        su = vals[0] / vals[-2] if len(vals) > 2 else float("nan")  # numpy loop / numba loop
        cells = []
        for b in bes:
            for key in ("us_per_step", "us_per_step_replay"):
                v = d[b][key] if b in d else float("nan")
                best = d[b].get(key + "_best") if b in d and b == "numba" else None
                cells.append(f"{v:>7.1f} [{best:>4.1f}]" if best is not None else f"{v:>14.1f}")
        fb = "" if all(d[b]["compiled"] for b in bes if b == "numba") else "  (numba fell back to numpy)"
        lines.append(f"  {p:<14}{L:>4}" + "".join(f"{c:>14}" for c in cells) + f"{su:>9.1f}x"
                     + f"{next(iter(d.values()))['us_input_matrix']:>9.1f}" + f"{max(r['restarts'] for r in d.values()):>10}" + fb)
    if res.get("controller_mujoco"):
        lines.append("controller step (act + learn) inside the closed loop with the MuJoCo arm, us/step:")
        for r in res["controller_mujoco"]:
            lines.append(f"  {r['preset']:<14}{r['L']:>4}  {r['backend']:<6} loop {r['us_per_step']:>8.1f} [{r.get('us_per_step_best', float('nan')):.1f}]"
                         f"   replay {r['us_per_step_replay']:>8.1f} [{r.get('us_per_step_replay_best', float('nan')):.1f}]   restarts {r['restarts']}")
    if res.get("loop"):
        lines += format_loop(res["loop"])
    lines += ["closed loop (plant + controller + record, default L of the preset):",
              f"  {'preset':<14}{'plant':<10}{'backend':<8}{'steps':>7}{'wall s':>9}{'x real time':>13}"]
    for r in res["closed_loop"]:
        dv = "" if r.get("diverged_at") is None else f"  (diverged at step {r['diverged_at']})"
        lines.append(f"  {r['preset']:<14}{r['plant']:<10}{r['backend']:<8}{r['steps']:>7}{r['wall_s']:>9.2f}{r['realtime_factor']:>13.1f}{dv}")
    return "\n".join(lines)
