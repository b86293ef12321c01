"""Why the learner loses to u0 on dm_control's Jaco: per joint, and with the Jaco's friction removed.

`lhl-mujoco arm jaco --preset lifelong-rbf` writes the scenario (the Jaco's conflict suite, u0's D29
gains, the actor laid over the points by D36), here without the velocity block D39 adds; each variant
below is that scenario with one thing changed, everything else (gains, lattice, alpha_u, clip, noise,
seeds) equal:

- ``base``: the scenario as D36 writes it (no velocity block);
- ``nofriction``: the same arm with every joint's ``frictionloss`` set to 0 (MjSpec; the model file is
  written into OUT with its meshes where dm_control keeps them; u0's gains stay the base's);
- ``clip10``: the base with the actor's error clip at 10 N m instead of the rule's 3;
- ``frozen``: the base with alpha_u = 0 (u_hat stays at its initial 0): u0 plus the same probing
  noise, what the task RMS of a learner that learned nothing would be;
- ``velocity``: the scenario as `lhl-mujoco arm jaco` writes it, with the velocity block of D39
  (scale tanh(qd_d / v0) and scale qd_d per joint appended to the RBF features);
- ``nofriction-velocity``: the velocity block on the arm without friction loss;
- ``period``, ``velocity-period``: the base and the velocity variant with the actor's iterates averaged over
  the window's last 600 steps (``average_last = 0.6``, one period of the reference, as D35) instead of 250.

Each runs the learner and u0 alone (no no-LHL row), records kept, into OUT/VARIANT/.  ``diag`` prints,
per task and joint over the noise-free tail (the last 1000 steps): the RMS position error of the
learner and of u0, split into the moving part of the reference (|qd_dot| above half its peak) and the
still part (near the turning points); the learned u_hat against the torque the reference needs,
tau_id (inverse dynamics, friction not included) and tau_id + frictionloss sign(qd_dot).

    python research/arms/jaco_friction.py run base nofriction --seeds 0-1 --out /tmp/jf
    python research/arms/jaco_friction.py diag /tmp/jf/base /tmp/jf/nofriction --seed 0
    python research/arms/jaco_friction.py measure base velocity --seeds 0-9 --out DIR   # every seed's metrics
    python research/arms/jaco_friction.py table --out DIR
    python research/arms/jaco_friction.py rundir docs/results/arms/learner/jaco-lifelong-rbf   # the same measures from a run's records

``rundir`` reads an `lhl-mujoco run` directory with its records (e.g. research/arms/learner.py's): the
same measures as ``table`` for every row against u0 alone, and each row's learned feed-forward at the
task's operating point (the report's operating-point table; mean over the seeds, per joint) against the
holding torque there.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

VARIANTS = {  # name: its [controller.actor] keys; a name starting "nofriction" runs the arm without friction loss
    "base": {},
    "nofriction": {},
    "clip10": {"error_clip": 10.0},
    "frozen": {"alpha_u": 0.0},  # u_hat stays 0: u0 with the learner's probing noise
    "period": {"average_last": 0.6},  # the iterates averaged over the window's last 600 steps: one period of the reference
    "velocity-period": {"average_last": 0.6},
    "velocity": {},  # the block `lhl-mujoco arm jaco` writes (D39)
    "nofriction-velocity": {},
}
TAIL = 1000
SKIP = 50  # steps of the tail left out by clean_tails: the noise's decay (kd dt / M = 0.5: halved per step)


def nofriction_xml(folder: Path) -> Path:
    """dm_control's Jaco with frictionloss 0 on every joint, nothing else changed (no actuators: the
    loader adds them as for the Jaco itself), its meshes read from dm_control's folder."""
    from lhl_mujoco.plants.model import resolve_model

    src = resolve_model("jaco")
    spec = mujoco.MjSpec.from_file(str(src))
    spec.meshdir = str(src.parent / (spec.meshdir or ""))
    for j in spec.joints:
        j.frictionloss = 0.0
    path = folder / "jaco_nofriction.xml"
    path.write_text(spec.to_xml())
    return path


