"""``lhl-mujoco bench``: what a sample costs, as ratios measured in one process.

Sections (each a function returning a dict, formatted by :func:`format_bench`):

* :func:`time_loop` -- the paper arm: a bare Python loop of ``mj_step`` with the PD torque, the
  rollout of u0 (PDController) and of ``stable`` at L = 10 (callback route, every trace
  recorded), and stable's act + learn replayed alone; interleaved block by block, each block's
  ratio to the bare loop of the same block, the median over blocks (load shared with other work
  cancels out).  Aims :data:`LOOP_AIMS`.
* :func:`time_arms` -- the same closed loop (bare, u0, stable at L = 0 and L = 10) on four arms
  of growing size (:data:`ARMS`: the paper arm, models/three_link_arm.xml, dm_control's Kinova Jaco
  with six torque motors, models/seven_link_arm.xml), with the critic's feature count p and the
  growth exponent of the controller's cost in p (least squares on log-log).  Aims :data:`ARM_AIMS`.
* :func:`time_controller` -- act + learn per preset, L and backend, inside the closed loop and
  replayed, for the compiled step against the reference (the speed-up of compiling).
* :func:`time_linalg` -- each hand-written linear-algebra primitive of the compiled step against
  the numpy function numba compiles for the same job (the measurement that keeps it).
* :func:`realtime_factor` -- simulated time / wall time of whole runs.

``paper-hybrid`` with its literal laws diverges within a few steps (docs/deviations.md D4, D5,
D7), so it is benched with the repaired laws (BENCH_OVERRIDES); if the closed loop still
diverges the episode restarts from x0 with a fresh controller, and the restarts are reported.
"""
from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from numba import njit

from lhl_mujoco.backends import numba_step  # registers the compiled primitives time_linalg calls
from lhl_mujoco.core import linalg
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.errors import ConfigError, ControllerDiverged, PlantDiverged
from lhl_mujoco.plants.model import ARM_XML, MODELS_DIR
from lhl_mujoco.plants.plant import AnalyticPlant, MujocoPlant, make_plant
from lhl_mujoco.runs.baselines import PDController
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import DecayingSinusoid, ReferenceSchedule, Task, single_task_schedule
from lhl_mujoco.runs.spec import RunSpec, run_spec

BENCH_OVERRIDES = {
    "paper-hybrid": {"critic.hidden_law": "normalized", "critic.inner_td": "recompute", "actor.hidden_law": "normalized"},
}
BACKENDS = ("numpy", "numba")
#: the loop section's aims, as ratios to the bare mj_step + PD loop (paper arm)
LOOP_AIMS = {"u0": 1.5, "stable": 2.5}
LOOP_L = 10
#: the arms section's aims for stable at L = 10, as ratios to each arm's bare loop
ARM_AIMS = {"paper arm": 2.5, "6-DoF Jaco": 10.0, "7-DoF chain": 12.0}


def bench_config(preset: str, L: int | None = None):
    ov = dict(BENCH_OVERRIDES.get(preset, {}))
    if L is not None:
        ov["critic.inner_iterations"] = int(L)
    return get_preset(preset).replace(**ov)


# ----------------------------------------------------------------------------- the arms
def jaco_six_dof_xml(folder) -> Path:
    """dm_control's Kinova Jaco arm (``third_party/kinova/jaco_arm.xml``: six hinge joints, no
    actuators) with a torque motor on every joint and one RK4 step per 10 ms sample, edited with
    MjSpec and written to ``folder`` (its meshes stay where dm_control keeps them)."""
    import dm_control

    src = Path(dm_control.__file__).parent / "third_party" / "kinova" / "jaco_arm.xml"
    spec = mujoco.MjSpec.from_file(str(src))
    spec.meshdir = str(src.parent / "meshes_decimated")
    spec.option.timestep = 0.01
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    for j in spec.joints:
        a = spec.add_actuator()
        a.name, a.target, a.trntype = f"motor_{j.name}", j.name, mujoco.mjtTrn.mjTRN_JOINT
    path = Path(folder) / "jaco_six_dof.xml"
    path.write_text(spec.to_xml())
    return path


