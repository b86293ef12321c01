"""Section IV as runnable studies: the hybrid study (IV-A) and the lifelong study (IV-B).

A study is a list of :class:`RunSpec` (controller x seed), run in parallel processes
(``workers``), then scored (metrics.py), plotted (figures/), rendered (rendering.py) and
written up (report.py) into one run directory.  Every variant of one seed shares the plant,
the initial state, the reference and the probing-noise sequence (the noise generator is seeded
by the seed alone), so a comparison differs only in the feature under study.
"""
from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lhl_mujoco import __version__
from lhl_mujoco.backends import DEFAULT_BACKEND
from lhl_mujoco.core.presets_lifelong import LIFELONG_CL_ROWS, LIFELONG_CONFLICT_ROWS, LIFELONG_RBF_ROWS
from lhl_mujoco.core.problem import stage_cost
from lhl_mujoco.errors import ConfigError, LHLError, RunIncomplete, RunInterrupted
from lhl_mujoco.plants.model import is_paper_arm
from lhl_mujoco.runs.diagnostics import DEFAULT_EVERY as DIAGNOSE_EVERY
from lhl_mujoco.runs.executor import Executor
from lhl_mujoco.runs.keys import spec_key
from lhl_mujoco.runs.probes import DEFAULT_EVERY
from lhl_mujoco.runs.record import Record, jsonable
from lhl_mujoco.runs.rundir import ROLLOUTS
from lhl_mujoco.runs.scenario import check_size
from lhl_mujoco.runs.spec import CONTEXT, RunSpec, make_controller, make_plant, run_spec


class RolloutStore:
    """The finished rollouts of a run, kept in its directory as each finishes (``rollouts/KEY.npz``,
    KEY the content key of :func:`~lhl_mujoco.runs.keys.spec_key`): a lost worker, Ctrl-C or a
    kill costs only the rollouts that were running, and ``--resume`` runs only what is missing.
    :meth:`RunDirectory.finish` removes the folder once the run is complete.

    Parameters
    ----------
    rd : RunDirectory
        The open run directory.
    """

    DIR = ROLLOUTS

    def __init__(self, rd):
        self.rd = rd
        self._keys: dict = {}

    def _name(self, spec) -> str:
        if id(spec) not in self._keys:  # (a spec with scenario tasks holds dicts: not hashable)
            self._keys[id(spec)] = (spec, spec_key(spec))
        return f"{self.DIR}/{self._keys[id(spec)][1]}.npz"

    def load(self, spec) -> Record | None:
        """The stored rollout of ``spec``, or None (missing, or unreadable: then it runs again)."""
        path = self.rd.path / self._name(spec)
        if not path.is_file():
            return None
        try:
            rec = Record.load_npz(path)
        except Exception:  # noqa: BLE001 - a file cut short by a kill: run it again
            return None
        return rec if (rec.label, rec.seed) == (spec.label, spec.seed) else None

    def save(self, spec, record: Record) -> None:
        with self.rd.atomic(self._name(spec)) as tmp:
            record.save_npz(tmp)


def run_many(specs, workers: int = 1, progress: bool = True, store: RolloutStore | None = None) -> list[Record]:
    """Run every spec (in ``workers`` processes when > 1, on :class:`~lhl_mujoco.runs.executor.Executor`),
    keeping the input order.

    Parameters
    ----------
    specs : sequence of RunSpec
        The rollouts.
    workers : int
        Worker processes.
    progress : bool
        A progress bar.
    store : RolloutStore, optional
        Where finished rollouts are kept as they finish; those already there are not run again.

    Raises
    ------
    RunInterrupted
        On Ctrl-C (SIGINT): the workers are terminated at once, and the exception holds the
        records finished so far (``records``, None where a spec did not finish) and the specs.
    RunIncomplete
        A worker died (killed, out of memory, a crash): its rollout is lost, every other one
        ran; the exception holds the records and names the lost ones.
    """
    specs = list(specs)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    out: list = [None] * len(specs)
    if store is not None:
        for i, s in enumerate(specs):
            out[i] = store.load(s)
    todo = [i for i, r in enumerate(out) if r is None]

    def keep(j, rec):
        i = todo[j]
        out[i] = rec
        if store is not None:
            store.save(specs[i], rec)

    try:
        with Executor(min(int(workers), max(1, len(todo)))) as ex:
            lost = ex.run(run_spec, [specs[i] for i in todo], on_result=keep, progress="rollouts" if progress else None)
    except KeyboardInterrupt as exc:
        if isinstance(exc, RunInterrupted):
            raise
        raise RunInterrupted(out, specs) from None
    if lost:
        raise RunIncomplete(out, specs, [(todo[x.index], x.why) for x in lost])
    return out


