"""A deep-RL context row: stable-baselines3 SAC on lhl_mujoco/ArmTrack-v0, the paper's three tasks.

    pip install -e ".[rl]"
    python examples/sac_context.py [--short] [--policy residual|torque] [--seeds 0,1,2]
                                   [--steps 100000] [--eval-every 10000] [--workers 2] [--out DIR]
    python examples/sac_context.py --summarise DIR     # the table from whatever DIR holds

The task is the one of ``lhl-mujoco reproduce lifelong`` with the ``stable`` cost: the MuJoCo
arm, x0 = [0, 1, 1, 0], Section IV-B's schedule (3000 / 3000 / 4000 steps, each task's clock
restarted), Q = I, R = 1e-4 I.  One training episode is one 10 000-step pass through the three
tasks (Gymnasium's TimeLimit truncates it; SAC bootstraps through the truncation).

How SAC acts (``--policy``):

* ``residual`` (the main row): u = u0(e) + 50 a with a in [-1, 1]^2, u0 = -[100 I, 20 I] e the PD
  policy LHL starts from.  LHL's ``stable`` preset learns the same kind of residual on top of the
  same u0; 50 N m per joint covers the gravity torques (29.4 / 9.8 N m at rest) that its learned
  part converges to.
* ``torque``: u = 150 a, no u0 (u0 peaks near 105 N m at the task switches).

SAC sees what LHL's actor sees, X_a = [e; x_d] (8 numbers, float32).  The reward is the env's
-(stage cost), unscaled, with SAC's gamma = 0.99 (the ``stable`` preset's gamma).  Every other
SAC setting is stable-baselines3's default except the network (``--net``, default 64, 64 for
the actor and each critic; the library's default is 256, 256).

Evaluation: every ``--eval-every`` environment steps (and at 0), the deterministic policy runs
one noise-free 10 000-step episode from x0 on a separate env; its RMS ||e|| per task is scored
as ``metrics.json`` scores LHL (sqrt of the mean over the task's steps k of ||e(k)||^2).  The
training episodes' own RMS per task (the stochastic policy while it learns: SAC's *online*
numbers, the analogue of LHL's single life) is recorded too.  Each run writes
``DIR/<policy>-seed<s>.json`` after every evaluation, so a run stopped early still counts up to
its last checkpoint; ``--summarise`` (and the end of every run) writes ``results.json``,
``results.csv`` and ``table.md`` beside them, with the LHL / no-LHL / u0 rows of
``docs/results/lifelong/metrics.json``.
"""
from __future__ import annotations

import csv
import json
import os
import platform
import sys
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import gymnasium
import mujoco
import numpy as np
from _short import parser
from gymnasium import spaces

from lhl_mujoco.core.problem import PAPER_X0
from lhl_mujoco.envs.gym import make_env  # the entry point of lhl_mujoco/ArmTrack-v0

try:  # the [rl] extra
    import stable_baselines3
    import torch
    from stable_baselines3 import SAC
except ImportError:  # pragma: no cover - exercised where the extra is missing
    SAC = None

ROOT = Path(__file__).resolve().parent.parent
LIFELONG_METRICS = ROOT / "docs" / "results" / "lifelong" / "metrics.json"
Q = (1.0, 1.0, 1.0, 1.0)  # the stable preset's cost
R = (1e-4, 1e-4)
KP, KD = 100.0, 20.0  # u0
BOUNDS = {"residual": 50.0, "torque": 150.0}  # N m per joint for a = +-1
TASK_STEPS = (3000, 3000, 4000)
SHORT_STEPS = (20, 15, 15)  # 50-step episodes: --short trains two chunks of one episode each
LHL_STEPS = 10_000  # one life of the lifelong study
TAIL = 1000  # the noise-free tail window of metrics.json


