"""Section IV as runnable studies: the hybrid study (IV-A) and the lifelong study (IV-B).

A study is a list of :class:`RunSpec` (controller x seed), run in parallel processes
(``workers``), then scored (metrics.py), plotted (figures/), rendered (rendering.py) and
written up (report.py) into one run directory.  Every variant of one seed shares the plant,
the initial state, the reference and the probing-noise sequence (the noise generator is seeded
by the seed alone), so a comparison differs only in the feature under study.
"""
from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import json
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lhl_mujoco import __version__
from lhl_mujoco.backends import DEFAULT_BACKEND
from lhl_mujoco.core.presets_lifelong import LIFELONG_CONFLICT_ROWS, LIFELONG_RBF_ROWS
from lhl_mujoco.core.problem import stage_cost
from lhl_mujoco.errors import ConfigError, RunInterrupted
from lhl_mujoco.runs.probes import DEFAULT_EVERY
from lhl_mujoco.runs.record import Record, jsonable
from lhl_mujoco.runs.scenario import check_size
from lhl_mujoco.runs.spec import CONTEXT, RunSpec, run_spec


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C goes to the parent, which stops the workers itself (a worker that
    caught it would die mid-rollout and break the pool before the parent could collect).

    A worker that ignores SIGINT must still never outlive its parent (a parent killed with
    SIGKILL cannot stop it): on Linux the kernel sends it SIGTERM when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()


