"""Argument types and options shared by the commands, the run directory opened before any
computation, the "Reproduce with" command line, and the summary printed after a run."""
from __future__ import annotations

import argparse
import shlex
import sys
import textwrap
import time

from lhl_mujoco.analysis.rendering import check_rendering
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.analysis.verdict import verdict
from lhl_mujoco.backends import BACKENDS, DEFAULT_BACKEND
from lhl_mujoco.core.config import did_you_mean
from lhl_mujoco.core.presets import PRESETS
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.runs.rundir import RunDirectory
from lhl_mujoco.runs.studies import default_workers, versions

#: Preset families: a name that stands for a group of presets, the same in ``--preset`` and in
#: ``lhl-mujoco presets NAME`` (which lists the family's presets).
FAMILIES = {
    "paper": ("paper-lifelong", "no-lhl", "paper-hybrid", "aotc"),
}
#: Names that select the paper family in ``--preset``.
PAPER_ALIASES = ("paper", "paper-lifelong", "paper-hybrid", "no-lhl", "aotc")

MAX_WORKERS = 256


def seeds_arg(text: str) -> list[int]:
    """argparse type of ``--seeds``: a count N (seeds 0..N-1) or a list ``0,3,7`` / ``0-9``, each seed once."""
    try:
        if "," in text or "-" in text.strip("-"):
            out = []
            for part in text.split(","):
                if "-" in part:
                    a, b = part.split("-")
                    a, b = int(a), int(b)
                    if b < a:
                        raise ValueError
                    out += list(range(a, b + 1))
                elif part:
                    out.append(int(part))
            if not out or min(out) < 0:
                raise ValueError
        else:
            n = int(text)
            if n < 1:
                raise argparse.ArgumentTypeError(f"--seeds count must be >= 1, got {n}")
            out = list(range(n))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds takes a count N (seeds 0..N-1) or a list like 0,3,7 or 0-9 of "
                                         f"non-negative integers, got {text!r}") from None
    dup = sorted({s for s in out if out.count(s) > 1})
    if dup:
        raise argparse.ArgumentTypeError(f"--seeds lists seed {dup[0]} more than once ({text!r}); each seed runs once")
    if len(out) > 10_000:
        raise argparse.ArgumentTypeError(f"--seeds: {len(out)} seeds is more than the 10000 a run takes")
    return out