def _arm_paths(folder):
    return {"paper arm": ARM_XML, "three-link": MODELS_DIR / "three_link_arm.xml", "6-DoF Jaco": jaco_six_dof_xml(folder),
            "7-DoF chain": MODELS_DIR / "seven_link_arm.xml"}


#: the arms of :func:`time_arms`, smallest first
ARMS = ("paper arm", "three-link", "6-DoF Jaco", "7-DoF chain")


def arm_setup(name: str, path, L: int, preset: str = "stable"):
    """(plant, ``preset``'s config for it (default stable), the reference schedule's task, x0) for arm ``name``.

    The paper arm runs the preset as it is.  Another arm gets Q = I and R = 1e-4 I of its size,
    u0's per-joint gains by the inertia rule of docs/deviations.md D29 (kd_j = 0.5 / (M^-1(q0)_jj dt),
    kp_j = 20 kd_j) and the probing noise scaled by lambda_min(M(q0)) / 0.17; the reference is a
    slowly decaying sinusoid of 0.3 rad on every joint around q0 (the middle of a limited joint's range)."""
    if name == "paper arm":
        plant = MujocoPlant()
        return plant, bench_config(preset, L), single_task_schedule(1).tasks[0].reference, np.array(PAPER_X0)
    with np.errstate(all="ignore"):
        plant = MujocoPlant(path, g_source="mujoco")
    m = plant.model
    nq = m.nq
    q0 = np.where(m.jnt_limited[:nq] > 0, m.jnt_range[:nq].mean(axis=1), 0.0)
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    M = np.zeros((nq, nq))
    mujoco.mj_fullM(m, d, M)
    kd = 0.5 / (np.diag(np.linalg.inv(M)) * plant.dt)
    lam = float(np.linalg.eigvalsh(M)[0])
    cfg = bench_config(preset, L).replace(Q=(1.0,) * (2 * nq), R=(1e-4,) * nq, kp=tuple(20.0 * kd), kd=tuple(kd),
                                            noise_std=1.0 * lam / 0.17)
    ref = DecayingSinusoid(frequency=1.0, decay=0.05, amplitude=(0.3,) * nq,
                           phase=tuple(0.0 if i % 2 == 0 else np.pi / 2 for i in range(nq)), offset=tuple(q0))
    x0 = np.concatenate([ref(0.0)[:nq], np.zeros(nq)])
    return plant, cfg, ref, x0


def _bare_pd_loop(plant: MujocoPlant, xd: np.ndarray, K0: np.ndarray, x0) -> np.ndarray:
    """The floor: u = -K0 (x - x_d) written to data.ctrl, one mj_step, the state recorded."""
    m, d = plant.model, plant.data
    plant.reset(np.asarray(x0, float))
    steps = len(xd) - 1
    X = np.empty((steps + 1, plant.n))
    X[0] = np.concatenate((d.qpos, d.qvel))
    for k in range(steps):
        d.ctrl[:] = -K0 @ (X[k] - xd[k])
        for _ in range(plant.substeps):
            mujoco.mj_step(m, d)
        X[k + 1] = np.concatenate((d.qpos, d.qvel))
    return X


def _interleaved(loops: dict, blocks: int, steps: int):
    """Run each loop ``blocks`` times in rotating order (after one untimed round); us per sample."""
    for f in loops.values():  # warm-up: compile / cache load, first touches
        f()
    us = {k: [] for k in loops}
    diverged = {}
    names = [k for k in loops if k != "controller"]
    for b in range(blocks):
        order = names[b % len(names):] + names[:b % len(names)] + (["controller"] if "controller" in loops else [])
        for name in order:
            wall, rec = loops[name]()
            us[name].append(1e6 * wall / steps)
            if rec is not None and rec.diverged_at is not None:
                diverged[name] = int(rec.diverged_at)
    return us, diverged