def scenario(variant: str, out: Path) -> Path:
    """The variant's scenario file in ``out``: the tool's Jaco scenario with the variant's change."""
    out.mkdir(parents=True, exist_ok=True)
    base = out / "jaco-base-written.toml"
    subprocess.run(["lhl-mujoco", "arm", "jaco", "--preset", "lifelong-rbf", "--scenario", str(base), "--force"],
                   check=True, stdout=subprocess.DEVNULL)
    text = base.read_text()
    if "velocity" not in variant:  # the tool's velocity block (D39) only where the variant asks for it
        text = re.sub(r"^velocity_features = .*\n", "", text, flags=re.M)
    elif "velocity_features = " not in text:
        raise SystemExit("`lhl-mujoco arm jaco` wrote no velocity block (D39)")
    text = re.sub(r'^presets = \[.*$', "presets = []   # the learner and u0 only", text, flags=re.M)
    text = re.sub(r'^name = ".*"$', f'name = "jaco-{variant}"', text, count=1, flags=re.M)
    if variant.startswith("nofriction"):
        text = re.sub(r'^model = "jaco"', f'model = "{nofriction_xml(out).name}"', text, flags=re.M)
    for k, v in VARIANTS[variant].items():
        if re.search(rf"^{k} = ", text, flags=re.M):
            text = re.sub(rf"^{k} = .*$", f"{k} = {v!r}   # variant {variant}", text, flags=re.M)
        else:
            text = text.replace("[controller.actor]", f"[controller.actor]\n{k} = {v!r}   # variant {variant}", 1)
    path = out / f"jaco-{variant}.toml"
    path.write_text(text)
    return path


def run(variants, seeds: str, workers: int, out: Path) -> None:
    log = out / "runs.json"
    out.mkdir(parents=True, exist_ok=True)
    info = json.loads(log.read_text()) if log.is_file() else {}
    for v in variants:
        scen = scenario(v, out)
        cmd = ["lhl-mujoco", "run", str(scen), "--seeds", seeds, "--workers", str(workers), "--no-video", "--no-figures",
               "--quiet", "--out", str(out / v), "--overwrite"]
        load0, t0 = os.getloadavg(), time.time()
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        info[v] = {"command": " ".join(cmd), "wall_s": round(time.time() - t0), "load_before": [round(x, 2) for x in load0]}
        log.write_text(json.dumps(info, indent=1) + "\n")


def _measure_one(spec):
    from lhl_mujoco.analysis.metrics import task_metrics
    from lhl_mujoco.runs.spec import run_spec

    rec = run_spec(spec)
    full, clean = task_metrics(rec), task_metrics(rec, final_window=TAIL - SKIP)
    return {"label": spec.label, "seed": spec.seed, "diverged_at": rec.diverged_at,
            "rms": [t["rms_error"] for t in full], "tail": [t["final_rms_error"] for t in full],
            "tail_positions": [t["final_rms_position_error"] for t in full],
            "clean_tail": [t["final_rms_error"] for t in clean], "clean_tail_positions": [t["final_rms_position_error"] for t in clean],
            "feedforward_end": [rec.feedforward[e - 1].tolist() for _, e in rec.task_bounds] if rec.feedforward is not None else None}


def measure(variants, seeds, workers: int, out: Path) -> None:
    """Every seed's metrics of each variant's rollouts (the learner and u0), run as `lhl-mujoco run`
    runs them (runs.spec.run_spec), with the tails less their first SKIP steps, into OUT/VARIANT.json."""
    from multiprocessing import get_context

    from lhl_mujoco.runs.scenario import load_scenario, scenario_specs

    for v in variants:
        sc = load_scenario(scenario(v, out))
        specs, _ = scenario_specs(sc, list(seeds))
        load0, t0 = os.getloadavg(), time.time()
        with get_context("fork").Pool(workers) as pool:
            rows = pool.map(_measure_one, specs, chunksize=1)
        info = {"variant": v, "scenario": (out / f"jaco-{v}.toml").read_text(), "seeds": list(seeds), "skip": SKIP,
                "wall_s": round(time.time() - t0), "load_before": [round(x, 2) for x in load0], "rows": rows}
        (out / f"{v}.json").write_text(json.dumps(info, indent=1) + "\n")
        print(f"{v}: {len(rows)} rollouts in {info['wall_s']} s (load before {info['load_before']})", flush=True)


def _stats(a, b) -> str:
    a, b = np.asarray(a, float), np.asarray(b, float)
    sd = a.std(ddof=1) if len(a) > 1 else 0.0
    return f"{a.mean():.4f} ± {sd:.4f} ({int((a < b).sum())}/{len(a)})"


