"""A study's run directory: metrics.json, report.md (and report.html), figures (PNG), the task-switch video.

Everything here reads the records; nothing reaches back into a controller.
"""
from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lhl_mujoco.analysis import figures
from lhl_mujoco.analysis.diagnostics import operating_point_summary, operating_points_markdown
from lhl_mujoco.analysis.markup import md_code, md_code_block, md_text
from lhl_mujoco.analysis.metrics import (
    claims_markdown,
    claims_table,
    convergence,
    record_metrics,
    seed_summary,
    steps_to_fraction_of_floor,
    steps_to_level,
    summarize,
)
from lhl_mujoco.analysis.rendering import default_camera, render_side_by_side, render_switch_clip
from lhl_mujoco.analysis.report_html import write_report_html
from lhl_mujoco.analysis.verdict import error_decimals, verdict
from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.errors import ConfigError, RenderError, ReportError
from lhl_mujoco.plants.arms import HoldingTorque, joint_ranges
from lhl_mujoco.plants.dynamics import gravity_torque
from lhl_mujoco.plants.linear import holding_control
from lhl_mujoco.plants.model import ARM_XML, is_paper_arm, joint_name, load_model
from lhl_mujoco.runs.record import jsonable
from lhl_mujoco.runs.rundir import RunDirectory, safe_stem
from lhl_mujoco.runs.studies import CONTEXT, StudyResult, recost, versions

__all__ = ["deviation_titles", "deviations_for", "deviation_matrix", "family_records", "feedforward_at_rest", "hybrid_convergence",
           "build_metrics", "seed_warning", "build_report", "write_run", "render_video", "VIDEO_QUALITY", "MIN_SEEDS"]

#: What report.md says in place of the figures of a run written with ``--no-figures``.
FIGURES_SKIPPED = ("No figures: this run was written with `--no-figures` (metrics, tables and records only); "
                   "the same command without it draws them")

#: The deviation catalogue: package data in a wheel (``lhl_mujoco/docs``), ``docs/`` in a checkout.
DEVIATIONS_PATH = next((p for p in (Path(__file__).resolve().parent.parent / "docs" / "deviations.md",
                                    Path(__file__).resolve().parent.parent.parent / "docs" / "deviations.md") if p.is_file()),
                       Path(__file__).resolve().parent.parent / "docs" / "deviations.md")


def deviation_titles() -> dict:
    """The catalogue's headings.

    Returns
    -------
    dict
        ``{"D4": ("D4. Critic hidden-layer law ...", anchor)}``; empty when the catalogue is missing.
    """
    if not DEVIATIONS_PATH.is_file():
        return {}
    out = {}
    for title, num in re.findall(r"^### (D(\d+)\. .+)$", DEVIATIONS_PATH.read_text(), re.M):
        anchor = re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")
        out[f"D{num}"] = (title.replace("\\*", "*"), anchor)
    return out


def deviations_for(cfg, plant: str = "mujoco", restart_clock: bool = True) -> list[str]:
    """The deviations (docs/deviations.md) in effect for one controller configuration.

    Parameters
    ----------
    cfg : ControllerConfig
        The configuration.
    plant : {'mujoco', 'analytic'}
        The engine the run used (default 'mujoco'; D28 applies to MuJoCo).
    restart_clock : bool
        Whether each task's clock restarted (D9; default True).

    Returns
    -------
    list of str
        Deviation ids ("D1", ...), in docs/deviations.md's order.
    """
    c, a = cfg.critic, cfg.actor
    ids = ["D1", "D2", "D3", "D6", "D8", "D21", "D23", "D24"]
    if restart_clock:
        ids.append("D9")
    if plant == "mujoco":
        ids.append("D28")
    if c.kind == "mlp" and c.hidden_law == "normalized":
        ids.append("D4")
    if a.kind == "mlp" and a.hidden_law == "normalized":
        ids.append("D5")
    if c.inner_td == "recompute" and c.law == "gradient":
        ids.append("D7")
    if "frozen" in (c.hidden_law if c.kind == "mlp" else "", a.hidden_law if a.kind == "mlp" else ""):
        ids.append("D10")
    if c.law == "gradient" and c.replay:
        ids += ["D11", "D22"]
    if c.kind == "quadratic":
        ids.append("D12")
    if c.law == "lspe":
        ids.append("D13")
    if c.ewc and c.kind == "mlp":
        ids.append("D14")
    if c.ewc and c.law == "lspe":
        ids.append("D26")
    if a.greedy == "implicit":
        ids.append("D15")
    if np.isfinite(a.error_clip):
        ids.append("D16")
    if a.learn_window or cfg.noise_per_task:
        ids.append("D17")
    if a.consolidation:
        ids.append("D18")
    if c.kind == "mlp" and c.hidden == (36,):
        ids.append("D19")
    if a.kind == "affine":
        ids.append("D20")
    if np.ndim(cfg.kp) or np.ndim(cfg.kd):  # per-joint gains: the inertia rule's
        ids.append("D29")
    if a.inputs == "rbf" or c.features == "quadratic+rbf":
        ids.append("D30")
    if cfg.switch_detect != "given" or a.rehearsal:
        ids.append("D31")
    if c.law == "lspe":
        ids.append("D32")
    if c.ee_block == "u0" or a.target == "greedy-at-zero-error":
        ids.append("D33")
    if a.target == "observed-drift" or a.average_from >= 0:
        ids.append("D34")
    if a.average_last > 0:
        ids.append("D35")
    if a.velocity_features:
        ids.append("D39")
    return sorted(set(ids), key=lambda d: int(d[1:]))