def _closed_loops(plant, cfg_of, ref, x0, steps, seed, Ls, backend="numba"):
    """The loops of one arm: bare, u0, stable at each L (callback route, every trace), and each
    stable's act + learn replayed alone."""
    sched = ReferenceSchedule((Task(ref, steps),))
    xd, xdn = sched.xd_array(), sched.xd_next_array()
    base = cfg_of(Ls[0])
    pd = PDController(plant.n, plant.m, base.kp, base.kd, np.diag(base.Q), np.diag(base.R))
    last = {}

    def bare():
        t0 = time.perf_counter()
        _bare_pd_loop(plant, xd, pd.K, x0)
        return time.perf_counter() - t0, None

    def u0():
        t0 = time.perf_counter()
        rec = rollout(plant, pd, sched, x0, seed=seed, callback_route=True)
        return time.perf_counter() - t0, rec

    loops = {"bare": bare, "u0": u0}
    for L in Ls:
        cfg = cfg_of(L)

        def stable(cfg=cfg, L=L):
            ctrl = LHLController(cfg, plant, seed, backend=backend)
            t0 = time.perf_counter()
            rec = rollout(plant, ctrl, sched, x0, seed=seed, callback_route=True)
            wall = time.perf_counter() - t0
            last[L] = (rec, ctrl.cfeat.dim, ctrl.state.sums.dim if ctrl.state.sums is not None else ctrl.cfeat.dim)
            return wall, rec

        def controller(cfg=cfg, L=L):
            rec = last[L][0]
            X, U, n = rec.x, rec.u, rec.valid_steps
            ctrl = LHLController(cfg, plant, seed, backend=backend)
            t0 = time.perf_counter()
            for k in range(n):
                ctrl.act(X[k], xd[k])
                ctrl.learn(X[k], xd[k], U[k], X[k + 1], xdn[k])
            return (time.perf_counter() - t0) * steps / max(n, 1), None

        loops[f"stable L={L}"] = stable
        loops[f"controller L={L}"] = controller
    return loops, last


def time_loop(steps: int = 2000, blocks: int = 9, seed: int = 0, L: int = LOOP_L) -> dict:
    """Microseconds per 10 ms sample of the loops of :func:`_closed_loops` on the paper arm, stable
    at L inner iterations; ratios to the bare loop of the same block, median over blocks, with the
    aims of :data:`LOOP_AIMS`."""
    if int(steps) != steps or steps < 1 or int(blocks) != blocks or blocks < 1:
        raise ConfigError(f"steps and blocks must be positive integers, got {steps!r} and {blocks!r}")
    steps, blocks = int(steps), int(blocks)
    plant = MujocoPlant()
    loops, _ = _closed_loops(plant, lambda L: bench_config("stable", L), single_task_schedule(1).tasks[0].reference,
                             np.array(PAPER_X0), steps, seed, (int(L),))
    loops = {"bare": loops["bare"], "u0": loops["u0"], "stable": loops[f"stable L={L}"], "controller": loops[f"controller L={L}"]}
    us, diverged = _interleaved(loops, blocks, steps)
    ratio = {k: float(np.median([v / b for v, b in zip(us[k], us["bare"])])) for k in ("u0", "stable", "controller")}
    return {"steps": steps, "blocks": blocks, "L": int(L), "backend": "numba", "load_average": os.getloadavg(),
            "us_per_step": {k: float(np.median(v)) for k, v in us.items()},
            "us_per_step_best": {k: float(np.min(v)) for k, v in us.items()},
            "us_per_step_blocks": us, "ratio": ratio, "aims": dict(LOOP_AIMS),
            "met": {k: ratio[k] <= LOOP_AIMS[k] for k in LOOP_AIMS}, "diverged_at": diverged}