def table(out: Path, variants) -> str:
    """Per variant and task: the learner's mean ± sd (seeds below u0) and u0's mean, on each measure."""
    keys = (("rms", "task RMS ‖e‖"), ("tail", "noise-free tail"), ("tail_positions", "noise-free tail, positions only"),
            ("clean_tail", f"tail less its first {SKIP} steps"), ("clean_tail_positions", "the same, positions only"))
    L = ["| variant | row | measure | task 1 | task 2 | task 3 | u0 (tasks 1 / 2 / 3) |", "|---|---|---|---|---|---|---|"]
    for v in variants:
        path = out / f"{v}.json"
        if not path.is_file():
            continue
        rows = json.loads(path.read_text())["rows"]
        u0 = {r["seed"]: r for r in rows if r["label"] == "u0"}
        for label in sorted({r["label"] for r in rows} - {"u0"}):
            mine = sorted((r for r in rows if r["label"] == label), key=lambda r: r["seed"])
            for k, name in keys:
                if any(k not in r for r in mine):
                    continue
                cells = [_stats([r[k][t] for r in mine], [u0[r["seed"]][k][t] for r in mine]) for t in range(3)]
                ref = " / ".join(f"{np.mean([u0[r['seed']][k][t] for r in mine]):.4f}" for t in range(3))
                L.append(f"| {v} | {label} | {name} | " + " | ".join(cells) + f" | {ref} |")
    return "\n".join(L) + "\n"


def paired(out: Path, method: str, baseline: str) -> str:
    """``method``'s learner against ``baseline``'s, seed by seed (the same seeds, plant and noise):
    per measure and task the mean difference and the seeds on which ``method`` is lower."""
    def load(v):
        rows = json.loads((out / f"{v}.json").read_text())["rows"]
        return {r["seed"]: r for r in rows if r["label"] != "u0"}
    a, b = load(method), load(baseline)
    seeds = sorted(set(a) & set(b))
    L = [f"{method} against {baseline}, {len(seeds)} seeds (mean difference, seeds lower):"]
    for k in ("rms", "tail", "clean_tail", "clean_tail_positions"):
        cells = []
        for t in range(3):
            d = np.array([a[s][k][t] - b[s][k][t] for s in seeds])
            cells.append(f"{d.mean():+.5f} ({int((d < 0).sum())}/{len(d)})")
        L.append(f"  {k}: " + " / ".join(cells))
    return "\n".join(L)


def run_rows(run_dir: Path) -> list:
    """Every rollout's per-task measures from an `lhl-mujoco run` directory's metrics.json (every seed):
    the task RMS, the noise-free tail and its positions; the tail less its first SKIP steps needs the
    records, which a run keeps for its first seed only, so it is left out here."""
    m = json.loads((run_dir / "metrics.json").read_text())
    return [{"label": r["label"], "seed": r["seed"], "rms": [t["rms_error"] for t in r["tasks"]],
             "tail": [t["final_rms_error"] for t in r["tasks"]],
             "tail_positions": [t["final_rms_position_error"] for t in r["tasks"]]} for r in m["runs"]]


def rundir_table(run_dir: Path) -> str:
    """:func:`table`'s measures for every row of a run directory, then each row's feed-forward at the points."""
    tmp = {"rows": run_rows(run_dir)}
    name = run_dir.name
    folder = Path(os.environ.get("TMPDIR", "/tmp")) / f"jaco-friction-rundir-{os.getpid()}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.json").write_text(json.dumps(tmp))
    text = table(folder, [name])
    m = json.loads((run_dir / "metrics.json").read_text())
    L = ["", "| row | task | feed-forward at the point, mean over seeds (N m) | holding torque (N m) | seeds |", "|---|---|---|---|---|"]
    for label in sorted({r["label"] for r in m["runs"]} - {"u0"}):
        ops = [r["operating_points"] for r in m["runs"] if r["label"] == label and r.get("operating_points")]
        for t in range(min(len(o) for o in ops) if ops else 0):
            ff = np.mean([o[t]["feedforward"] for o in ops], axis=0)
            tau = ops[0][t]["holding_torque"]
            L.append(f"| {label} | {t + 1} | " + " / ".join(f"{v:.2f}" for v in ff) + " | " + " / ".join(f"{v:.2f}" for v in tau)
                     + f" | {len(ops)} |")
    return text + "\n".join(L) + "\n"


def inverse_dynamics(model, xd: np.ndarray, dt: float) -> np.ndarray:
    """tau_id = M(q_d) qdd_d + bias(q_d, qd_d) - passive (damping, springs); no friction loss."""
    nq = model.nq
    d = mujoco.MjData(model)
    qacc = np.gradient(xd[:, nq:], dt, axis=0)
    out = np.empty((len(xd), model.nv))
    for k in range(len(xd)):
        d.qpos[:], d.qvel[:] = xd[k, :nq], xd[k, nq:]
        mujoco.mj_fwdPosition(model, d)
        mujoco.mj_fwdVelocity(model, d)
        tau = np.zeros(model.nv)
        d.qacc[:] = qacc[k]
        mujoco.mj_rne(model, d, 1, tau)
        out[k] = tau - d.qfrc_passive
    return out