class SACArm(gymnasium.Wrapper):
    """ArmTrack-v0 as SAC sees it: observation X_a = [e; x_d], action a in [-1, 1]^m.

    Parameters
    ----------
    env : gymnasium.Env
        ``make_env(...)``'s environment (with its TimeLimit).
    policy : {'residual', 'torque'}
        u = u0(e) + bound a, or u = bound a.
    bound : float, optional
        N m per joint for a = +-1 (default ``BOUNDS[policy]``).

    Notes
    -----
    ``lives`` collects, per finished episode, the RMS ||e(k)|| and the cost per task over the
    steps taken (e(k) is the error at the start of step k, as the metrics score it).
    """

    def __init__(self, env, policy: str = "residual", bound: float | None = None):
        super().__init__(env)
        if policy not in BOUNDS:
            raise ValueError(f"policy must be one of {sorted(BOUNDS)}, got {policy!r}")
        self.policy, self.bound = policy, float(BOUNDS[policy] if bound is None else bound)
        n = env.observation_space["e"].shape[0]
        self.n, self.m = n, n // 2
        self.K = np.hstack([KP * np.eye(self.m), KD * np.eye(self.m)])
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2 * n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.m,), dtype=np.float32)
        self.lives: list[dict] = []
        self._e = np.zeros(n)
        self._sums = None

    def _flat(self, obs):
        self._e = np.asarray(obs["e"], float)
        return np.concatenate([obs["e"], obs["x_d"]]).astype(np.float32)

    def control(self, action) -> np.ndarray:
        """The torque u (N m) the env is given for the agent's action ``a``."""
        a = np.clip(np.asarray(action, float), -1.0, 1.0) * self.bound
        return a - self.K @ self._e if self.policy == "residual" else a

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._sums = {}
        return self._flat(obs), info

    def step(self, action):
        e, u = self._e, self.control(action)
        obs, reward, terminated, truncated, info = self.env.step(u)
        s = self._sums.setdefault(int(info["task"]), [0.0, 0.0, 0])
        s[0] += float(e @ e)
        s[1] += float(info["stage_cost"])
        s[2] += 1
        if terminated or truncated:
            self.lives.append({"diverged": bool(terminated), "tasks": [
                {"task": t, "n_steps": v[2], "rms_error": float(np.sqrt(v[0] / v[2])), "cost": v[1]} for t, v in sorted(self._sums.items())]})
        return self._flat(obs), float(reward), terminated, truncated, info


def make_arm(policy: str = "residual", steps=TASK_STEPS) -> SACArm:
    """The environment of this study: the paper's schedule, x0, the stable cost, wrapped for SAC.

    Parameters
    ----------
    policy : {'residual', 'torque'}
    steps : sequence of 3 int
        Steps per task.

    Returns
    -------
    SACArm
    """
    return SACArm(make_env(schedule="paper", steps=tuple(steps), Q=Q, R=R, x0=PAPER_X0), policy)


def evaluate(act, policy: str = "residual", steps=TASK_STEPS) -> dict:
    """One noise-free episode from x0 under ``act(obs) -> a``; RMS ||e||, cost and the final-1000-step RMS per task.

    Parameters
    ----------
    act : callable
        Maps the flat observation [e; x_d] to an action in [-1, 1]^m.
    policy : {'residual', 'torque'}
    steps : sequence of 3 int

    Returns
    -------
    dict
        ``tasks`` (per task: rms_error, cost, final_rms_error, n_steps), ``total_cost``, ``diverged``.
    """
    env = make_arm(policy, steps)
    obs, _ = env.reset(seed=0)
    errs, costs, tasks, done, term = [], [], [], False, False
    while not done:
        errs.append(env._e.copy())
        obs, r, term, trunc, info = env.step(act(obs))
        costs.append(-r)
        tasks.append(info["task"])
        done = term or trunc
    env.close()
    E, C, T = np.array(errs), np.array(costs), np.array(tasks)
    out = []
    for t in range(len(steps)):
        sel = T == t
        e = E[sel]
        if len(e) == 0:
            out.append({"task": t, "n_steps": 0, "rms_error": None, "cost": None, "final_rms_error": None})
            continue
        tail = e[-min(TAIL, len(e)):]
        out.append({"task": t, "n_steps": int(sel.sum()), "rms_error": float(np.sqrt(np.mean(np.sum(e * e, 1)))),
                    "cost": float(C[sel].sum()), "final_rms_error": float(np.sqrt(np.mean(np.sum(tail * tail, 1))))})
    return {"tasks": out, "total_cost": float(C.sum()), "diverged": bool(term)}


