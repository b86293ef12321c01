"""Argument types and options shared by the commands, and the summary printed after a run."""
from __future__ import annotations

import argparse
import time

from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.backends import BACKENDS, DEFAULT_BACKEND
from lhl_mujoco.core.presets import PRESETS


def seeds_arg(text: str) -> list[int]:
    try:
        if "," in text or "-" in text.strip("-"):
            out = []
            for part in text.split(","):
                if "-" in part:
                    a, b = part.split("-")
                    out += list(range(int(a), int(b) + 1))
                elif part:
                    out.append(int(part))
            if not out:
                raise ValueError
            return out
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds takes a count N (seeds 0..N-1) or a list like 0,3,7 or 0-9, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"--seeds count must be >= 1, got {n}")
    return list(range(n))


def steps_arg(text: str) -> tuple:
    try:
        out = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--steps takes comma-separated positive integers, got {text!r}") from None
    if not out or min(out) <= 0:
        raise argparse.ArgumentTypeError(f"--steps takes comma-separated positive integers, got {text!r}")
    return out


def families(preset: str | None, kind: str) -> list[str]:
    if preset is None:
        return ["stable", "paper"]
    fams = []
    for p in preset.split(","):
        if p in ("paper", "paper-lifelong", "paper-hybrid", "no-lhl", "aotc"):
            fams.append("paper")
        elif p in PRESETS or p == "stable":
            fams.append(p)
        else:
            raise ValueError(f"unknown preset {p!r}; available: paper, {', '.join(PRESETS)}")
    return list(dict.fromkeys(fams))


def add_run_options(p: argparse.ArgumentParser, default_out: str):
    p.add_argument("--out", default=default_out, help=f"run directory (default {default_out})")
    p.add_argument("--seeds", type=seeds_arg, default=None, help="a count N (seeds 0..N-1) or a list 0,3,7 / 0-9")
    p.add_argument("--workers", type=int, default=None, help="seeds in parallel processes (default: CPU count, max 8)")
    p.add_argument("--plant", choices=("mujoco", "analytic"), default=None, help="MuJoCo physics (default) or the analytic model")
    p.add_argument("--no-video", action="store_true", help="skip the off-screen task-switch video")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--backend", choices=tuple(BACKENDS), default=None,
                   help=f"controller hot path: numba (compiled, the default: {DEFAULT_BACKEND}) or numpy (the reference); "
                        "the same arithmetic up to rounding (~cond(M) * eps per step); options numba does not cover run numpy, with a warning")


def finish(result, out, video, command):
    t0 = time.perf_counter()
    metrics = write_run(result, out, video=video, command=command)
    print(f"wrote {out}/report.md, metrics.json and figures ({time.perf_counter() - t0:.0f} s)")
    for fam, entry in metrics["summary"].items():
        claims = entry.get("claims")
        if claims:
            c = claims["claims"]
            def f(k, c=c):
                v = c[k]["mean"]
                return "n/a" if v is None else f"{v:+.1f} %"
            print(f"  {fam}: {entry['method']} vs {entry['baseline']} (reductions, positive = lower): "
                  f"task-3 RMS {f('task3_rms_reduction')} (paper 44 %), task-3 cost {f('task3_cost_reduction')} (paper 31 %), "
                  f"total cost {f('total_cost_reduction')} (paper 68 %)")
        for lab, s in entry["per_controller"].items():
            rms = [t["rms_error"]["mean"] for t in s["tasks"]]
            div = s["total"]["n_diverged"]
            print(f"    {lab:<34} RMS per task {', '.join('n/a' if v is None else f'{v:.3f}' for v in rms)}" + (f"  diverged {div}/{s['n_records']}" if div else ""))