def summary(run_dir: Path) -> dict:
    """Per task: the learner's and u0's mean task RMS and tail (mean, sd, seeds below u0)."""
    m = json.loads((run_dir / "metrics.json").read_text())
    pc = next(iter(m["summary"].values()))["per_controller"]
    res = {}
    for label, st in pc.items():
        rows = []
        for t, task in enumerate(st["tasks"]):
            row = {}
            for k in ("rms_error", "final_rms_error"):
                a = np.array([np.nan if v is None else v for v in task[k]["values"]], float)
                b = np.array([np.nan if v is None else v for v in pc["u0"]["tasks"][t][k]["values"]], float)
                row[k] = (float(np.nanmean(a)), float(np.nanstd(a, ddof=1)) if len(a) > 1 else 0.0, int((a < b).sum()), len(a))
            rows.append(row)
        res[label] = rows
    return res


def clean_tails(run_dir: Path, skip: int = SKIP) -> dict:
    """Per row, per task, per seed: RMS ||e|| over the tail less its first ``skip`` steps (the decay
    of the probing noise's velocity error when the tail starts as the noise stops), and RMS ||e_q||
    (positions only) over the same steps; from the stored records."""
    from lhl_mujoco.runs.record import Record

    out: dict = {}
    for p in sorted((run_dir / "records").glob("*.npz")):
        r = Record.load_npz(p)
        nq = r.e.shape[1] // 2
        rows = out.setdefault(r.label, {})
        for i, (s, e) in enumerate(r.task_bounds):
            sl = slice(max(s, e - TAIL) + skip, e)
            rows.setdefault(i, []).append((r.seed, float(np.sqrt(np.mean(np.sum(r.e[sl] ** 2, 1)))),
                                           float(np.sqrt(np.mean(np.sum(r.e[sl, :nq] ** 2, 1))))))
    return out


def clean_table(run_dir: Path, skip: int = SKIP) -> str:
    """The clean tails of :func:`clean_tails`: mean +- sd per task, seeds below u0."""
    ct = clean_tails(run_dir, skip)
    u0 = {t: {s: (a, b) for s, a, b in v} for t, v in ct["u0"].items()}
    lines = []
    for label, tasks in ct.items():
        parts = []
        for t, v in sorted(tasks.items()):
            a = np.array([x[1] for x in v])
            q = np.array([x[2] for x in v])
            below = sum(x[1] < u0[t][x[0]][0] for x in v)
            belowq = sum(x[2] < u0[t][x[0]][1] for x in v)
            parts.append(f"{a.mean():.4f}±{a.std(ddof=1) if len(a) > 1 else 0:.4f} ({below}/{len(a)}), positions {q.mean():.4f} ({belowq}/{len(a)})")
        lines.append(f"   {label:>14}: tail less its first {skip} steps " + " / ".join(parts))
    return "\n".join(lines)