def time_arms(steps: int = 2000, blocks: int = 5, seed: int = 0, Ls=(0, 10), arms=ARMS, preset: str = "stable") -> dict:
    """:func:`_closed_loops` on each arm of :data:`ARMS` (its own process-local blocks, interleaved);
    per arm the us per sample and ratio to its bare loop, the critic's p and the p_free features its
    LSPE fits (fewer with critic.ee_block 'u0', D33), and over the arms the growth exponent of the
    controller's cost (``preset``'s loop minus bare, and act + learn alone) in p.  The rows keep the
    name 'stable L=..' whatever ``preset`` (default stable) runs."""
    if int(steps) != steps or steps < 1 or int(blocks) != blocks or blocks < 1:
        raise ConfigError(f"steps and blocks must be positive integers, got {steps!r} and {blocks!r}")
    steps, blocks = int(steps), int(blocks)
    rows = []
    with tempfile.TemporaryDirectory(prefix="lhl-bench-") as tmp:
        paths = _arm_paths(tmp)
        for name in arms:
            plant, cfg, ref, x0 = arm_setup(name, paths[name], Ls[0], preset)
            loops, last = _closed_loops(plant, lambda L, cfg=cfg: cfg.replace(**{"critic.inner_iterations": int(L)}),
                                        ref, x0, steps, seed, tuple(int(v) for v in Ls))
            us, diverged = _interleaved(loops, blocks, steps)
            ratio = {k: float(np.median([v / b for v, b in zip(us[k], us["bare"])])) for k in us if k != "bare"}
            rows.append({"arm": name, "joints": plant.m, "p": int(last[Ls[0]][1]), "p_free": int(last[Ls[0]][2]),
                         "model": str(paths[name].name),
                         "us_per_step": {k: float(np.median(v)) for k, v in us.items()},
                         "us_per_step_best": {k: float(np.min(v)) for k, v in us.items()},
                         "ratio": ratio, "diverged_at": diverged})
    fits = {}
    ps = np.array([r["p"] for r in rows], float)
    for L in Ls:
        for what, cost in (("loop", lambda r, L=L: r["us_per_step"][f"stable L={L}"] - r["us_per_step"]["bare"]),
                           ("controller", lambda r, L=L: r["us_per_step"][f"controller L={L}"])):
            c = np.array([max(cost(r), 1e-3) for r in rows])
            fits[f"{what} L={L}"] = float(np.polyfit(np.log(ps), np.log(c), 1)[0]) if len(rows) > 1 else float("nan")
    met = {r["arm"]: r["ratio"][f"stable L={max(Ls)}"] <= ARM_AIMS[r["arm"]] for r in rows if r["arm"] in ARM_AIMS}
    return {"steps": steps, "blocks": blocks, "Ls": [int(v) for v in Ls], "preset": preset, "load_average": os.getloadavg(), "arms": rows,
            "exponent": fits, "aims": dict(ARM_AIMS), "met": met}