PAPER = {
    "task3_rms_reduction": "task-3 RMS tracking error -44 %",
    "task3_cost_reduction": "task-3 cost -31 %",
    "total_cost_reduction": "total cost -68 %",
}


def family_records(result: StudyResult, fam: str) -> dict:
    """{label: [records]} of one family, the context rows scored with the family's (Q, R).

    Parameters
    ----------
    result : StudyResult
    fam : str
        The family's name (a key of ``result.families``).

    Returns
    -------
    dict of str to list of Record
    """
    info = result.families[fam]
    cfg = get_preset(info["cost_preset"]).replace(**dict(info.get("overrides", ())))
    Q, R = np.diag(cfg.Q), np.diag(cfg.R)
    out = {}
    for r in result.records:
        if r.label in info["labels"]:
            spec_ctrl = r.meta.get("controller", "")
            out.setdefault(r.label, []).append(recost(r, Q, R) if spec_ctrl in CONTEXT else r)
    return out


HYBRID_PHASE = 1000  # steps of the critic-learning phase that the hybrid measure looks at

#: A learned feed-forward within this fraction of the gravity torque counts as right (issue 13's aim).
FF_TOLERANCE = 0.10


def feedforward_at_rest(result: StudyResult, groups: dict) -> dict:
    """The learners' feed-forward at rest against the torque that holds the arm there.

    The feed-forward is ``final_feedforward``: the actor's u_hat at X_a = 0 (e = 0, x_d = 0, the
    pose q = 0 at rest) after the run.  The reference is the gravity torque at q = 0: the paper
    arm's G(0), or MuJoCo's ``qfrc_bias`` at q = 0 for another model.

    Parameters
    ----------
    result : StudyResult
        The study (its specs name each label's model).
    groups : dict
        ``{label: [Record]}`` of one family (:func:`family_records`).

    Returns
    -------
    dict
        ``{label: {"n", "mean", "sd", "gravity", "relative_error", "n_within"}}`` for every label
        whose records carry a feed-forward (lists are per joint; ``relative_error`` is that of the
        mean, NaN on a joint with no gravity torque, and ``n_within`` counts the seeds within
        :data:`FF_TOLERANCE` on every joint that gravity acts on).
    """
    model_of = {s.label: s.model_path for s in result.specs}
    out = {}
    for lab, recs in groups.items():
        ffs = [r.meta.get("final_feedforward") for r in recs if r.diverged_at is None]
        ffs = np.array([f for f in ffs if f is not None], dtype=float)
        if ffs.size == 0:
            continue
        path = model_of.get(lab, "")
        if path and not is_paper_arm(path):
            mj = load_model(path)
            g = holding_control(mj, np.zeros(ffs.shape[1]))
            joints = [joint_name(mj, j) for j in range(mj.njnt)]
        else:
            g = gravity_torque(np.zeros(2))
            joints = ["shoulder", "elbow"]
        if g.shape != ffs.shape[1:]:
            continue
        held = np.abs(g) > 1e-9 * max(1.0, float(np.abs(g).max()))  # a joint no gravity acts on has no relative error
        rel = (ffs.mean(0) - g) / np.where(held, np.abs(g), np.nan)
        within = np.all((np.abs(ffs - g) <= FF_TOLERANCE * np.abs(g)) | ~held, axis=1)
        out[lab] = {"n": int(len(ffs)), "mean": ffs.mean(0).tolist(),
                    "sd": (ffs.std(0, ddof=1) if len(ffs) > 1 else np.zeros(g.shape)).tolist(),
                    "gravity": g.tolist(), "relative_error": rel.tolist(), "n_within": int(within.sum()), "joints": joints}
    return out


def hybrid_convergence(groups: dict, baseline: str, factor: float = 1.5, window: int = 100, phase: int = HYBRID_PHASE) -> dict:
    """Steps for the |TDE| moving RMS to reach (and stay below) ``factor`` x the baseline's own
    floor, per seed, for every variant -- the "given TDE level" of the hybrid claim.

    Only the first ``phase`` steps count: there the policy is still u0 plus probing noise (the
    `stable` actor starts learning at step 1000), so the TD error measures how fast the critic
    converges, not when the noise is switched off.

    Parameters
    ----------
    groups : dict of str to list of Record
        The family's records by label (:func:`family_records`).
    baseline : str
        The label whose floor sets the level.
    factor : float
        The multiple of the baseline's floor that counts as converged (default 1.5).
    window : int
        Steps of the moving RMS (default 100 = 1 s).
    phase : int
        The first steps that count (default ``HYBRID_PHASE`` = 1000).

    Returns
    -------
    dict
        JSON-able, per label: ``steps_to_baseline_level`` and ``steps_to_own_floor`` (summaries
        over seeds), ``per_seed``, and ``faster_than_baseline`` (seeds that reached the level sooner).
    """
    out = {}
    base = {r.seed: r for r in groups.get(baseline, [])}
    for label, recs in groups.items():
        steps, own = [], []
        for r in recs:
            if r.td is None or not np.any(np.isfinite(r.td)):
                continue
            b = base.get(r.seed)
            if b is None or b.td is None:
                continue
            td, btd = r.td[:phase], b.td[:phase]
            bf = convergence(btd, factor=factor, window=window)["floor"] if np.any(np.isfinite(btd)) else None
            level = None if bf is None else factor * bf
            steps.append(steps_to_level(td, level, window=window) if level else None)
            own.append(steps_to_fraction_of_floor(td, factor, window, stay=True))
        if steps:
            out[label] = {"steps_to_baseline_level": summarize(steps), "steps_to_own_floor": summarize(own), "per_seed": steps}
    b = out.get(baseline, {}).get("per_seed")
    for label, c in out.items():  # paired: seeds on which the variant reached the level sooner than the baseline
        if b is not None and label != baseline:
            pairs = [(v, w) for v, w in zip(c["per_seed"], b) if w is not None]
            c["faster_than_baseline"] = {"n": len(pairs), "n_faster": sum(1 for v, w in pairs if v is not None and v < w)}
    return jsonable(out)