def diag(run_dir: Path, seed: int) -> None:
    from lhl_mujoco.plants.model import load_model
    from lhl_mujoco.runs.record import Record
    from lhl_mujoco.runs.scenario import load_scenario

    m = json.loads((run_dir / "metrics.json").read_text())
    sc = load_scenario(m["options"]["scenario"])
    model = load_model(sc.model)
    nq = model.nq
    recs = {p.stem: Record.load_npz(p) for p in sorted((run_dir / "records").glob(f"*seed{seed}.npz"))}
    u0 = next(r for k, r in recs.items() if k.endswith(f"_u0_seed{seed}"))
    ln = next(r for k, r in recs.items() if not k.endswith(f"_u0_seed{seed}"))
    tau = inverse_dynamics(model, ln.xd[:-1], ln.dt)
    fr = model.dof_frictionloss
    print(f"== {run_dir}: seed {seed}, {ln.label}; friction loss {np.round(fr, 2)} N m, "
          f"kp {np.round(np.broadcast_to(sc.config.kp, (nq,)), 0)}")
    for label, rows in summary(run_dir).items():
        print(f"   {label:>14}: task RMS " + " / ".join(f"{r['rms_error'][0]:.4f}±{r['rms_error'][1]:.4f} ({r['rms_error'][2]}/{r['rms_error'][3]})" for r in rows)
              + "; tail " + " / ".join(f"{r['final_rms_error'][0]:.4f}±{r['final_rms_error'][1]:.4f} ({r['final_rms_error'][2]}/{r['final_rms_error'][3]})" for r in rows))
    print(clean_table(run_dir))
    for i, (s, e) in enumerate(ln.task_bounds):
        tail = slice(max(s, e - TAIL), e)
        qd_dot = ln.xd[:-1][tail, nq:]
        moving = np.abs(qd_dot[:, 0]) > 0.5 * np.abs(qd_dot[:, 0]).max()  # every joint's sinusoid is in phase
        ef, eu = ln.e[tail, :nq], u0.e[tail, :nq]
        vf, vu = ln.e[tail, nq:], u0.e[tail, nq:]
        print(f"   task {i + 1}: tail ||e|| learner {np.sqrt(np.mean(np.sum(ln.e[tail] ** 2, 1))):.4f}, "
              f"u0 {np.sqrt(np.mean(np.sum(u0.e[tail] ** 2, 1))):.4f}; of it positions: learner "
              f"{np.sqrt(np.mean(np.sum(ef ** 2, 1))):.4f}, u0 {np.sqrt(np.mean(np.sum(eu ** 2, 1))):.4f}; moving {moving.mean():.0%} of the tail")
        for name, sel in (("all", slice(None)), ("moving", moving), ("still", ~moving)):
            print(f"     RMS e_q {name:>6}: learner {np.round(np.sqrt(np.mean(ef[sel] ** 2, 0)) * 1e3, 2)} mrad; "
                  f"u0 {np.round(np.sqrt(np.mean(eu[sel] ** 2, 0)) * 1e3, 2)}")
            print(f"     RMS e_v {name:>6}: learner {np.round(np.sqrt(np.mean(vf[sel] ** 2, 0)) * 1e3, 2)} mrad/s; "
                  f"u0 {np.round(np.sqrt(np.mean(vu[sel] ** 2, 0)) * 1e3, 2)}")
        uh = ln.feedforward[tail]
        need = tau[tail]
        needf = need + fr * np.sign(qd_dot)
        print(f"     mean u_hat {np.round(uh.mean(0), 2)}; mean tau_id {np.round(need.mean(0), 2)}")
        print(f"     RMS(u_hat - tau_id) {np.round(np.sqrt(np.mean((uh - need) ** 2, 0)), 2)}; "
              f"RMS(u_hat - tau_id - f sign(qd_dot)) {np.round(np.sqrt(np.mean((uh - needf) ** 2, 0)), 2)}")
        print(f"     RMS u_hat - mean {np.round(uh.std(0), 2)}; RMS(f sign(qd_dot)) {np.round(fr, 2)}")
        head = slice(s, s + 2000)
        print(f"     noise on (first 2000): ||e|| RMS learner {np.sqrt(np.mean(np.sum(ln.e[head] ** 2, 1))):.4f}, "
              f"u0 {np.sqrt(np.mean(np.sum(u0.e[head] ** 2, 1))):.4f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("variants", nargs="+", choices=tuple(VARIANTS))
    r.add_argument("--seeds", default="0-1")
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--out", type=Path, default=Path("runs/jaco-friction"))
    me = sub.add_parser("measure", help="every seed's metrics, the tails less their first SKIP steps too, into OUT/VARIANT.json")
    me.add_argument("variants", nargs="+", choices=tuple(VARIANTS))
    me.add_argument("--seeds", default="0-9")
    me.add_argument("--workers", type=int, default=2)
    me.add_argument("--out", type=Path, default=Path("runs/jaco-friction"))
    tb = sub.add_parser("table", help="the table of the measured variants in OUT")
    tb.add_argument("variants", nargs="*", default=list(VARIANTS))
    tb.add_argument("--out", type=Path, default=Path("runs/jaco-friction"))
    tb.add_argument("--pair", nargs=2, action="append", metavar=("METHOD", "BASELINE"), default=[],
                    help="also METHOD's learner against BASELINE's, seed by seed")
    rd = sub.add_parser("rundir", help="table's measures and the feed-forward at the points, from a run directory's records")
    rd.add_argument("runs", nargs="+", type=Path)
    d = sub.add_parser("diag")
    d.add_argument("runs", nargs="+", type=Path)
    d.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.cmd == "run":
        run(args.variants, args.seeds, args.workers, args.out)
    elif args.cmd == "measure":
        a, _, b = args.seeds.partition("-")
        measure(args.variants, range(int(a), int(b or a) + 1), args.workers, args.out)
    elif args.cmd == "table":
        print(table(args.out, args.variants))
        for m, b in args.pair:
            print(paired(args.out, m, b))
    elif args.cmd == "rundir":
        for rd in args.runs:
            print(rundir_table(rd))
    else:
        for rd in args.runs:
            diag(rd, args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
