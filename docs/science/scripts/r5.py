"""Round 5 (issue 13): one variant of `stable` on the MuJoCo arm, the paper's 3-task schedule.

    python r5.py LABEL SEEDS [PRESETS] [key=value ...]
    e.g. python r5.py norm 0-4 stable actor.error_clip_mode=norm

SEEDS: "0-4" or "0,3,7".  PRESETS: comma list (default "stable"); "stable-no-lhl,stable-hybrid-only"
are run with the same overrides when named.  Values are parsed as Python literals.  Writes
r5_out/LABEL__PRESET.json (per seed: per-task RMS, task-1 noise-free tail = RMS over task-local
steps 2000-2999, final feed-forward at rest, diverged) and prints a one-line summary.
Uses the numba backend (R5_BACKEND=numpy for the reference) (checked against numpy on seed 0 to ~1e-8 in the RMS).
"""
import ast, json, os, sys
import numpy as np
from lhl_mujoco.runs.spec import RunSpec, run_spec
from lhl_mujoco.analysis.metrics import task_metrics
from lhl_mujoco.plants.dynamics import gravity_torque

BACKEND = os.environ.get("R5_BACKEND", "numba")  # R5_BACKEND=numpy for the reference path
GRAV = gravity_torque(np.zeros(2))  # true gravity torque at the rest pose q = 0


def seeds_of(s):
    if "-" in s:
        a, b = s.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(v) for v in s.split(",")]


def parse(kv):
    k, v = kv.split("=", 1)
    try:
        v = ast.literal_eval(v)
    except (ValueError, SyntaxError):
        pass
    return k, v


def one(preset, seed, ov):
    try:  # the backend is a run option (RunSpec.backend); older trees had it as a config key
        spec = RunSpec(label=preset, controller=preset, seed=seed, overrides=tuple(ov), backend=BACKEND)
    except TypeError:
        spec = RunSpec(label=preset, controller=preset, seed=seed, overrides=tuple(ov) + (("backend", BACKEND),))
    rec = run_spec(spec)
    m = task_metrics(rec)
    return {"seed": seed, "rms": [t["rms_error"] for t in m], "tail": [t["final_rms_error"] for t in m],
            "ff": rec.meta["final_feedforward"], "diverged": any(t["diverged"] for t in m)}


def main():
    label, seeds = sys.argv[1], seeds_of(sys.argv[2])
    rest = sys.argv[3:]
    presets = ["stable"]
    if rest and "=" not in rest[0]:
        presets, rest = rest[0].split(","), rest[1:]
    ov = [parse(kv) for kv in rest]
    os.makedirs("r5_out", exist_ok=True)
    for p in presets:
        rows = [one(p, s, ov) for s in seeds]
        json.dump({"label": label, "preset": p, "overrides": ov, "seeds": seeds, "gravity": GRAV.tolist(), "rows": rows},
                  open(f"r5_out/{label}__{p}.json", "w"), indent=1)
        ok = [r for r in rows if not r["diverged"]]
        t1 = np.array([r["tail"][0] for r in ok]); ff = np.array([r["ff"] for r in ok]) if ok else np.zeros((0, 2))
        rms = np.array([r["rms"] for r in ok]) if ok else np.zeros((0, 3))
        print(f"{label:28s} {p:20s} n={len(rows)} div={len(rows) - len(ok)} tail1={t1.mean():.3f}±{t1.std(ddof=1) if len(t1) > 1 else 0:.3f} "
              f"ff=({ff[:, 0].mean():.1f}±{ff[:, 0].std(ddof=1):.1f}, {ff[:, 1].mean():.1f}±{ff[:, 1].std(ddof=1):.1f}) "
              f"rms=({', '.join(f'{v:.3f}' for v in rms.mean(0))})", flush=True)


if __name__ == "__main__":
    main()