def lhl_rows(path=LIFELONG_METRICS) -> dict:
    """The context rows from the lifelong study's ``metrics.json``: per controller, mean / sd / n of RMS ||e|| per task.

    Parameters
    ----------
    path : path
        ``docs/results/lifelong/metrics.json`` (``lhl-mujoco reproduce lifelong --seeds 10``).

    Returns
    -------
    dict
        ``{label: {"tasks": [{"mean", "sd", "n"}, ...], "total_cost": {...}}}`` for ``stable``,
        ``stable-hybrid-only``, ``stable-no-lhl``, ``u0`` and the LQ tracker, with ``tails`` (the
        RMS over each task's last 1000 steps, noise-free for LHL) beside ``tasks``; empty if the
        file is missing.
    """
    path = Path(path)
    if not path.is_file():
        return {}
    pc = json.loads(path.read_text())["summary"]["stable"]["per_controller"]
    out = {}
    labels = (("stable", "stable"), ("stable-hybrid-only", "stable-hybrid-only"), ("stable-no-lhl", "stable-no-lhl"), ("u0", "u0 [stable]"),
              ("lq (model-based)", "lq [stable]"))
    for label, key in labels:
        if key in pc:
            out[label] = {"tasks": [{k: t["rms_error"][k] for k in ("mean", "sd", "n")} for t in pc[key]["tasks"]],
                          "tails": [{k: t["final_rms_error"][k] for k in ("mean", "sd", "n")} for t in pc[key]["tasks"]],
                          "total_cost": pc[key].get("total", {}).get("cost", {}).get("mean")}
    return out


def numpy_actor(model):
    """SAC's deterministic action tanh(mu(obs)) as a numpy function (the same numbers as
    ``model.predict(obs, deterministic=True)``, without its per-call overhead).

    Parameters
    ----------
    model : stable_baselines3.SAC
        With the default ``MlpPolicy`` (Flatten, Linear + ReLU layers, a linear mu head).

    Returns
    -------
    callable
        ``act(obs) -> a``, a float32 observation to an action in [-1, 1]^m.
    """
    layers = [(m.weight.detach().cpu().numpy().astype(np.float64), m.bias.detach().cpu().numpy().astype(np.float64))
              for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)]
    if any(not isinstance(m, (torch.nn.Linear, torch.nn.ReLU)) for m in model.actor.latent_pi):
        raise ValueError("numpy_actor handles Linear + ReLU actors only")
    W, b = model.actor.mu.weight.detach().cpu().numpy().astype(np.float64), model.actor.mu.bias.detach().cpu().numpy().astype(np.float64)

    def act(obs):
        h = np.asarray(obs, np.float64)
        for Wi, bi in layers:
            h = np.maximum(Wi @ h + bi, 0.0)
        return np.tanh(W @ h + b)

    return act


def _atomic_json(path: Path, obj) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def _versions() -> dict:
    return {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "gymnasium": gymnasium.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__}


def _new_record(policy, seed, net, task_steps, learning_starts, buffer_size) -> dict:
    return {"policy": policy, "seed": seed, "bound_Nm": BOUNDS[policy], "task_steps": list(task_steps), "net": list(net), "gamma": 0.99,
            "learning_starts": learning_starts, "buffer_size": buffer_size, "reward": "-(stage cost), unscaled", "Q": list(Q), "R": list(R),
            "x0": list(PAPER_X0), "versions": _versions(), "machine": f"{platform.node()} ({os.cpu_count()} CPUs)", "command": " ".join(sys.argv),
            "steps_done": 0, "train_wall_s": 0.0, "train_cpu_s": 0.0, "chunks": [], "evals": [], "lives": [], "model_file": None}