# ----------------------------------------------------------------------------- the controller alone
def time_controller(preset: str, L: int, steps: int = 2000, seed: int = 0, warmup: int = 200, backend: str = "numpy",
                    repeats: int = 9, plant: str = "analytic") -> dict:
    """Microseconds per act + learn, two ways (median over ``repeats`` blocks, after ``warmup``):

    * ``us_per_step``: inside a closed loop with the ``plant`` ('analytic': the numpy RK4 arm,
      'mujoco': the MJCF arm), whose step runs between the controller's calls (and evicts part
      of the CPU caches);
    * ``us_per_step_replay``: the transitions of that loop replayed through a fresh controller
      with nothing in between: the controller's own cost."""
    cfg = bench_config(preset, L)
    plant_kind = plant
    plant = make_plant(plant_kind)
    xd = single_task_schedule(steps + warmup + 1).xd_array()
    x0 = np.array(PAPER_X0)
    errors = (ControllerDiverged, PlantDiverged, FloatingPointError)

    def fresh():
        return LHLController(cfg, plant, seed, backend=backend)

    ctrl, x = fresh(), plant.reset(x0)
    block = max(steps // repeats, 1)
    n_steps = block * repeats + warmup
    per_block, restarts, t_ctrl, n_in = [], 0, 0.0, 0
    record = []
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
    return {"preset": preset, "L": int(L), "backend": backend, "plant": plant_kind, "p": int(ctrl.cfeat.dim),
            "steps": block * len(per_block),
            "us_per_step": float(np.median(per_block)) if per_block else float("nan"),
            "us_per_step_best": float(np.min(per_block)) if per_block else float("nan"),
            "us_per_step_replay": float(np.median(replay)) if replay else float("nan"),
            "us_per_step_replay_best": float(np.min(replay)) if replay else float("nan"),
            "restarts": restarts, "overrides": BENCH_OVERRIDES.get(preset, {})}


def realtime_factor(preset: str, plant_kind: str, steps: int = 3000, seed: int = 0, backend: str = "numba") -> dict:
    ov = tuple(sorted(BENCH_OVERRIDES.get(preset, {}).items()))
    spec = RunSpec(label=preset, controller=preset, seed=seed, plant=plant_kind, steps=(steps,), overrides=ov, backend=backend)
    run_spec(RunSpec(label=preset, controller=preset, seed=seed, plant=plant_kind, steps=(50,), overrides=ov, backend=backend))  # warm-up
    t0 = time.perf_counter()
    rec = run_spec(spec)
    wall = time.perf_counter() - t0
    done = steps if rec.diverged_at is None else int(rec.diverged_at) + 1
    return {"preset": preset, "plant": plant_kind, "backend": backend, "steps": done, "wall_s": wall,
            "realtime_factor": done * 0.01 / wall, "diverged_at": rec.diverged_at}


def compile_time() -> dict:
    """First-call cost of the compiled step in this process (a cache load when the on-disk cache is
    warm, a full compile otherwise), per preset family."""
    out = {}
    for preset in ("stable", "paper-hybrid"):
        plant = AnalyticPlant()
        x = plant.reset(np.array(PAPER_X0))
        t0 = time.perf_counter()
        ctrl = LHLController(bench_config(preset, 1), plant, 0)
        u = ctrl.act(x, np.zeros(4))
        ctrl.learn(x, np.zeros(4), u, plant.step(u), np.zeros(4))
        out[preset] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------- linear algebra
def _repeat(body):
    """A compiled ``f(*args, reps)`` that runs ``body(*args)`` reps times."""
    inner = njit(body)

    @njit
    def run(a, b, c, d, reps):
        for _ in range(reps):
            inner(a, b, c, d)
    return run


def _np_rank1(M, R, x, y):
    M += np.outer(x, x)


def _np_solves(M, R, x, y):
    y[:] = np.linalg.solve(R, np.linalg.solve(R.T, x))


def _hand_update(M, R, x, y):
    y[:] = 1e-3 * x
    linalg.chol_update(R, y)


# each pair: the hand-written primitive (compiled) and numba's numpy for the same job
_PAIRS = {
    "cholesky: the refresh, hand loop (below 64)": (
        _repeat(lambda M, R, x, y: numba_step.cholesky_loop(M, 0.0, R)), _repeat(lambda M, R, x, y: np.linalg.cholesky(M))),
    "cholesky: the refresh, LAPACK dpotrf (from 64)": (
        _repeat(lambda M, R, x, y: numba_step.cholesky_lapack(M, 0.0, R)), _repeat(lambda M, R, x, y: np.linalg.cholesky(M))),
    "cho_solve: two triangular solves (each inner step)": (
        _repeat(lambda M, R, x, y: linalg.cho_solve(R, x, y)), _repeat(_np_solves)),
    "gemv: S_phidphi w + S_phiL (each inner step)": (
        _repeat(lambda M, R, x, y: linalg.gemv(M, x, x, y)), _repeat(lambda M, R, x, y: M @ x + x)),
    "rank1: a forgetting sum, S <- S + phi phi^T": (
        _repeat(lambda M, R, x, y: linalg.rank1(M, 1.0, x, x)), _repeat(_np_rank1)),
    "chol_update: the factor's rank-one update (vs refactoring)": (
        _repeat(_hand_update), _repeat(lambda M, R, x, y: np.linalg.cholesky(M))),
    "matvec: u0 = -K0 e, m x n": (
        _repeat(lambda M, R, x, y: linalg.matvec(M, x, y)), _repeat(lambda M, R, x, y: M @ x)),
}


def time_linalg(sizes=(45, 91, 325, 435), repeats: int = 7) -> dict:
    """us per call of each hand-written primitive of the compiled step (lhl_mujoco.core.linalg,
    compiled by lhl_mujoco.backends.numba_step) against the numpy function numba compiles for the
    same job, both called from compiled code, at the critic sizes p of the four arms (u0's
    matvec at m x n = joints x 2 joints)."""
    rows = []
    for name, (hand, lib) in _PAIRS.items():
        for p in sizes:
            rng = np.random.default_rng(p)
            if name.startswith("matvec"):
                nq = {45: 2, 91: 3, 325: 6, 435: 7}.get(p, 2)
                args = (rng.standard_normal((nq, 2 * nq)), np.zeros((1, 1)), rng.standard_normal(2 * nq), np.zeros(nq))
                size = f"{nq}x{2 * nq}"
            else:
                A = rng.standard_normal((p, p + 2))
                M = A @ A.T / p + np.eye(p)
                R = np.ascontiguousarray(np.linalg.cholesky(M).T)
                args = (M, R, rng.standard_normal(p), np.zeros(p))
                size = str(p)
            t = []
            for fn in (hand, lib):
                reps = max(20, int(3e6 / (p * p * (p if "cholesky" in name or "refactor" in name else 1))))
                a = tuple(v.copy() for v in args)
                fn(*a, 1)  # compile
                best = []
                for _ in range(repeats):
                    a = tuple(v.copy() for v in args)
                    t0 = time.perf_counter()
                    fn(*a, reps)
                    best.append(1e6 * (time.perf_counter() - t0) / reps)
                t.append(float(np.median(best)))
            rows.append({"primitive": name, "size": size, "hand_us": t[0], "numpy_us": t[1], "pays": t[0] < t[1]})
    return {"rows": rows, "load_average": os.getloadavg()}


def run_bench(presets=("stable", "paper-hybrid"), L_values=(0, 1, 3, 10), steps: int = 2000, backends=BACKENDS,
              repeats: int = 9, arms: bool = True) -> dict:
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ConfigError(f"steps must be a positive integer, got {steps!r}")
    if isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1:
        raise ConfigError(f"repeats must be a positive integer, got {repeats!r}")
    out = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "cpus": os.cpu_count(), "load_average_start": os.getloadavg(),
           "overrides": BENCH_OVERRIDES, "first_call_s": compile_time() if "numba" in backends else {},
           "controller": [], "closed_loop": []}
    out["loop"] = time_loop(steps, repeats)
    if arms:
        out["arms"] = time_arms(steps, max(repeats // 2, 1))
    for p in presets:
        for L in L_values:
            for be in backends:
                out["controller"].append(time_controller(p, L, steps, backend=be, repeats=repeats))
    out["controller_mujoco"] = [time_controller(p, max(L_values), steps, backend=be, repeats=repeats, plant="mujoco")
                                for p in presets for be in backends]
    out["linalg"] = time_linalg()
    for p in presets:
        for plant in ("mujoco", "analytic"):
            for be in backends:
                out["closed_loop"].append(realtime_factor(p, plant, max(steps, 1000), backend=be))
    out["load_average_end"] = os.getloadavg()
    return out


# ----------------------------------------------------------------------------- formatting
def _load(la) -> str:
    return "load average " + " / ".join(f"{v:.2f}" for v in la) + " (1 / 5 / 15 min)"


def format_loop(r: dict) -> list[str]:
    """The loop section of :func:`format_bench`."""
    us, best = r["us_per_step"], r["us_per_step_best"]
    lines = [f"loop around the controller, paper arm (MuJoCo), us per 10 ms sample (median of {r['blocks']} interleaved blocks of",
             f"{r['steps']} samples [best block]); ratio = median over blocks of loop / bare in the same block; {_load(r['load_average'])}:",
             f"  {'loop':<58}{'us/step':>9}{'[best]':>9}{'ratio':>8}{'aim':>8}"]
    desc = {"bare": "bare Python loop: mj_step + PD torque, state recorded",
            "u0": "rollout, u0 PD controller (callback route)",
            "stable": f"rollout, stable L={r['L']} {r.get('backend', 'numba')}, callback route, all traces",
            "controller": "  the controller alone (act + learn from Python, replayed)"}
    for k in ("bare", "u0", "stable", "controller"):
        if k not in us:
            continue
        if k == "bare":
            tail = f"{1.0:>7.2f}x{'':>8}"
        elif k == "controller":
            tail = f"{r['ratio'][k]:>7.2f}x{'':>8}  (the Python route's floor: {1 + r['ratio'][k]:.2f}x)"
        else:
            ok = "met" if r["met"][k] else "NOT met"
            tail = f"{r['ratio'][k]:>7.2f}x{'<= ' + format(r['aims'][k], 'g') + 'x':>8}  {ok}"
        dv = f"  (diverged at step {r['diverged_at'][k]})" if k in r.get("diverged_at", {}) else ""
        lines.append(f"  {desc[k]:<58}{us[k]:>9.1f}{best[k]:>9.1f}{tail}{dv}")
    return lines


def format_arms(r: dict) -> list[str]:
    """The arms section: one row per arm, us per sample and ratio to its bare loop."""
    Ls = r["Ls"]
    head = f"  {'arm':<14}{'joints':>7}{'p':>6}{'p_free':>7}{'bare us':>9}{'u0':>14}" + "".join(f"{'stable L=' + str(L):>16}" for L in Ls) \
        + "".join(f"{'ctrl L=' + str(L):>10}" for L in Ls) + f"{'aim':>8}"
    preset = r.get("preset", "stable")
    lines = [f"arms: the closed loop (callback route, every trace; {preset} on the compiled step, its rows named stable) against a bare "
             "mj_step + PD",
             f"loop on the same model, us per sample and ratio to that bare loop (median of {r['blocks']} interleaved blocks of",
             f"{r['steps']} samples); ctrl = act + learn replayed alone, us; {_load(r['load_average'])}:", head]
    for a in r["arms"]:
        us, ra = a["us_per_step"], a["ratio"]
        cells = f"{us['u0']:>7.1f} {ra['u0']:>5.2f}x" + "".join(f"{us[f'stable L={L}']:>9.1f} {ra[f'stable L={L}']:>5.2f}x" for L in Ls)
        ctrl = "".join(f"{us[f'controller L={L}']:>10.1f}" for L in Ls)
        aim = ARM_AIMS.get(a["arm"])
        met = "" if aim is None else f"{'<= ' + format(aim, 'g') + 'x':>8} {'met' if r['met'][a['arm']] else 'NOT met'}"
        dv = f"  (diverged: {a['diverged_at']})" if a.get("diverged_at") else ""
        lines.append(f"  {a['arm']:<14}{a['joints']:>7}{a['p']:>6}{a.get('p_free', a['p']):>7}{us['bare']:>9.1f} {cells}{ctrl}{met}{dv}")
    ex = r["exponent"]
    lines.append("  growth exponent in p (least squares of log cost on log p over the arms): "
                 + ", ".join(f"{k} {v:.2f}" for k, v in ex.items()) + "  (loop = stable - bare)")
    return lines


def format_linalg(r: dict) -> list[str]:
    lines = ["linear algebra of the compiled step: the hand-written primitive against numba's numpy for the same job, us per call,",
             f"both from compiled code; {_load(r['load_average'])}:",
             f"  {'primitive':<44}{'size':>6}{'hand':>10}{'numpy':>10}  pays"]
    for row in r["rows"]:
        lines.append(f"  {row['primitive']:<44}{row['size']:>6}{row['hand_us']:>10.3f}{row['numpy_us']:>10.3f}  "
                     f"{'yes' if row['pays'] else 'no'} ({row['numpy_us'] / max(row['hand_us'], 1e-12):.1f}x)")
    return lines


def format_bench(res: dict) -> str:
    lines = [f"machine: {res.get('machine')}, {res.get('cpus')} CPUs, python {res.get('python')}; "
             f"{_load(res['load_average_start'])} at the start" if "load_average_start" in res else ""]
    if any(r.get("restarts") for r in res.get("controller", []) + res.get("controller_mujoco", [])):
        lines.append("note: MuJoCo's 'Nan, Inf or huge value in QACC' warnings, if printed above, are the repaired paper-hybrid "
                     "episodes diverging; each is counted under 'restarts' and its episode restarts from x0")
    for p, ov in res.get("overrides", {}).items():
        lines.append(f"note: {p} benched with " + ", ".join(f"{k}={v!r}" for k, v in ov.items())
                     + " (the literal laws diverge within a few steps)")
    if res.get("first_call_s"):
        lines.append("compiled step, first call (compile, or load from the on-disk cache): "
                     + ", ".join(f"{k} {v:.2f} s" for k, v in res["first_call_s"].items()))
    if res.get("loop"):
        lines += format_loop(res["loop"])
    if res.get("arms"):
        lines += format_arms(res["arms"])
    if res.get("controller"):
        rows = {}
        for r in res["controller"]:
            rows.setdefault((r["preset"], r["L"]), {})[r["backend"]] = r
        bes = sorted({r["backend"] for r in res["controller"]}, key=BACKENDS.index)
        lines += ["controller step (act + learn), us/step, median of blocks [best block]:",
                  "  loop: inside the closed loop with the analytic arm (its numpy RK4 step runs between the calls);",
                  "  replay: the same transitions replayed with nothing in between (the controller's own cost)",
                  f"  {'preset':<14}{'L':>4}{'p':>5}" + "".join(f"{b + ' ' + w:>16}" for b in bes for w in ("loop", "replay"))
                  + f"{'speed-up':>10}{'restarts':>10}"]
        for (p, L), d in rows.items():
            cells, vals = [], []
            for b in bes:
                for key in ("us_per_step", "us_per_step_replay"):
                    v, best = d[b][key], d[b][key + "_best"]
                    vals.append(v)
                    cells.append(f"{v:>8.1f} [{best:>5.1f}]")
            su = vals[0] / vals[-2] if len(vals) > 2 else float("nan")
            lines.append(f"  {p:<14}{L:>4}{next(iter(d.values()))['p']:>5}" + "".join(f"{c:>16}" for c in cells) + f"{su:>9.1f}x"
                         + f"{max(r['restarts'] for r in d.values()):>10}")
    if res.get("controller_mujoco"):
        lines.append("controller step (act + learn) inside the closed loop with the MuJoCo arm, us/step:")
        for r in res["controller_mujoco"]:
            lines.append(f"  {r['preset']:<14}{r['L']:>4}  {r['backend']:<6} loop {r['us_per_step']:>8.1f} [{r['us_per_step_best']:.1f}]"
                         f"   replay {r['us_per_step_replay']:>8.1f} [{r['us_per_step_replay_best']:.1f}]   restarts {r['restarts']}")
    if res.get("linalg"):
        lines += format_linalg(res["linalg"])
    if res.get("closed_loop"):
        lines += ["closed loop (plant + controller + record, default L of the preset):",
                  f"  {'preset':<14}{'plant':<10}{'backend':<8}{'steps':>7}{'wall s':>9}{'x real time':>13}"]
        for r in res["closed_loop"]:
            dv = "" if r.get("diverged_at") is None else f"  (diverged at step {r['diverged_at']})"
            lines.append(f"  {r['preset']:<14}{r['plant']:<10}{r['backend']:<8}{r['steps']:>7}{r['wall_s']:>9.2f}{r['realtime_factor']:>13.1f}{dv}")
    if "load_average_end" in res:
        lines.append(f"{_load(res['load_average_end'])} at the end")
    return "\n".join(line for line in lines if line)