def workers_arg(text: str) -> int:
    """argparse type of ``--workers``: a positive integer (at most 256)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers takes a positive integer, got {text!r}") from None
    if not 1 <= n <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"--workers takes an integer in 1..{MAX_WORKERS}, got {n}")
    return n


def steps_arg(text: str) -> tuple:
    try:
        out = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--steps takes comma-separated positive integers, got {text!r}") from None
    if not out or min(out) <= 0:
        raise argparse.ArgumentTypeError(f"--steps takes comma-separated positive integers, got {text!r}")
    return out


def families(preset: str | None, kind: str) -> list[str]:
    """The preset families of ``--preset`` (default ``stable,paper``): ``paper`` (or any paper preset's
    name) selects the paper family; any other preset name is its own family."""
    if preset is None:
        return ["stable", "paper"]
    fams = []
    for p in preset.split(","):
        if p in PAPER_ALIASES:
            fams.append("paper")
        elif p in PRESETS:
            fams.append(p)
        else:
            names = [*FAMILIES, *PRESETS]
            raise ConfigError(f"--preset: unknown preset or family {p!r}" + (did_you_mean(p, names) or "; `lhl-mujoco presets` lists them"))
    return list(dict.fromkeys(fams))


def add_run_options(p: argparse.ArgumentParser, default_out: str):
    p.add_argument("--out", default=None, help=f"run directory; must be empty or new unless --overwrite (default {default_out})")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run in a non-empty --out (its old files are removed when the run starts; default: refuse)")
    p.add_argument("--seeds", type=seeds_arg, default=None,
                   help="a count N (seeds 0..N-1) or a list 0,3,7 / 0-9, each seed once (default: the study's 0 / the scenario's seeds)")
    p.add_argument("--workers", type=workers_arg, default=None,
                   help=f"rollouts in parallel processes, 1..{MAX_WORKERS} (default: CPU count, at most 8; here {default_workers()})")
    p.add_argument("--plant", choices=("mujoco", "analytic"), default=None,
                   help="MuJoCo physics or the analytic model of the paper's arm (default: mujoco / the scenario's engine)")
    p.add_argument("--no-video", action="store_true", help="skip the off-screen task-switch video (default: render it)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (default: show it)")
    p.add_argument("--verbose", action="store_true", help="print every preset's configuration in full before the run (default: off)")
    p.add_argument("--backend", choices=tuple(BACKENDS), default=None,
                   help=f"controller hot path: numba (compiled) or numpy (the reference) (default {DEFAULT_BACKEND}); "
                        "the same arithmetic up to rounding (~cond(M) * eps per step); options numba does not cover run numpy, with a warning")


def format_seeds(seeds) -> str:
    """``--seeds`` text for a list: ``0-9`` when contiguous, else ``0,3,7``."""
    seeds = [int(s) for s in seeds]
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


def command_line(words, options) -> str:
    """The "Reproduce with" line: ``lhl-mujoco`` + ``words`` + every ``(flag, value)`` of ``options``
    (value True: a bare flag; None / False: left out), shell-quoted."""
    toks = ["lhl-mujoco", *map(str, words)]
    for flag, value in options:
        if value is None or value is False:
            continue
        toks.append(flag)
        if value is not True:
            toks.append(str(value))
    return " ".join(shlex.quote(t) for t in toks)


def open_run(out, overwrite: bool, video: bool, model=None) -> RunDirectory:
    """Before any computation: check that a video can be rendered (when asked for), then open
    ``--out`` (refused when a file, unwritable, locked, or non-empty without ``--overwrite``)."""
    if video:
        check_rendering(*(() if model is None else (model,)))
    return RunDirectory.open(out, overwrite=overwrite)


def write_interrupted(exc, partial, rd: RunDirectory, command: str) -> int:
    """After Ctrl-C (``exc``, a RunInterrupted): write what finished (``partial``, a StudyResult or
    None) as an incomplete run that says so, without a video; returns the exit status 130."""
    n, total = sum(r is not None for r in exc.records), len(exc.specs)
    reason = f"interrupted (Ctrl-C) after {n} of {total} rollouts; only the finished ones are written"
    written = False
    if partial is not None:
        try:
            write_run(partial, rd, video=False, command=command, incomplete=reason)
            written = True
        except Exception as err:  # a partial study that cannot be scored (e.g. no baseline yet)
            reason += f" (the report could not be built: {type(err).__name__})"
    if not written:
        rd.finish(command=command, versions=versions(), complete=False, reason=reason)
    print(f"lhl-mujoco: interrupted: {n} of {total} rollouts finished; "
          f"{'written to' if written else 'nothing to report;'} {rd.path} (an incomplete run, see INCOMPLETE)", file=sys.stderr)
    return 130


def finish(result, rd, video, command):
    t0 = time.perf_counter()
    metrics = write_run(result, rd, video=video, command=command)
    out = rd.path if isinstance(rd, RunDirectory) else rd
    print(f"wrote {out}/report.md, report.html, metrics.json and figures ({time.perf_counter() - t0:.0f} s)")
    found = verdict(metrics)
    if found:
        print("Verdict:")
        for line in found:
            print(textwrap.fill(line.replace("**", "").replace("`", ""), width=110, initial_indent="  - ", subsequent_indent="    "))
    for fam, entry in metrics["summary"].items():
        print(f"  {fam}: RMS ||e|| per task, mean over seeds:")
        for lab, s in entry["per_controller"].items():
            rms = [t["rms_error"]["mean"] for t in s["tasks"]]
            div = s["total"]["n_diverged"]
            print(f"    {lab:<34} RMS per task {', '.join('n/a' if v is None else f'{v:.3f}' for v in rms)}" + (f"  diverged {div}/{s['n_records']}" if div else ""))
    return metrics