def _rests_at_zero(spec) -> bool:
    """Whether the feed-forward at rest at q = 0 means something for this spec: some task is centred at
    q = 0 (the paper's schedule, a sinusoid with zero offset, a setpoint at 0) and q = 0 lies inside
    every joint's range.  A suite's tasks, and the arm tool's, circle other points."""
    if spec.suite:
        return False
    if spec.tasks:
        centres = [t.get("offset", t.get("position")) for t in spec.tasks]
        if not any(c is not None and not np.any(c) for c in centres):
            return False
    if spec.model_path and not is_paper_arm(spec.model_path):
        lo, hi = joint_ranges(load_model(spec.model_path))
        return bool(np.all((lo <= 0) & (hi >= 0)))
    return True


def build_metrics(result: StudyResult, command: str = "") -> dict:
    """metrics.json of a study: its options, versions, configurations, per-run metrics and, per
    family, the seed statistics and the paper's claims (paired by seed).

    Parameters
    ----------
    result : StudyResult
    command : str
        The command line that ran the study (recorded as given).

    Returns
    -------
    dict
        JSON-able.
    """
    configs = {}
    for s in result.specs:
        if s.controller not in CONTEXT and s.label not in configs:
            configs[s.label] = s.config().to_dict()
    summary = {}
    for fam, info in result.families.items():
        groups = family_records(result, fam)
        entry = {"method": info["method"], "baseline": info["baseline"], "cost_preset": info["cost_preset"],
                 "per_controller": seed_summary(groups)}
        n_tasks = max(len(r.task_bounds) for recs in groups.values() for r in recs)
        if result.kind in ("lifelong", "scenario") and info["method"] != info["baseline"] and n_tasks >= 3:
            entry["claims"] = claims_table(groups, info["method"], info["baseline"])
            if "stable" in fam:
                entry["ablation_claims"] = {lab: claims_table(groups, lab, info["baseline"])
                                            for lab in info["labels"] if lab not in (info["method"], info["baseline"])
                                            and groups.get(lab) and groups[lab][0].meta.get("controller") not in CONTEXT}
        if result.kind == "hybrid":
            entry["convergence"] = hybrid_convergence(groups, info["baseline"])
        if all(_rests_at_zero(s) for s in result.specs if s.label in info["labels"]):  # not on a suite's or the arm tool's tasks
            entry["feedforward_at_rest"] = feedforward_at_rest(result, groups)
        ops = operating_point_summary(groups)  # RunSpec(diagnose_every=...): the issue-17 diagnostic
        if ops:
            entry["operating_points"] = ops
        summary[fam] = entry
    runs = []
    for r in result.records:
        m = record_metrics(r)
        m.update({"controller": r.meta.get("controller"), "divergence_reason": r.meta.get("divergence_reason"),
                  "final_feedforward": r.meta.get("final_feedforward"), "wall_s": r.meta.get("wall_s"),
                  "actuator_clipped_samples": r.meta.get("actuator_clipped_samples", 0), "backend": r.meta.get("backend"),
                  "mujoco_warnings": r.meta.get("mujoco_warnings")})
        diag = r.meta.get("diagnostics")
        if diag:  # per task at its end: the critic's and the true greedy gain, feed-forward vs holding torque, clipping
            m["operating_points"] = diag["operating_points"]
            m["operating_point_details"] = diag.get("details")
        runs.append(m)
    options = dict(result.options)
    ran = sorted({r.meta.get("backend") for r in result.records if r.meta.get("controller") not in CONTEXT} - {None})
    if ran:  # the backend that ran the learning controllers (the context rows are plain numpy)
        options["backend"] = ran[0] if len(ran) == 1 else ran
        if len(ran) == 1 and command:
            command = re.sub(r"--backend \S+", f"--backend {ran[0]}", command)
    return jsonable({"study": result.kind, "command": command, "versions": versions(), "options": options,
                     "seeds": sorted({s.seed for s in result.specs}), "configs": configs, "runs": runs, "summary": summary})


def _faster(c) -> str:
    fb = c.get("faster_than_baseline")
    return f"{fb['n_faster']}/{fb['n']}" if fb else ""


def _pm(s, spec=".3f"):
    """``mean ± sd (n = N)``: every spread in the report says how many seeds it is over; ``spec``
    None: an error's, two significant digits at least (:func:`~lhl_mujoco.analysis.verdict.error_decimals`)."""
    if not s or s.get("mean") is None:
        return "n/a"
    spec = f".{error_decimals(s['mean'])}f" if spec is None else spec
    return f"{s['mean']:{spec}} ± {s['sd']:{spec}} (n = {s['n']})"


#: Fewer seeds than this and a mean ± sd says nothing about the spread.
MIN_SEEDS = 3


