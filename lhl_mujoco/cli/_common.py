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
from lhl_mujoco.errors import ConfigError, RunIncomplete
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


MAX_SEEDS = 10_000


def seeds_arg(text: str) -> list[int]:
    """argparse type of ``--seeds``: a count N (seeds 0..N-1) or a list ``0,3,7`` / ``0-9``, each seed once.

    The number of seeds is counted before any list is built: ``0-1000000000`` is refused at once."""
    bad = argparse.ArgumentTypeError(f"--seeds takes a count N (seeds 0..N-1) or a list like 0,3,7 or 0-9 of "
                                     f"non-negative integers, got {text!r}")
    too_many = f"--seeds: {{}} seeds is more than the {MAX_SEEDS} a run takes"
    try:
        if "," in text or "-" in text.strip("-"):
            parts = []
            for part in text.split(","):
                if "-" in part:
                    a, b = part.split("-")
                    a, b = int(a), int(b)
                    if b < a or a < 0:
                        raise bad
                    parts.append((a, b))
                elif part:
                    parts.append((int(part), int(part)))
            if not parts or min(a for a, _ in parts) < 0:
                raise bad
            count = sum(b - a + 1 for a, b in parts)
            if count > MAX_SEEDS:
                raise argparse.ArgumentTypeError(too_many.format(count))
            out = [s for a, b in parts for s in range(a, b + 1)]
        else:
            n = int(text)
            if n < 1:
                raise argparse.ArgumentTypeError(f"--seeds count must be >= 1, got {n}")
            if n > MAX_SEEDS:
                raise argparse.ArgumentTypeError(too_many.format(n))
            out = list(range(n))
    except ValueError:
        raise bad from None
    seen, dup = set(), None
    for s in out:
        if s in seen:
            dup = s
            break
        seen.add(s)
    if dup is not None:
        raise argparse.ArgumentTypeError(f"--seeds lists seed {dup} more than once ({text!r}); each seed runs once")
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
                   help="replace the run lhl-mujoco wrote in a non-empty --out (kept in previous-run/ until the new one "
                        "completes; a directory holding anything else is refused; default: refuse)")
    p.add_argument("--resume", action="store_true",
                   help="finish an incomplete run in --out: its finished rollouts are kept, only the rest run (default: off)")
    p.add_argument("--seeds", type=seeds_arg, default=None,
                   help="a count N (seeds 0..N-1) or a list 0,3,7 / 0-9, each seed once (default: the study's 0 / the scenario's seeds)")
    p.add_argument("--workers", type=workers_arg, default=None,
                   help=f"rollouts in parallel processes, 1..{MAX_WORKERS} (default: CPU count, at most 8; here {default_workers()})")
    p.add_argument("--plant", choices=("mujoco", "analytic"), default=None,
                   help="MuJoCo physics or the analytic model of the paper's arm (default: mujoco / the scenario's engine)")
    p.add_argument("--no-video", action="store_true", help="skip the off-screen task-switch video (default: render it)")
    p.add_argument("--no-figures", action="store_true",
                   help="skip the figures (PNG): metrics.json, the tables, the records and the report only, the report saying "
                        "so; the quick way to get the numbers of a long run (default: draw them)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (default: show it)")
    p.add_argument("--verbose", action="store_true", help="print every preset's configuration in full before the run (default: off)")
    p.add_argument("--backend", choices=tuple(BACKENDS), default=None,
                   help=f"controller hot path: numba (compiled) or numpy (the reference) (default {DEFAULT_BACKEND}); "
                        "the same arithmetic up to rounding (~cond(M) * eps per step); every option runs on both")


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


def open_run(out, overwrite: bool, video: bool, model=None, resume: bool = False) -> RunDirectory:
    """Before any computation: check that a video can be rendered (when asked for), then open
    ``--out`` (refused when a file, unwritable, locked, of another kind, or non-empty without
    ``--overwrite`` / ``--resume``; ``--overwrite`` refuses a directory lhl-mujoco did not write)."""
    if overwrite and resume:
        raise ConfigError("--overwrite and --resume exclude each other: --resume keeps the finished rollouts, --overwrite replaces the run")
    if video:
        check_rendering(*(() if model is None else (model,)))
    return RunDirectory.open(out, overwrite=overwrite, resume=resume)


def check_out(out, overwrite: bool, resume: bool = False) -> None:
    """Refuse an unusable ``--out`` without touching it (the checks :func:`open_run` repeats under the lock)."""
    if overwrite and resume:
        raise ConfigError("--overwrite and --resume exclude each other: --resume keeps the finished rollouts, --overwrite replaces the run")
    RunDirectory(out, overwrite=overwrite, resume=resume).check()


def resumed(store, specs) -> None:
    """Say how many rollouts a resumed run already has."""
    have = sum(store.load(s) is not None for s in specs)
    if have:
        print(f"resuming: {have} of {len(specs)} rollouts already finished in {store.rd.path}; running the other {len(specs) - have}")


def write_interrupted(exc, partial, rd: RunDirectory, command: str, draw_figures: bool = True) -> int:
    """After Ctrl-C (``exc``, a RunInterrupted) or lost workers (a RunIncomplete): write what
    finished (``partial``, a StudyResult or None) as an incomplete run that says so, without a
    video (and without figures when ``draw_figures`` is False: ``--no-figures``); the finished
    rollouts stay in ``rollouts/`` for ``--resume``.  Returns the exit status: 130 after Ctrl-C, 1
    after lost workers."""
    n, total = sum(r is not None for r in exc.records), len(exc.specs)
    if isinstance(exc, RunIncomplete):
        names = "; ".join(f"{exc.specs[i].label} seed {exc.specs[i].seed} ({why})" for i, why in exc.lost)
        reason = (f"{len(exc.lost)} of {total} rollouts were lost (their worker died): {names}; the other {n} are written; "
                  "rerun the same command with --resume to run only the lost ones")
    else:
        reason = f"interrupted (Ctrl-C) after {n} of {total} rollouts; only the finished ones are written; --resume finishes the run"
    written = False
    if partial is not None:
        try:
            write_run(partial, rd, video=False, command=command, incomplete=reason, draw_figures=draw_figures)
            written = True
        except Exception as err:  # a partial study that cannot be scored (e.g. no baseline yet)
            reason += f" (the report could not be built: {type(err).__name__})"
    if not written:
        rd.finish(command=command, versions=versions(), complete=False, reason=reason)
    where = f"{'written to' if written else 'nothing to report;'} {rd.path} (an incomplete run, see INCOMPLETE)"
    if isinstance(exc, RunIncomplete):
        print(f"lhl-mujoco: error: {exc}; {where}; rerun with --resume to finish it", file=sys.stderr)
        return 1
    print(f"lhl-mujoco: interrupted: {n} of {total} rollouts finished; {where}", file=sys.stderr)
    return 130


def finish(result, rd, video, command, draw_figures: bool = True, continual: dict | None = None):
    t0 = time.perf_counter()
    metrics = write_run(result, rd, video=video, command=command, draw_figures=draw_figures, continual=continual)
    out = rd.path if isinstance(rd, RunDirectory) else rd
    drawn = "figures" if draw_figures else "no figures (--no-figures)"
    print(f"wrote {out}/report.md, report.html, metrics.json and {drawn} ({time.perf_counter() - t0:.0f} s)")
    found = verdict(metrics, continual)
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