def train_chunk(policy: str, seed: int, start: int, chunk: int, out, net=(64, 64), task_steps=TASK_STEPS, learning_starts: int = 100,
                buffer_size: int = 1_000_000) -> dict:
    """Train one seed's SAC from ``start`` to ``start + chunk`` env steps, then evaluate and save it.

    The model, its replay buffer (with its optimisers) and ``out/<policy>-seed<seed>.json`` are
    written at the end of every chunk (the json last, naming the model file it goes with), so
    a stopped run resumes from its last chunk.  With ``chunk`` a multiple of the episode
    length, chunk boundaries fall on episode boundaries and the training episodes are whole.
    After a reload the random generators are reseeded with ``(seed, start)``: a run is
    reproducible for a given chunk size, not equal to one uninterrupted ``learn``.

    Parameters
    ----------
    policy : {'residual', 'torque'}
    seed : int
        SAC's seed (network initialisation, exploration, replay sampling).
    start, chunk : int
        Env steps already trained (0: a new model, evaluated once untrained); steps to add.
    out : path
        Directory of the per-run files.
    net : sequence of int
        Hidden layers of the actor and of each critic.
    task_steps : sequence of 3 int
    learning_starts : int
        Uniform-random actions before SAC starts learning (stable-baselines3's default, 100).
    buffer_size : int
        Replay capacity (stable-baselines3's default, 1e6: larger than every run here).

    Returns
    -------
    dict
        What the json holds.
    """
    torch.set_num_threads(1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{policy}-seed{seed}.json"
    env = make_arm(policy, task_steps)
    t0, c0 = time.perf_counter(), time.process_time()
    if start == 0:
        rec = _new_record(policy, seed, net, task_steps, learning_starts, buffer_size)
        model = SAC("MlpPolicy", env, gamma=0.99, seed=seed, learning_starts=learning_starts, buffer_size=buffer_size,
                    policy_kwargs={"net_arch": list(net)}, verbose=0)
        rec["evals"].append({"steps": 0, "wall_s": 0.0, **evaluate(numpy_actor(model), policy, task_steps)})
    else:
        rec = json.loads(path.read_text())
        if rec["steps_done"] != start:
            raise ValueError(f"{path} holds {rec['steps_done']} steps, not {start}")
        model = SAC.load(out / rec["model_file"], env=env, device="cpu")
        model.load_replay_buffer(out / rec["model_file"].replace(".zip", "-buffer.pkl"))
        model.set_random_seed(seed * 1_000_003 + start)
    model.learn(total_timesteps=chunk, reset_num_timesteps=start == 0)
    steps = int(model.num_timesteps)
    stem = f"{policy}-seed{seed}-{steps}"
    model.save(out / f"{stem}.zip")
    model.save_replay_buffer(out / f"{stem}-buffer.pkl")
    ev = evaluate(numpy_actor(model), policy, task_steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    old = rec["model_file"]
    rec["train_wall_s"] += wall
    rec["train_cpu_s"] += cpu
    rec["chunks"].append({"start": start, "stop": steps, "wall_s": wall, "cpu_s": cpu, "at": time.strftime("%H:%M:%S", time.gmtime())})
    rec["evals"].append({"steps": steps, "wall_s": rec["train_wall_s"], **ev})
    rec["lives"].extend(env.lives)
    rec.update(steps_done=steps, model_file=f"{stem}.zip")
    _atomic_json(path, rec)
    if old:
        for f in (out / old, out / old.replace(".zip", "-buffer.pkl")):
            f.unlink(missing_ok=True)
    env.close()
    return rec


def train(policy: str, seeds, total_steps: int, chunk: int, out, workers: int = 2, stop_at: float | None = None, **kwargs) -> dict:
    """Train every seed to ``total_steps`` in chunks, round robin over ``workers`` processes, resuming what ``out`` holds.

    The seed with the fewest steps goes next, so the seeds advance together and a run stopped
    at any time leaves them within one chunk of each other.

    Parameters
    ----------
    policy : {'residual', 'torque'}
    seeds : sequence of int
    total_steps, chunk : int
        Env steps per seed; steps per chunk (one evaluation at the end of each).
    out : path
    workers : int
        Chunks trained at once, each in its own process with one torch thread.
    stop_at : float, optional
        A wall-clock time (``time.time()``): no chunk is started that its seed's last chunk
        says would end after it.
    **kwargs
        :func:`train_chunk`'s net, task_steps, learning_starts, buffer_size.

    Returns
    -------
    dict
        Steps done per seed.
    """
    out = Path(out)
    done, last = {}, {}
    for s in seeds:
        p = out / f"{policy}-seed{s}.json"
        rec = json.loads(p.read_text()) if p.is_file() else None
        done[s] = rec["steps_done"] if rec and rec.get("model_file") else 0
        last[s] = rec["chunks"][-1]["wall_s"] if rec and rec.get("chunks") else 0.0
    inflight = {}
    with ProcessPoolExecutor(max(1, min(workers, len(seeds)))) as pool:
        while True:
            while len(inflight) < workers:
                busy = set(inflight.values())
                ready = [s for s in seeds if s not in busy and done[s] < total_steps
                         and (stop_at is None or time.time() + last[s] <= stop_at)]
                if not ready:
                    break
                s = min(ready, key=lambda k: (done[k], seeds.index(k)))
                inflight[pool.submit(train_chunk, policy, s, done[s], min(chunk, total_steps - done[s]), str(out), **kwargs)] = s
            if not inflight:
                break
            finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
            for f in finished:
                s = inflight.pop(f)
                rec = f.result()
                done[s], last[s] = rec["steps_done"], rec["chunks"][-1]["wall_s"]
                print(f"{policy} seed {s}: {done[s]} steps, chunk {last[s]:.0f} s wall; task RMS "
                      + " / ".join("–" if t["rms_error"] is None else f"{t['rms_error']:.3f}" for t in rec["evals"][-1]["tasks"])
                      + (" (diverged)" if rec["evals"][-1]["diverged"] else ""), flush=True)
    return done


def _first_match(evals, task, target, key="rms_error"):
    """The first evaluated step count whose task ``key`` is <= target, else None."""
    for ev in evals:
        v = ev["tasks"][task][key]
        if v is not None and v <= target:
            return ev["steps"]
    return None


def _stays_from(evals, task, target, key="rms_error"):
    """The first evaluated step count from which every later evaluation's task ``key`` is <= target, else None."""
    since = None
    for ev in evals:
        v = ev["tasks"][task][key]
        ok = v is not None and v <= target
        since = (ev["steps"] if since is None else since) if ok else None
    return since


def summarise(out) -> dict:
    """Gather ``out/*-seed*.json`` into ``results.json``, ``results.csv`` and ``table.md``; print the table.

    Parameters
    ----------
    out : path

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    out = Path(out)
    runs = [json.loads(p.read_text()) for p in sorted(out.glob("*-seed*.json")) if p.stem.split("-seed")[-1].isdigit()]
    ctx = lhl_rows()
    targets = {k: [t["mean"] for t in ctx[k]["tasks"]] for k in ("u0", "stable") if k in ctx}
    if "stable" in ctx:
        targets["stable tail"] = [t["mean"] for t in ctx["stable"]["tails"]]
    res = {"context": ctx, "targets": targets, "policies": {}}
    rows, lines = [], []
    for policy in sorted({r["policy"] for r in runs}):
        rs = [r for r in runs if r["policy"] == policy]
        common = sorted(set.intersection(*(set(e["steps"] for e in r["evals"]) for r in rs)))
        curve = []
        for s in common:
            per = [next(e for e in r["evals"] if e["steps"] == s) for r in rs]
            tasks = []
            for t in range(len(per[0]["tasks"])):
                v = np.array([p["tasks"][t]["rms_error"] if p["tasks"][t]["rms_error"] is not None else np.nan for p in per])
                w = np.array([p["tasks"][t]["final_rms_error"] if p["tasks"][t]["final_rms_error"] is not None else np.nan for p in per])
                tasks.append({"mean": float(np.mean(v)), "sd": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, "values": v.tolist(),
                              "tail_mean": float(np.mean(w)), "tail_values": w.tolist()})
            curve.append({"steps": s, "n": len(rs), "tasks": tasks, "total_cost": float(np.mean([p["total_cost"] for p in per])),
                          "n_diverged": sum(p["diverged"] for p in per)})
        match = {}
        for name, tgt in targets.items():
            match[name] = []
            key = "final_rms_error" if name.endswith("tail") else "rms_error"
            mean_curve = [{"steps": c["steps"], "tasks": [{"rms_error": x["mean"], "final_rms_error": x["tail_mean"]} for x in c["tasks"]]} for c in curve]
            for t, level in enumerate(tgt):
                per_seed = [_first_match(r["evals"], t, level, key) for r in rs]
                match[name].append({"task": t, "level": level, "key": key, "seed_mean": _first_match(mean_curve, t, level, key), "per_seed": per_seed,
                                    "seed_mean_stays_from": _stays_from(mean_curve, t, level, key),
                                    "per_seed_stays_from": [_stays_from(r["evals"], t, level, key) for r in rs],
                                    "max_steps": max(r["steps_done"] for r in rs)})
        online = []
        for r in rs:
            for i, life in enumerate(r["lives"]):
                online.append({"seed": r["seed"], "episode": i + 1, "diverged": life["diverged"], "rms_error": [t["rms_error"] for t in life["tasks"]]})
        res["policies"][policy] = {"seeds": [r["seed"] for r in rs], "steps_done": [r["steps_done"] for r in rs], "train_cpu_s": [r.get("train_cpu_s") for r in rs],
                                   "train_wall_s": [r.get("train_wall_s") for r in rs], "net": rs[0]["net"], "bound_Nm": rs[0]["bound_Nm"],
                                   "curve": curve, "match": match, "online": online, "machine": rs[0]["machine"], "versions": rs[0]["versions"]}
        for c in curve:
            rows.append({"policy": policy, "steps": c["steps"], "n": c["n"], "n_diverged": c["n_diverged"], "total_cost": c["total_cost"],
                         **{f"rms_task{t + 1}_mean": x["mean"] for t, x in enumerate(c["tasks"])},
                         **{f"rms_task{t + 1}_sd": x["sd"] for t, x in enumerate(c["tasks"])}})
        lines.append(f"\n### SAC, {policy} (seeds {', '.join(str(r['seed']) for r in rs)}), deterministic policy, noise-free episode\n")
        lines.append("| env steps | × LHL's 10k | RMS ‖e‖ task 1 / 2 / 3 (mean ± sd) | tail (last 1000 steps) 1 / 2 / 3 | total cost | diverged |")
        lines.append("|---|---|---|---|---|---|")
        for c in curve:
            cells = " / ".join(f"{x['mean']:.3f} ± {x['sd']:.3f}" for x in c["tasks"])
            tails = " / ".join(f"{x['tail_mean']:.3f}" for x in c["tasks"])
            lines.append(f"| {c['steps']} | {c['steps'] / LHL_STEPS:g} | {cells} | {tails} | {c['total_cost']:.0f} | {c['n_diverged']}/{c['n']} |")
        lines.append("\n| env steps to reach the level: first evaluation at or below it / first from which every later one is (seed mean; per seed) | task 1 | task 2 | task 3 |")
        lines.append("|---|---|---|---|")
        for name, ms in match.items():
            def fmt(m):
                if m["seed_mean"] is None:
                    return f"not within {m['max_steps']}"
                seeds = ", ".join("–" if a is None else f"{a // 1000}k/{'–' if b is None else f'{b // 1000}k'}"
                                  for a, b in zip(m["per_seed"], m["per_seed_stays_from"]))
                stays = "–" if m["seed_mean_stays_from"] is None else f"{m['seed_mean_stays_from'] // 1000}k"
                return f"{m['seed_mean'] // 1000}k/{stays} (per seed: {seeds})"
            lines.append(f"| {name} ({' / '.join(format(m['level'], '.3f') for m in ms)}) | " + " | ".join(fmt(m) for m in ms) + " |")
        n_eps = min(len(r["lives"]) for r in rs)
        if n_eps:
            ep_len = sum(rs[0]["task_steps"])
            lines.append(f"\nOnline: the training episodes themselves (stochastic policy while learning; episodes 1-{n_eps}, every seed has them)\n")
            lines.append("| training episode | env steps | online RMS ‖e‖ task 1 / 2 / 3 (mean ± sd) | diverged |")
            lines.append("|---|---|---|---|")
            for i in range(n_eps):
                per = [r["lives"][i] for r in rs]
                n_tasks = len(rs[0]["task_steps"])
                v = np.full((len(per), n_tasks), np.nan)  # a diverged episode has no error in the tasks it never reached
                for j, life in enumerate(per):
                    for t in life["tasks"]:
                        v[j, t["task"]] = t["rms_error"]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    mean, sd = np.nanmean(v, 0), (np.nanstd(v, 0, ddof=1) if len(v) > 1 else np.zeros(n_tasks))
                cells = " / ".join(f"{a:.3f} ± {b:.3f}" for a, b in zip(mean, sd))
                lines.append(f"| {i + 1} | {i * ep_len}-{(i + 1) * ep_len} | {cells} | {sum(life['diverged'] for life in per)}/{len(per)} |")
    if ctx:
        lines.append("\n### Context: `docs/results/lifelong/metrics.json` (online, one 10 000-step life with probing noise, 10 seeds)\n")
        lines.append("| controller | RMS ‖e‖ task 1 / 2 / 3 (mean ± sd) | tail (last 1000 steps) 1 / 2 / 3 | total cost |")
        lines.append("|---|---|---|---|")
        for k, v in ctx.items():
            cost = "–" if v["total_cost"] is None else f"{v['total_cost']:.0f}"
            lines.append(f"| {k} | " + " / ".join(f"{t['mean']:.3f} ± {t['sd']:.3f}" for t in v["tasks"]) + " | "
                         + " / ".join(f"{t['mean']:.3f}" for t in v["tails"]) + f" | {cost} |")
    table = "\n".join(lines).strip() + "\n"
    _atomic_json(out / "results.json", res)
    (out / "table.md").write_text(table)
    if rows:
        with open(out / "results.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    print(table)
    return res


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--policy", choices=sorted(BOUNDS), default="residual")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated SAC seeds")
    ap.add_argument("--steps", type=int, default=100_000, help="env steps per seed")
    ap.add_argument("--eval-every", type=int, default=10_000, help="env steps per chunk: an evaluation and a checkpoint after each")
    ap.add_argument("--net", default="64,64", help="hidden layers of the actor and of each critic")
    ap.add_argument("--workers", type=int, default=2, help="seeds trained at once (one torch thread each)")
    ap.add_argument("--out", default="runs/sac")
    ap.add_argument("--summarise", metavar="DIR", help="only gather the runs in DIR into the table")
    ap.add_argument("--stop-at", metavar="HH:MM", help="UTC time of day: start no chunk expected to end after it")
    args = ap.parse_args()
    if SAC is None:
        print('sac_context: the [rl] extra is not installed (pip install -e ".[rl]"); nothing to do')
        return 0
    if args.summarise:
        summarise(args.summarise)
        return 0
    seeds = [int(s) for s in args.seeds.split(",")]
    net = tuple(int(h) for h in args.net.split(","))
    steps, every, task_steps, starts = args.steps, args.eval_every, TASK_STEPS, 100
    if args.short:
        steps, every, task_steps, starts, seeds = 100, 50, SHORT_STEPS, 25, seeds[:1]
    stop_at = None
    if args.stop_at:
        hh, mm = (int(v) for v in args.stop_at.split(":"))
        now = time.gmtime()
        stop_at = time.time() + ((hh * 60 + mm) - (now.tm_hour * 60 + now.tm_min)) * 60 - now.tm_sec
    t0 = time.perf_counter()
    train(args.policy, seeds, steps, every, args.out, args.workers, stop_at, net=net, task_steps=task_steps, learning_starts=starts,
          buffer_size=min(1_000_000, max(steps, 300_000)))  # no transition is evicted within 300k steps, as with the default 1e6
    summarise(args.out)
    print(f"SAC ({args.policy}) trained {steps} env steps on {len(seeds)} seed(s) in {time.perf_counter() - t0:.1f} s; results in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