def seed_warning(n_seeds: int) -> str | None:
    """The warning a report (and the CLI) prints when a study has fewer than :data:`MIN_SEEDS` seeds.

    Parameters
    ----------
    n_seeds : int
        The seeds of the study.

    Returns
    -------
    str or None
        None with enough seeds.
    """
    if n_seeds >= MIN_SEEDS:
        return None
    return (f"Only {n_seeds} seed{'s' if n_seeds != 1 else ''}: every ± below is over n = {n_seeds}, which says nothing about the "
            f"spread between seeds, and one seed can point either way. Run with --seeds 5 or more before reading a comparison.")


def _probe_labels(info: dict, groups: dict) -> list:
    """The rows of the probe figures: the method, its hybrid-only variant (the fair test of
    consolidation), the no-LHL baseline, and the context rows; only those with probes."""
    method = info["method"]
    want = [method, f"{method}-hybrid-only", info["baseline"]]
    want += [lab for lab in info["labels"] if groups.get(lab) and groups[lab][0].meta.get("controller") in CONTEXT]
    return [lab for lab in dict.fromkeys(want) if any(r.probes is not None for r in groups.get(lab, []))]


class _Sections:
    """Runs each part of the report on its own: a part that raises becomes a note in the report that
    names it and the error, and is listed in ``failed``, while every other part is still written."""

    def __init__(self):
        self.failed = []

    def __call__(self, name: str, build) -> list:
        try:
            return list(build())
        except Exception as exc:  # a bug in one table must not cost the run its report
            why = f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
            self.failed.append((name, why))
            return [f"> **{name} could not be written** ({why}); this is a bug in lhl-mujoco. The rest of the report, "
                    "metrics.json and the records are complete.", ""]


class _Named:
    """A :class:`_Sections` guard whose part names get ``suffix``."""

    def __init__(self, guard, suffix: str):
        self.guard, self.suffix = guard, suffix

    def __call__(self, name, build):
        return self.guard(name + self.suffix, build)


def build_report(result: StudyResult, metrics: dict, figs: list, video: str | None, *, failed: list | None = None,
                 figures_skipped: bool = False, continual: dict | None = None) -> str:
    """report.md's text.  ``failed``: a list the names of the parts that could not be built (and
    the figures that were not drawn, given as ``(name, error)`` beforehand) are appended to; each
    is a note in the report in place of the part.

    Parameters
    ----------
    result : StudyResult
    metrics : dict
        What :func:`build_metrics` returned.
    figs : list of path-like
        The figures drawn.
    video : str or None
        The task-switch video's file name, or None (the report links its files by name, relative to report.md).
    failed : list, optional
        Collects the parts that could not be built.
    figures_skipped : bool
        The run was written without figures (``--no-figures``): the report says so where they would be.
    continual : dict, optional
        continual.json's content (a suite study's continual-learning measures): the verdict then says
        them in words (:func:`lhl_mujoco.analysis.verdict.suite_verdict`).

    Returns
    -------
    str
        Markdown.
    """
    guard = _Sections()
    if failed:
        guard.failed += [f for f in failed]
    text = _build_report(result, metrics, figs, video, guard, figures_skipped, continual)
    if failed is not None:
        failed[:] = guard.failed
    return text


def _build_report(result: StudyResult, metrics: dict, figs: list, video: str | None, guard, figures_skipped: bool = False,
                  continual: dict | None = None) -> str:
    opts = result.options
    seeds = metrics["seeds"]
    v = metrics["versions"]
    L = [f"# LHL-OAT on the MuJoCo arm: {result.kind} study", ""]
    warn = seed_warning(len(seeds))
    if warn:
        L += [f"> **Warning.** {warn}", ""]
    if opts.get("interrupted"):
        L += [f"> **Incomplete run.** Interrupted: {opts.get('n_finished')} of {opts.get('n_planned')} rollouts finished; "
              "only those are reported here (see INCOMPLETE).", ""]
    found = verdict(metrics, continual)
    if found:
        L += ["## Verdict", ""] + [f"- {line}" for line in found] + [""]
    if metrics.get("command"):
        L += ["Reproduce with:", "", *md_code_block(metrics["command"]), ""]
    L += [f"Plant `{opts.get('plant', 'mujoco')}`, controller step `{opts.get('backend', 'numba')}`, seeds {seeds}, lhl_mujoco {v['lhl_mujoco']}, mujoco {v['mujoco']}.",
          "Every known departure from the paper is listed in deviations.md (in this directory); the ones in effect for each controller are marked at the end.", ""]
    if result.kind == "lifelong":
        clock = "restarted at each task's onset" if opts.get("restart_clock", True) else "global, as printed"
        L += [f"Reference clock: **{clock}**. As printed, eq (41) uses the global time, so by k = 3000 the reference has "
              "decayed below 1e-3 and tasks 2 and 3 would be regulation to zero; restarting the clock gives three distinct "
              "tasks at the cost of a reference jump at each switch (D9).", ""]
    for fam, entry in metrics["summary"].items():
        L += [f"## Preset family {md_code(fam)} (cost of preset {md_code(entry['cost_preset'])})", ""]
        L += _family_tables(entry, _Named(guard, f" of family {fam}"))
    L += guard("the divergence reports", lambda: _divergence_lines(metrics))
    if figures_skipped:
        L += ["## Figures", "", f"{FIGURES_SKIPPED}.", ""]
    if figs or guard.failed:
        L += ["## Figures", ""]
        for f in figs:
            cap = next((c for k, c in {**figures.CAPTIONS, **figures.DIAGNOSTIC_CAPTIONS}.items() if Path(f).stem.endswith(k)), None)
            # italic; an asterisk of the caption's own text (du*/de_q) escaped so that it does not end the italics
            L += [f"![{Path(f).stem}]({Path(f).name})"] + ([f"*{cap.replace('*', chr(92) + '*')}*", ""] if cap else [])
        for name, why in guard.failed:
            if name.startswith("figure "):
                L += [f"> **{name} could not be drawn** ({why}); this is a bug in lhl-mujoco.", ""]
        L.append("")
    if video:
        L += ["## Video", "", f"[{Path(video).name}]({Path(video).name}): the MuJoCo arm with a translucent ghost of the "
              "reference pose, method and baseline side by side, a few seconds around each task switch.", ""]
    L += guard("the deviation matrix", lambda: deviation_matrix(metrics["configs"], opts.get("plant", "mujoco"), opts.get("restart_clock", True)))
    L += ["## Configurations", "", "Every learning controller's configuration is printed in full in `metrics.json` (`configs`)."]
    return "\n".join(L) + "\n"


