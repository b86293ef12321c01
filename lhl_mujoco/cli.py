"""The ``lhl-mujoco`` command.

    lhl-mujoco reproduce lifelong|hybrid [options]   Section IV-B / IV-A on the MuJoCo arm
    lhl-mujoco run SCENARIO.toml [options]           a user's own scenario
    lhl-mujoco crosscheck [--json PATH]              MuJoCo vs the analytic model
    lhl-mujoco bench [--json PATH]                   controller speed and real-time factors
    lhl-mujoco presets [NAME]                        list the presets or print one in full

Bad input prints one line ``lhl-mujoco: error: ...`` and exits 2.
"""
from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from . import __version__


def _seeds(text: str) -> list[int]:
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


def _steps(text: str) -> tuple:
    try:
        out = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--steps takes comma-separated positive integers, got {text!r}") from None
    if not out or min(out) <= 0:
        raise argparse.ArgumentTypeError(f"--steps takes comma-separated positive integers, got {text!r}")
    return out


def _families(preset: str | None, kind: str) -> list[str]:
    from .presets import PRESETS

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


def _common(p: argparse.ArgumentParser, default_out: str):
    p.add_argument("--out", default=default_out, help=f"run directory (default {default_out})")
    p.add_argument("--seeds", type=_seeds, default=None, help="a count N (seeds 0..N-1) or a list 0,3,7 / 0-9")
    p.add_argument("--workers", type=int, default=None, help="seeds in parallel processes (default: CPU count, max 8)")
    p.add_argument("--plant", choices=("mujoco", "analytic"), default=None, help="MuJoCo physics (default) or the analytic model")
    p.add_argument("--no-video", action="store_true", help="skip the off-screen task-switch video")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--backend", choices=("numpy", "numba"), default=None,
                   help="controller hot path: numpy (reference, default) or numba (compiled; stable ~25x, paper presets ~7x faster per step; the same arithmetic up to rounding, ~cond(M) * eps per step)")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``lhl-mujoco: error: ...``, exit 2)."""

    def error(self, message):
        self.exit(2, f"lhl-mujoco: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="lhl-mujoco", description="Lifelong hybrid learning optimal adaptive tracking on MuJoCo arms.")
    ap.add_argument("--version", action="version", version=f"lhl-mujoco {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    rp = sub.add_parser("reproduce", help="run a study of Section IV")
    rp.add_argument("study", choices=("lifelong", "hybrid"))
    _common(rp, "")
    rp.add_argument("--preset", default=None, help="preset family: stable, paper, or a preset name; comma-separated (default stable,paper)")
    rp.add_argument("--steps", type=_steps, default=None, help="steps per task (lifelong default 3000,3000,4000; hybrid 3000)")
    rp.add_argument("--global-clock", action="store_true", help="eq (41) on the global clock, as printed (default: restart per task)")
    rp.add_argument("--no-context", action="store_true", help="skip the u0 / computed-torque / LQ context rows")
    rp.add_argument("--L", default="0,1,3,10", help="inner-iteration counts of the hybrid study")
    rn = sub.add_parser("run", help="run a TOML scenario")
    rn.add_argument("scenario")
    _common(rn, "")
    cc = sub.add_parser("crosscheck", help="MuJoCo vs analytic model")
    cc.add_argument("--json", default=None)
    cc.add_argument("--seed", type=int, default=0)
    be = sub.add_parser("bench", help="controller speed and real-time factors")
    be.add_argument("--json", default=None)
    be.add_argument("--steps", type=int, default=2000)
    pr = sub.add_parser("presets", help="list presets or print one")
    pr.add_argument("name", nargs="?")
    return ap


def _finish(result, out, video, command):
    from .report import write_run

    t0 = time.perf_counter()
    metrics = write_run(result, out, video=video, command=command)
    print(f"wrote {out}/report.md, metrics.json and figures ({time.perf_counter() - t0:.0f} s)")
    for fam, entry in metrics["summary"].items():
        claims = entry.get("claims")
        if claims:
            c = claims["claims"]
            def f(k):
                v = c[k]["mean"]
                return "n/a" if v is None else f"{v:+.1f} %"
            print(f"  {fam}: {entry['method']} vs {entry['baseline']} (reductions, positive = lower): "
                  f"task-3 RMS {f('task3_rms_reduction')} (paper 44 %), task-3 cost {f('task3_cost_reduction')} (paper 31 %), "
                  f"total cost {f('total_cost_reduction')} (paper 68 %)")
        for lab, s in entry["per_controller"].items():
            rms = [t["rms_error"]["mean"] for t in s["tasks"]]
            div = s["total"]["n_diverged"]
            print(f"    {lab:<34} RMS per task {', '.join('n/a' if v is None else f'{v:.3f}' for v in rms)}" + (f"  diverged {div}/{s['n_records']}" if div else ""))


def cmd_reproduce(args) -> int:
    from .presets import get_preset
    from .studies import default_workers, run_study

    fams = _families(args.preset, args.study)
    seeds = args.seeds or [0]
    workers = args.workers or min(default_workers(), max(1, len(seeds) * 4))
    out = Path(args.out or f"runs/{args.study}")
    L_values = tuple(int(v) for v in args.L.split(","))
    print(f"lhl-mujoco {__version__}: reproduce {args.study}, families {fams}, seeds {seeds}, plant {args.plant or 'mujoco'}, workers {workers}")
    for fam in fams:
        name = {"paper": "paper-lifelong" if args.study == "lifelong" else "paper-hybrid"}.get(fam, fam)
        print(get_preset(name).pretty())
    res = run_study(args.study, fams, seeds, workers, progress=not args.quiet, plant=args.plant or "mujoco", backend=args.backend,
                    steps=args.steps, restart_clock=not args.global_clock, context=not args.no_context,
                    **({"L_values": L_values} if args.study == "hybrid" else {}))
    _finish(res, out, not args.no_video, "lhl-mujoco " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    return 0


def cmd_run(args) -> int:
    from .scenario import load_scenario, scenario_specs
    from .studies import StudyResult, default_workers, run_many

    sc = load_scenario(args.scenario)
    specs, fam = scenario_specs(sc, args.seeds, args.plant)
    if args.backend:
        import dataclasses

        specs = [dataclasses.replace(s, overrides=tuple(s.overrides) + (("backend", args.backend),)) if s.controller != "u0" else s for s in specs]
    workers = args.workers or default_workers()
    print(f"lhl-mujoco {__version__}: scenario {sc['name']} ({args.scenario}), {len(specs)} rollouts, workers {workers}")
    print(sc["config"].pretty())
    records = run_many(specs, workers, progress=not args.quiet)
    res = StudyResult("scenario", records, specs, fam, {"plant": args.plant or sc["engine"], "scenario": sc["source"], "seeds": sorted({s.seed for s in specs})})
    _finish(res, Path(args.out or f"runs/{sc['name']}"), not args.no_video and sc["n"] == 4 and not sc["model"], "lhl-mujoco run " + args.scenario)
    return 0


def cmd_crosscheck(args) -> int:
    from .crosscheck import main as cc_main

    argv = (["--json", args.json] if args.json else []) + ["--seed", str(args.seed)]
    return cc_main(argv)


def cmd_bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(args)


def cmd_presets(args) -> int:
    from .presets import PRESETS, get_preset

    if args.name:
        print(get_preset(args.name).pretty())
    else:
        for name, c in PRESETS.items():
            print(f"{name:<34} gamma={c.gamma:g} R={c.R[0]:g} critic={c.critic.kind}/{c.critic.law} L={c.critic.inner_iterations} "
                  f"critic-ewc={c.critic.ewc} actor-consolidation={c.actor.consolidation} policy={c.policy}")
    return 0


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    handlers = {"reproduce": cmd_reproduce, "run": cmd_run, "crosscheck": cmd_crosscheck, "bench": cmd_bench, "presets": cmd_presets}
    try:
        return handlers[args.cmd](args) or 0
    except (ValueError, FileNotFoundError, OSError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"lhl-mujoco: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lhl-mujoco: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