def die_with_parent() -> None:
    """Pool-worker initializer: on Linux, ask the kernel for SIGTERM when the parent process dies,
    so a parent killed with SIGKILL leaves no worker behind (elsewhere: nothing)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass


def _stop_pool(ex: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what has not started and terminate the worker processes
    (``shutdown`` alone waits for every running rollout to finish)."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(2.0)
            if p.is_alive():
                p.kill()


def run_many(specs, workers: int = 1, progress: bool = True) -> list[Record]:
    """Run every spec (in ``workers`` processes when > 1), keeping the input order.

    Raises
    ------
    RunInterrupted
        On Ctrl-C (SIGINT): the workers are terminated at once, and the exception holds the
        records finished so far (``records``, None where a spec did not finish) and the specs.
    """
    specs = list(specs)
    if int(workers) != workers or workers < 1:
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    bar = None
    if progress:
        bar = tqdm(total=len(specs), desc="rollouts", unit="run", dynamic_ncols=True)
    out: list = [None] * len(specs)
    try:
        if workers <= 1 or len(specs) <= 1:
            for i, s in enumerate(specs):
                out[i] = run_spec(s)
                if bar:
                    bar.set_postfix_str(f"{s.label} seed {s.seed}")
                    bar.update(1)
        else:
            ex = ProcessPoolExecutor(max_workers=min(int(workers), len(specs)), initializer=_ignore_sigint)
            try:
                futs = {ex.submit(run_spec, s): i for i, s in enumerate(specs)}
                for f in as_completed(futs):
                    out[futs[f]] = f.result()
                    if bar:
                        bar.update(1)
            except BaseException:
                _stop_pool(ex)
                raise
            ex.shutdown(wait=True)
    except KeyboardInterrupt as exc:
        if isinstance(exc, RunInterrupted):
            raise
        raise RunInterrupted(out, specs) from None
    finally:
        if bar:
            bar.close()
    return out


# ---------------------------------------------------------------------------- study definitions
def lifelong_variants(family: str) -> list[tuple[str, str, tuple]]:
    """(label, controller, overrides) rows of the lifelong study for one preset family."""
    if family == "paper":
        return [("paper-lifelong", "paper-lifelong", ()), ("no-lhl", "no-lhl", ())]
    if family == "stable":
        return [(n, n, ()) for n in ("stable", "stable-no-lhl", "stable-hybrid-only", "stable-critic-ewc-only",
                                      "stable-actor-consolidation-only", "stable-replay-off")]
    if family == "lifelong-conflict":  # the suite study's rows (core/presets_lifelong.py)
        return [(n, n, ()) for n in LIFELONG_CONFLICT_ROWS]
    if family == "lifelong-rbf":  # round 3: the actor (and critic) on RBFs of q_d
        return [(n, n, ()) for n in LIFELONG_RBF_ROWS]
    return [(family, family, ())]


def hybrid_variants(family: str, L_values=(0, 1, 3, 10)) -> list[tuple[str, str, tuple]]:
    base = "paper-hybrid" if family == "paper" else family
    rows = []
    for L in L_values:
        label = ("aotc (L=0)" if family == "paper" else f"{base} L=0") if L == 0 else f"{base} L={L}"
        rows.append((label, base, (("critic.inner_iterations", int(L)),)))
    return rows


@dataclass
class StudyResult:
    kind: str
    records: list
    specs: list
    families: dict  # family -> {"method": label, "baseline": label, "labels": [...], "cost_preset": name}
    options: dict = field(default_factory=dict)


def build_specs(kind: str, families, seeds, plant="mujoco", steps=None, restart_clock=True, model_path="",
                g_source="analytic", callback_route=True, context=True, L_values=(0, 1, 3, 10), backend=DEFAULT_BACKEND,
                suite="", probe_every=None):
    """The specs of a study; ``suite`` (lifelong only): a suite of runs/suites.py instead of the paper's
    schedule (its context rows leave out the LQ tracker, which is posed at q = 0 for eq (41)).
    ``probe_every``: steps between the continual-learning probes (runs/probes.py; 0 = none); default
    ``probes.DEFAULT_EVERY`` with a suite (the forgetting and workspace figures read them), else none."""
    if suite and kind != "lifelong":
        raise ValueError("a suite is a lifelong schedule; use it with the lifelong study")
    if kind == "lifelong":
        steps = tuple(steps or (3000, 3000, 4000))
    elif kind == "hybrid":
        steps = tuple(steps or (3000,))
    else:
        raise ValueError(f"unknown study {kind!r}; expected 'lifelong' or 'hybrid'")
    check_size(sum(int(k) for k in steps), 4, 2, len(list(seeds)) * 12 * max(1, len(list(families))), "--steps")
    common = dict(plant=plant, steps=steps, restart_clock=restart_clock, model_path=model_path,
                  g_source=g_source, callback_route=callback_route, backend=backend or DEFAULT_BACKEND, suite=suite,
                  probe_every=int((DEFAULT_EVERY if suite else 0) if probe_every is None else probe_every))
    specs, fam_info = [], {}
    for fam in families:
        rows = lifelong_variants(fam) if kind == "lifelong" else hybrid_variants(fam, L_values)
        cost_preset = rows[0][1]
        labels = [r[0] for r in rows]
        if kind == "lifelong":
            method, baseline = labels[0], labels[1] if len(labels) > 1 else labels[0]
        else:
            method, baseline = labels[-1], labels[0]
        if context:
            for c in CONTEXT:
                if (c == "computed-torque" and fam != families[0]) or (c == "lq" and suite):
                    continue
                rows.append((f"{c} [{cost_preset}]", c, ()))
        fam_info[fam] = {"method": method, "baseline": baseline, "labels": [r[0] for r in rows], "cost_preset": cost_preset}
        for label, ctrl, ov in rows:
            for s in seeds:
                specs.append(RunSpec(label=label, controller=ctrl, seed=int(s), overrides=ov, cost_preset=cost_preset, **common))
    return specs, fam_info


def run_study(kind: str, families=("stable", "paper"), seeds=(0,), workers: int = 1, progress: bool = True, **kw) -> StudyResult:
    specs, fam = build_specs(kind, list(families), list(seeds), **kw)
    options = {"seeds": list(seeds), **kw}
    try:
        records = run_many(specs, workers, progress)
    except RunInterrupted as exc:
        exc.result = partial_result(StudyResult(kind, exc.records, specs, fam, options))
        raise
    return StudyResult(kind, records, specs, fam, options)


def partial_result(result: StudyResult) -> StudyResult | None:
    """What an interrupted study finished: the records that completed (and their specs), each
    family keeping the labels that have records; None when nothing (or no family) finished."""
    done = [(r, s) for r, s in zip(result.records, result.specs) if r is not None]
    if not done:
        return None
    have = {s.label for _, s in done}
    fams = {}
    for name, info in result.families.items():
        labels = [lab for lab in info["labels"] if lab in have]
        if info["method"] in have and info["baseline"] in have:
            fams[name] = {**info, "labels": labels}
    if not fams:
        return None
    keep = {lab for info in fams.values() for lab in info["labels"]}
    done = [(r, s) for r, s in done if s.label in keep]
    return StudyResult(result.kind, [r for r, _ in done], [s for _, s in done], fams,
                       {**result.options, "interrupted": True, "n_finished": len(done), "n_planned": len(result.specs)})


def recost(record: Record, Q, R) -> Record:
    """The same rollout scored with another (Q, R) (context rows shared across families)."""
    e = record.x[:-1] - record.xd[:-1]
    cost = stage_cost(e, record.u, Q, R)
    return dataclasses.replace(record, cost=cost)


def versions() -> dict:
    import mujoco

    return {"lhl_mujoco": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__}


def write_json(obj, path: Path):
    path.write_text(json.dumps(jsonable(obj), indent=2, allow_nan=False))
    return path


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))