def _divergence_lines(metrics: dict) -> list:
    L = []
    div = [r for r in metrics["runs"] if r.get("diverged_at") is not None]
    if div:
        L += ["## Divergence reports", "", "| controller | seed | step | reason |", "|---|---|---|---|"]
        for r in div:
            L.append(f"| {md_text(r['label'])} | {r['seed']} | {r['diverged_at']} | {md_text(r.get('divergence_reason') or '')} |")
        L.append("")
    warned = [r for r in metrics["runs"] if r.get("mujoco_warnings")]
    if warned:
        L += ["## MuJoCo warnings", "",
              "MuJoCo warned during these rollouts (kept here, not in `MUJOCO_LOG.TXT`; `metrics.json` keeps the first five "
              "messages of each):", "", "| controller | seed | warnings | the first |", "|---|---|---|---|"]
        for r in warned:
            w = r["mujoco_warnings"]
            L.append(f"| {md_text(r['label'])} | {r['seed']} | {w['count']} | {md_text(w['first'][0] if w['first'] else '')} |")
        L.append("")
    return L


def _claims_lines(entry: dict) -> list:
    if "claims" not in entry:
        return []
    return [f"### The paper's claims: {md_code(entry['method'])} vs {md_code(entry['baseline'])}", "",
            claims_markdown(entry["claims"]), "",
            "Percent reduction = 100 (baseline - method) / baseline per seed; positive means the method is lower. "
            "Pairs where either side diverged are excluded (and counted).", ""]


def _ablation_lines(entry: dict) -> list:
    if not entry.get("ablation_claims"):
        return []
    L = ["### Ablation against the same baseline", "",
         "| variant | task-3 RMS reduction (%) | task-3 cost reduction (%) | total cost reduction (%) | seeds improved (task-3 RMS) |", "|---|---|---|---|---|"]
    for lab, t in entry["ablation_claims"].items():
        c = t["claims"]
        L.append(f"| {md_text(lab)} | {_pm(c['task3_rms_reduction'], '.1f')} | {_pm(c['task3_cost_reduction'], '.1f')} | "
                 f"{_pm(c['total_cost_reduction'], '.1f')} | {c['task3_rms_reduction']['n_improved']}/{c['task3_rms_reduction']['n']} |")
    return L + [""]


def _convergence_lines(entry: dict) -> list:
    if "convergence" not in entry:
        return []
    L = ["### Hybrid learning: convergence of the TD error", "",
         f"Over the first {HYBRID_PHASE} steps (critic learning under u0 and probing noise): steps until the moving RMS "
         f"(100 steps) of |E_TD| falls and stays below 1.5x the floor of `{entry['baseline']}` (same seed; floor = median of "
         "the moving RMS over the last fifth of the phase), and until it falls and stays below 1.5x its own floor. "
         "A missing value means the level was not reached (and kept) within the phase.", "",
         "| variant | steps to baseline's level | steps to own floor | seeds faster than baseline |", "|---|---|---|---|"]
    for lab, c in entry["convergence"].items():
        L.append(f"| {md_text(lab)} | {_pm(c['steps_to_baseline_level'], '.0f')} | "
                 f"{_pm(c['steps_to_own_floor'], '.0f')} | {_faster(c)} |")
    return L + [""]


def _per_task_lines(entry: dict) -> list:
    L = ["### Per task (mean ± sd over seeds)", "",
         "| controller | task | RMS ‖e‖ | noise-free tail RMS (last 1000) | cost | diverged |", "|---|---|---|---|---|---|"]
    for lab, s in entry["per_controller"].items():
        for t in s["tasks"]:
            L.append(f"| {md_text(lab)} | {t['task'] + 1} | {_pm(t['rms_error'], None)} | {_pm(t['final_rms_error'], None)} | {_pm(t['cost'], '.1f')} | {t['n_diverged']}/{s['n_records']} |")
        L.append(f"| {md_text(lab)} | all | {_pm(s['total']['rms_error'], None)} | | {_pm(s['total']['cost'], '.1f')} | {s['total']['n_diverged']}/{s['n_records']} |")
    return L + [""]


def _relative(v) -> str:
    """A relative error in percent, or n/a (a joint with no gravity torque: NaN, null in metrics.json)."""
    return "n/a" if v is None or not np.isfinite(v) else f"{100 * v:+.1f} %"