def preflight(specs) -> None:
    """Every check that can run before computing: build each distinct plant, schedule and
    controller of ``specs`` once (the model's timestep and actuators, the configuration, the
    reference), so that a run that cannot start fails before its run directory is touched.

    Raises
    ------
    ConfigError
        One line naming what cannot be built.
    """
    seen_plant, seen_ctrl = {}, set()
    for s in specs:
        pk = (s.plant, s.model_path, s.g_source)
        try:
            if pk not in seen_plant:
                seen_plant[pk] = make_plant(s)
            sched = s.schedule()
            ck = json.dumps([s.controller, s.overrides, s.cost_preset, s.backend, s.tasks, s.steps, s.suite, s.restart_clock],
                            default=str)
            if ck not in seen_ctrl:
                seen_ctrl.add(ck)
                make_controller(s, seen_plant[pk], sched)
        except LHLError:
            raise
        except (ValueError, TypeError, ArithmeticError, FileNotFoundError) as exc:
            where = f"plant.model {s.model_path}" if s.model_path else f"{s.label}"
            raise ConfigError(f"{where}: {' '.join(str(exc).split()) or type(exc).__name__}") from None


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
    if family in LIFELONG_CL_ROWS:  # round 4: the continual-learning rows (given or detected switches)
        return [(n, n, ()) for n in LIFELONG_CL_ROWS[family]]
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
                suite="", probe_every=None, diagnose_every=None, x0=None, overrides=()):
    """The specs of a study; ``suite`` (lifelong only): a suite of runs/suites.py instead of the paper's
    schedule (its context rows leave out the LQ tracker, which is posed at q = 0 for eq (41)).
    ``probe_every``: steps between the continual-learning probes (runs/probes.py; 0 = none); default
    ``probes.DEFAULT_EVERY`` with a suite (the forgetting and workspace figures read them), else none.
    ``diagnose_every``: steps between the samples of the critic / actor diagnostic (runs/diagnostics.py;
    0 = none); default ``diagnostics.DEFAULT_EVERY`` for the lifelong study (its report's operating-point
    table and greedy-gain figure read it; about 1 % of a run's time), none for the hybrid study.
    ``x0`` (default the paper's) and ``overrides`` (put before every row's own: another arm's sizes,
    gains and noise, ``reproduce --model``) apply to every row."""
    if suite and kind != "lifelong":
        raise ConfigError("a suite is a lifelong schedule; use it with the lifelong study")
    if kind == "lifelong":
        steps = tuple(steps or (3000, 3000, 4000))
    elif kind == "hybrid":
        steps = tuple(steps or (3000,))
    else:
        raise ConfigError(f"unknown study {kind!r}; expected 'lifelong' or 'hybrid'")
    n = 4 if x0 is None else len(x0)
    check_size(sum(int(k) for k in steps), n, n // 2, len(list(seeds)) * 12 * max(1, len(list(families))), "--steps")
    common = dict(plant=plant, steps=steps, restart_clock=restart_clock, model_path=model_path, **({} if x0 is None else {"x0": tuple(x0)}),
                  g_source=g_source, callback_route=callback_route, backend=backend or DEFAULT_BACKEND, suite=suite,
                  probe_every=int((DEFAULT_EVERY if suite else 0) if probe_every is None else probe_every),
                  diagnose_every=int((DIAGNOSE_EVERY if kind == "lifelong" else 0) if diagnose_every is None else diagnose_every))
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
                other_arm = bool(model_path) and not is_paper_arm(model_path)  # computed torque is the paper arm's model
                if (c == "computed-torque" and (fam != families[0] or other_arm)) or (c == "lq" and (suite or other_arm)):
                    continue
                rows.append((f"{c} [{cost_preset}]", c, ()))
        fam_info[fam] = {"method": method, "baseline": baseline, "labels": [r[0] for r in rows], "cost_preset": cost_preset,
                         **({"overrides": tuple(overrides)} if overrides else {})}
        for label, ctrl, ov in rows:
            for s in seeds:
                specs.append(RunSpec(label=label, controller=ctrl, seed=int(s), overrides=tuple(overrides) + tuple(ov),
                                     cost_preset=cost_preset, **common))
    return specs, fam_info


def run_study(kind: str, families=("stable", "paper"), seeds=(0,), workers: int = 1, progress: bool = True,
              store: RolloutStore | None = None, **kw) -> StudyResult:
    """Build a study's specs (:func:`build_specs`), run them (:func:`run_many`) and return the result.

    Parameters
    ----------
    kind : {'lifelong', 'hybrid'}
        Section IV-B (three tasks: LHL against no-LHL and the ablations) or Section IV-A (one task,
        L inner iterations).
    families : sequence of str
        Preset families to run (default ``('stable', 'paper')``); each is a set of rows, the method,
        its baseline and the context controllers, sharing the family's cost.
    seeds : sequence of int
        Seeds of every row (default ``(0,)``).
    workers : int
        Worker processes (default 1: in this process).
    progress : bool
        Show a progress bar on stderr (default True).
    store : RolloutStore, optional
        Keeps each finished rollout, and resumes from those already kept.
    **kw
        Passed to :func:`build_specs` (``plant``, ``steps``, ``suite``, ``backend``, ``L_values``, ...).

    Returns
    -------
    StudyResult
        The records, their specs, the families and the options.

    Raises
    ------
    RunInterrupted, RunIncomplete
        Ctrl-C, or a worker died; the exception's ``result`` is the finished part of the study
        (:func:`partial_result`).
    """
    specs, fam = build_specs(kind, list(families), list(seeds), **kw)
    options = {"seeds": list(seeds), **kw}
    try:
        records = run_many(specs, workers, progress, store=store)
    except (RunInterrupted, RunIncomplete) as exc:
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