def _feedforward_lines(entry: dict) -> list:
    ffr = entry.get("feedforward_at_rest")
    if not ffr:
        return []
    L = ["### Learned feed-forward at rest", "",
         "The actor's u_hat at e = 0, x_d = 0 after the run, against the torque that holds the arm at q = 0 "
         f"(gravity). Error of the mean over seeds (n/a on a joint gravity does not act on); seeds within {FF_TOLERANCE:.0%} "
         "of gravity on every joint it acts on.", ""]
    if max(len(f["mean"]) for f in ffr.values()) <= 3:  # one row per controller, the joints side by side
        L += ["| controller | n | u_hat per joint (N m), mean ± sd | gravity (N m) | error of the mean | seeds within |",
              "|---|---|---|---|---|---|"]
        for lab, f in ffr.items():
            ff = " / ".join(f"{m:.1f} ± {d:.1f}" for m, d in zip(f["mean"], f["sd"]))
            g = " / ".join(f"{v:.1f}" for v in f["gravity"])
            rel = " / ".join(_relative(v) for v in f["relative_error"])
            L.append(f"| {md_text(lab)} | {f['n']} | {ff} | {g} | {rel} | {f['n_within']}/{f['n']} |")
    else:  # many joints: one row per joint
        L += ["| controller | joint | u_hat (N m), mean ± sd | gravity (N m) | error of the mean | seeds within (all joints) |",
              "|---|---|---|---|---|---|"]
        for lab, f in ffr.items():
            names = f.get("joints") or [str(j + 1) for j in range(len(f["mean"]))]
            for j, (name, m, d, g, rel) in enumerate(zip(names, f["mean"], f["sd"], f["gravity"], f["relative_error"])):
                within = f"{f['n_within']}/{f['n']}" if j == 0 else ""
                L.append(f"| {md_text(lab) if j == 0 else ''} | {md_text(name)} | {m:.2f} ± {d:.2f} | {g:.2f} | {_relative(rel)} | {within} |")
    return L + [""]


def _operating_points_lines(entry: dict) -> list:
    if not entry.get("operating_points"):
        return []
    return ["### Is the critic right? The greedy gain and the feed-forward at each operating point", "",
            "At each task's operating point, over the last quarter of the actor's learning window: the diagonal of the "
            "greedy gain du\\*/de_q that the critic implies at the visited states (the actor's target moves by this much "
            "per rad of position error) against the one the true value of the frozen policy implies (the closed loop "
            "linearised there by MuJoCo, discrete Lyapunov; runs/diagnostics.py). **A critic gain of the sign "
            "opposite to the true one is wrong: the target grows with the error the actor's own overshoot causes (on "
            "the paper arm the true gains are negative, so a positive critic gain is the runaway).** Then the learned "
            "feed-forward at the task's end against the torque that holds the arm there, and the fraction of the "
            "actor's steps at the clip of u~ (a target that ramps, or one too noisy for the clip), and the climb: the "
            "frozen task error at the window's end above its lowest probe inside the window (0: it does not climb back).", "",
            operating_points_markdown(entry["operating_points"]), ""]


def _family_tables(entry: dict, guard) -> list:
    L = []
    for name, lines in (("the claims table", _claims_lines), ("the ablation table", _ablation_lines),
                        ("the convergence table", _convergence_lines), ("the per-task table", _per_task_lines),
                        ("the operating-point table", _operating_points_lines),
                        ("the feed-forward table", _feedforward_lines)):
        L += guard(name, lambda lines=lines: lines(entry))
    return L


def deviation_matrix(configs: dict, plant: str = "mujoco", restart_clock: bool = True) -> list[str]:
    """The report's deviation section: one row per deviation in effect, one column per controller.

    Links point at ``deviations.md`` in the run directory itself (:func:`write_run` copies the
    catalogue there), so a run directory stays readable when it is moved or shared.

    Parameters
    ----------
    configs : dict
        ``{label: ControllerConfig.to_dict()}`` of the learning controllers.
    plant, restart_clock
        The run options that decide D28 and D9.

    Returns
    -------
    list of str
        Markdown lines (empty when the catalogue is missing).
    """
    titles = deviation_titles()
    if not titles or not configs:
        return []
    labels = list(configs)
    used = {lab: set(deviations_for(ControllerConfig.from_dict(c), plant, restart_clock)) for lab, c in configs.items()}
    ids = sorted(set().union(*used.values()) & set(titles), key=lambda d: int(d[1:]))
    L = ["## Deviations from the paper in effect", "",
         "Each row is a departure from the paper as printed (`deviations.md` in this directory gives the reason and the "
         "numbers); a mark means the controller runs with it.", "",
         "| deviation | " + " | ".join(md_code(lab) for lab in labels) + " |",
         "|---|" + "---|" * len(labels)]
    for d in ids:
        L.append(f"| [{titles[d][0]}](deviations.md#{titles[d][1]}) | " + " | ".join("✓" if d in used[lab] else "" for lab in labels) + " |")
    return L + [""]


def write_run(result: StudyResult, out, video: bool = True, command: str = "", video_quality: str = "draft", *,
              overwrite: bool = False, incomplete: str = "", figure_workers: int | None = None, draw_figures: bool = True,
              continual: dict | None = None) -> dict:
    """Write a study's run directory: metrics.json, figures, records, report.md, then the video.

    The directory is all or nothing (:mod:`lhl_mujoco.runs.rundir`): every file is renamed into
    place when complete, ``manifest.json`` (files, hashes, command, versions) is written last,
    and until then ``INCOMPLETE`` says why the directory does not hold a whole run.  The report
    and metrics come before the video, so a failed or interrupted video costs only the video.

    Parameters
    ----------
    result : StudyResult
        The finished study.
    out : str, os.PathLike or RunDirectory
        The run directory; a path is opened (and checked) here, a :class:`RunDirectory` opened
        before the computation is used as it is.
    video : bool
        Render the task-switch video.
    command : str
        The command line, recorded in metrics.json, the report and the manifest.
    video_quality : {'draft', 'full'}
        See :data:`VIDEO_QUALITY`.
    overwrite : bool
        When ``out`` is a path: replace a non-empty directory's old run.
    figure_workers : int, optional
        Processes that draw the figures (default: 2 where the machine has them).
    draw_figures : bool
        Draw the figures (PNG; default).  False (``--no-figures``): metrics.json, the tables, the
        records, report.md and report.html only, the report saying that the figures were skipped.
    continual : dict, optional
        continual.json's content, for the verdict's words on a suite (:func:`build_report`).
    incomplete : str
        Non-empty: the run did not finish (e.g. interrupted); the directory is written as an
        incomplete run with this reason (``INCOMPLETE`` stays, the manifest says so).

    Returns
    -------
    dict
        The metrics written to metrics.json.
    """
    rd = out if isinstance(out, RunDirectory) else RunDirectory.open(out, overwrite=overwrite)
    figure_workers = min(2, os.cpu_count() or 1) if figure_workers is None else int(figure_workers)
    out = rd.path
    with rd:
        failed = []  # (part, error) of every figure or table that could not be written
        first = min(s.seed for s in result.specs)
        try:
            metrics = build_metrics(result, command)
        except Exception as exc:  # nothing can be scored: keep every record, say why, and stop
            for r in result.records:
                r.save_npz(rd.file(f"records/{safe_stem(r.label)}_seed{r.seed}.npz"))
            why = f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
            rd.finish(command=command, versions=versions(), complete=False,
                      reason=f"metrics.json could not be computed ({why}); every record is in records/")
            raise ReportError(f"metrics.json could not be computed ({why}); every record is kept in {out}/records (see INCOMPLETE)") from exc
        rd.write_json("metrics.json", jsonable(metrics))
        jobs = []  # every figure of the run, drawn together (in parallel) below
        models = {s.model_path for s in result.specs}
        model = next(iter(models)) if len(models) == 1 else None
        # the true gravity line: the paper arm's G(q), another arm's holding torque from MuJoCo
        gravity = True if not model or is_paper_arm(model) else HoldingTorque(model)
        for fam, info in result.families.items():
            groups = family_records(result, fam)
            one_seed = [recs[[r.seed for r in recs].index(first)] for lab, recs in groups.items() if first in [r.seed for r in recs]]
            stem = safe_stem(fam)
            for r in one_seed:
                r.save_npz(rd.file(f"records/{stem}_{safe_stem(r.label)}_seed{r.seed}.npz"))
            if not draw_figures:
                continue
            try:
                jobs += _figure_jobs(result, rd, fam, info, groups, one_seed, metrics, gravity, first)
            except Exception as exc:
                failed.append((f"figures of family {fam}", f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"))
        figs = []
        for f in figures.draw([(functools.partial(_draw_guarded, fn), args, kw) for fn, args, kw in jobs], workers=figure_workers):
            if isinstance(f, _FigureFailed):
                failed.append((f"figure {f.name}", f.why))
            else:
                figs.append(str(f))
        if DEVIATIONS_PATH.is_file():
            rd.write_text("deviations.md", DEVIATIONS_PATH.read_text())
        md = build_report(result, metrics, figs, None, failed=failed, figures_skipped=not draw_figures, continual=continual)
        rd.write_text("report.md", md)
        _write_html(rd, md, failed)  # the same report as one self-contained page (figures embedded)
        if video:
            rd.mark_incomplete("the video is being rendered; report.md and metrics.json are complete")
            try:
                vid = render_video(result, out, video_quality)
            except (KeyboardInterrupt, RuntimeError) as exc:
                # Ctrl-C reaches ffmpeg too, and mediapy then reports a broken pipe as RuntimeError:
                # either way everything but the video is written, and the directory says so
                why = "interrupted (Ctrl-C)" if isinstance(exc, KeyboardInterrupt) or "ffmpeg" in str(exc).lower() else f"failed: {exc}"
                rd.finish(command=command, versions=versions(), complete=False,
                          reason=f"the video {why}; report.md, metrics.json and the figures are complete")
                if isinstance(exc, KeyboardInterrupt) or why.startswith("interrupted"):
                    raise KeyboardInterrupt from exc
                raise RenderError(f"the task-switch video failed ({exc}); everything else is in {out}; rerun with --no-video") from exc
            md = build_report(result, metrics, figs, vid, failed=failed, figures_skipped=not draw_figures, continual=continual)
            rd.write_text("report.md", md)
            _write_html(rd, md, failed)
        if failed:
            parts = "; ".join(f"{name} ({why})" for name, why in failed)
            rd.finish(command=command, versions=versions(), complete=False,
                      reason=(incomplete + "; " if incomplete else "") + f"the report is missing {parts}; everything else is complete")
            raise ReportError(f"the report could not include {parts}; everything else (metrics.json, records, the other figures "
                              f"and tables) is in {out} (see INCOMPLETE)")
        rd.finish(command=command, versions=versions(), complete=not incomplete, reason=incomplete)
    return metrics


@dataclass(frozen=True)
class _FigureFailed:
    name: str
    why: str


def _draw_guarded(fn, *args, **kwargs):
    """Draw one figure; a figure that raises is returned as :class:`_FigureFailed` (its file name
    and the error), so the other figures and the report are still written."""
    try:
        return fn(*args, **kwargs)
    except Exception as exc:  # a bug in one figure must not cost the run its report
        name = Path(args[1]).name if len(args) > 1 and isinstance(args[1], (str, os.PathLike)) else fn.__name__
        return _FigureFailed(name, f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}")


def _write_html(rd, md: str, failed: list) -> None:
    try:
        write_report_html(rd, md)
    except Exception as exc:  # report.md is written; the page is a view of it
        failed.append(("report.html", f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"))


def _figure_jobs(result, rd, fam, info, groups, one_seed, metrics, gravity, first) -> list:
    """The figure jobs of one family: the method's and baseline's figures, the ablation, the probes, the seed bars."""
    out = rd.path
    learners = [r for r in one_seed if r.meta.get("controller") not in CONTEXT]
    ctx = [r for r in one_seed if r.meta.get("controller") in CONTEXT]
    main = [r for r in learners if r.label in (info["method"], info["baseline"])] + ctx
    stem = safe_stem(fam)
    jobs = figures.plan_all(main, out, prefix=f"{stem}_", configs=metrics["configs"], gravity=gravity,
                            subtitle=f"family {fam}, seed {first}")
    if len(learners) > 2:  # the ablation: every learning variant's tracking error and feed-forward
        sub = {"subtitle": f"ablation of {fam}, seed {first}"}
        jobs.append((figures.plot_errors, (learners, rd.file(f"{stem}_ablation_errors.png")), sub))
        if any(r.has_trace("feedforward") for r in learners):
            jobs.append((figures.plot_feedforward, (learners, rd.file(f"{stem}_ablation_feedforward.png")), {**sub, "gravity": gravity}))
    allrecs = [r for recs in groups.values() for r in recs]
    probe_labels = _probe_labels(info, groups)
    if probe_labels:  # the continual-learning probes (RunSpec.probe_every), every seed
        probed = [r for lab in probe_labels for r in groups[lab]]
        sub = {"subtitle": f"family {fam}"}
        jobs.append((figures.plot_forgetting, (probed, rd.file(f"{stem}_forgetting.png")), sub))
        if any(r.probes.ff_steps.size for r in probed if r.meta.get("controller") not in CONTEXT):
            jobs.append((figures.plot_workspace_feedforward, (probed, rd.file(f"{stem}_workspace_feedforward.png")), sub))
    # the method, its hybrid-only and no-LHL rows, and the same learner without D33 where the family has it
    diagnosed = [r for lab in dict.fromkeys([info["method"], f"{info['method']}-hybrid-only", info["baseline"],
                                            f"{info['method']}-paper-learner"])
                 for r in groups.get(lab, []) if (r.meta.get("diagnostics") or {}).get("samples")]
    if diagnosed:  # RunSpec(diagnose_every=...): the critic's greedy gain over training, every seed
        jobs.append((figures.plot_greedy_gain, (diagnosed, rd.file(f"{stem}_greedy_gain.png")), {"subtitle": f"family {fam}"}))
    if len({r.seed for r in allrecs}) > 1:
        jobs.append((figures.plot_seed_bars, (seed_summary(groups), rd.file(f"{stem}_seed_bars.png")), {"subtitle": f"family {fam}"}))
    return jobs


#: Video settings: ``draft`` (the default: no shadows or reflections, 360x270 per panel, every
#: third sample) keeps the video a small share of a study's wall time; ``full`` is the old look.
VIDEO_QUALITY = {
    "draft": dict(stride=3, width=360, height=270, fast=True),
    "full": dict(stride=2, width=480, height=360, fast=False),
}
GHOST_LEGEND = "green ghost: the reference pose x_d"


def render_video(result: StudyResult, out: Path, quality: str = "draft"):
    """The method beside its baseline around each task switch, for the first family and seed.

    Parameters
    ----------
    result : StudyResult
        The study.
    out : pathlib.Path
        The run directory.
    quality : {'draft', 'full'}
        See :data:`VIDEO_QUALITY`.

    Returns
    -------
    str or None
        The video's path, or None when neither controller was run.
    """
    if quality not in VIDEO_QUALITY:
        raise ConfigError(f"video quality must be one of {sorted(VIDEO_QUALITY)}, got {quality!r}")
    opts = VIDEO_QUALITY[quality]
    fam, info = next(iter(result.families.items()))
    first = min(s.seed for s in result.specs)
    pick = {r.label: r for r in result.records if r.seed == first}
    panels = []
    roles = (("LHL", info["method"]), ("no-LHL", info["baseline"])) if result.kind == "lifelong" else ((None, info["method"]), (None, info["baseline"]))
    for role, lab in dict.fromkeys(roles):
        r = pick.get(lab)
        if r is not None:
            n = r.valid_steps + 1
            panels.append((f"{role} ({lab})" if role and info["method"] != info["baseline"] else lab, r.x[:n], r.xd[:n]))
    if not panels:
        return None
    n = min(len(p[1]) for p in panels)
    panels = [(lab, s[:n], ref[:n]) for lab, s, ref in panels]
    switches = [k for k in pick[info["method"]].switch_steps if k < n]
    path = out / f"{result.kind}_switches.mp4"
    model = load_model(next((s.model_path for s in result.specs if s.model_path), "") or ARM_XML)
    # the model's front camera (the packaged arms), else a camera that frames the whole arm over the clip
    camera = default_camera(model, np.vstack([q for _, s, ref in panels for q in (s, ref)]))
    if switches:
        render_switch_clip(path, panels, switches, before_s=3, after_s=3, legend=GHOST_LEGEND, model_path=model, camera=camera, **opts)
    else:
        render_side_by_side(path, panels, steps=np.arange(0, min(n, 600), opts["stride"]), legend=GHOST_LEGEND, model_path=model,
                            camera=camera, **opts)
    return str(path)
