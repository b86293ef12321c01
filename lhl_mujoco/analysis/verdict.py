"""The verdict: what a study found, in plain sentences, with n, mean ± sd and the seeds improved.

report.md opens with it and the terminal summary prints it.  It reads only ``metrics.json``'s
content (the dict :func:`lhl_mujoco.analysis.report.build_metrics` returns), so a stored run's
verdict can be rebuilt from its metrics.  Every comparison is paired seed by seed (the same plant,
seed, noise and hyperparameters, differing in the feature named), and tracking is judged by the
noise-free tail (the last steps of each task, after the probing noise) as well as by the task RMS.
"""
from __future__ import annotations

import math

from lhl_mujoco.analysis.continual import AIM_NEW_COST, AIM_REVISIT, AIM_SEEDS, HOLDS_WHAT_MOVES, aim_cell, aim_shortfall, is_context_label
from lhl_mujoco.analysis.markup import md_code, md_text
from lhl_mujoco.analysis.metrics import PAPER_CLAIMS

__all__ = ["verdict", "paired_reduction", "suite_verdict", "CLEAR_FRACTION"]

#: A comparison is called clear when the method is better on at least this fraction of the seeds.
CLEAR_FRACTION = 0.8

_CLAIM_WORDS = (("task3_rms_reduction", "task-3 RMS"), ("task3_cost_reduction", "task-3 cost"),
                ("total_cost_reduction", "total cost"))


def _values(summary: dict, label: str, task: int | None, key: str) -> dict[int, float]:
    """{seed: value} of one controller's ``key`` in task segment ``task`` (None: the whole run)."""
    s = summary.get(label)
    if not s:
        return {}
    if task is None:
        entry = s["total"]
    elif task < len(s["tasks"]):
        entry = s["tasks"][task]
    else:
        return {}
    vals = entry.get(key, {}).get("values") or []
    return {int(seed): float(v) for seed, v in zip(s["seeds"], vals) if v is not None and math.isfinite(v)}


def paired_reduction(summary: dict, method: str, baseline: str, task: int | None, key: str = "rms_error") -> dict | None:
    """The percent reduction 100 (baseline - method) / baseline of ``key``, seed by seed.

    Parameters
    ----------
    summary : dict
        A family's ``per_controller`` entry of metrics.json (``seed_summary`` output).
    method, baseline : str
        The two controllers' labels.
    task : int or None
        Task segment index (0-based), or None for the whole run.
    key : str
        A metric of the summary: ``rms_error``, ``final_rms_error`` (the noise-free tail), ``cost``, ...

    Returns
    -------
    dict or None
        ``{mean, sd, n, n_improved}`` over the seeds both finished, or None when none did.
    """
    a, b = _values(summary, method, task, key), _values(summary, baseline, task, key)
    red = [100.0 * (b[s] - a[s]) / b[s] for s in sorted(set(a) & set(b)) if b[s] != 0]
    if not red:
        return None
    n = len(red)
    mean = sum(red) / n
    sd = math.sqrt(sum((r - mean) ** 2 for r in red) / (n - 1)) if n > 1 else 0.0
    return {"mean": mean, "sd": sd, "n": n, "n_improved": sum(r > 0 for r in red)}


def error_decimals(x, least: int = 3) -> int:
    """Decimals that show an error ``x`` to two significant digits, at least ``least``: 0.0031 gets 4, so
    an arm tracked to a few mrad (the Jaco: tails 0.0031 against u0's 0.0045) does not read 0.003 against
    0.004 (or 0.005); 0.045 and above keep ``least``."""
    x = abs(float(x)) if x is not None else 0.0
    if not (x > 0 and math.isfinite(x)):
        return least
    return max(least, 1 - math.floor(math.log10(x)))


def _mean_sd(summary: dict, label: str, task: int | None, key: str) -> str:
    v = list(_values(summary, label, task, key).values())
    if not v:
        return "n/a"
    m = sum(v) / len(v)
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
    d = error_decimals(m)
    return f"{m:.{d}f} ± {sd:.{d}f}"


def _change(r: dict) -> str:
    """``lower by 1.7 ± 1.1 %`` / ``higher by ...``, with the seeds improved."""
    word = "lower" if r["mean"] >= 0 else "higher"
    return f"{word} by {abs(r['mean']):.1f} ± {r['sd']:.1f} % (better on {r['n_improved']}/{r['n']} seeds)"


def _judge(r: dict) -> str:
    """"clearly better" / "clearly worse" when at least CLEAR_FRACTION of the seeds agree *and* the mean
    lies more than two standard errors (sd / sqrt(n)) from zero; else "no clear difference"."""
    n = r["n"]
    beyond = n > 1 and abs(r["mean"]) > 2.0 * r["sd"] / math.sqrt(n)
    if beyond and r["n_improved"] >= CLEAR_FRACTION * n and r["mean"] > 0:
        return "clearly better"
    if beyond and r["n_improved"] <= (1 - CLEAR_FRACTION) * n and r["mean"] < 0:
        return "clearly worse"
    return "no clear difference"


def _judge_both(rms: dict, tail: dict | None) -> str:
    """The judgement of the RMS, unless the noise-free tail says the opposite."""
    a = _judge(rms)
    b = _judge(tail) if tail else a
    if {a, b} == {"clearly better", "clearly worse"}:
        return "mixed (the RMS and the noise-free tail disagree)"
    return a


def _learn_start(configs: dict, label: str) -> int | None:
    window = ((configs.get(label) or {}).get("actor") or {}).get("learn_window") or []
    return int(window[0]) if len(window) == 2 else None


def _task_steps(metrics: dict, label: str) -> list[int]:
    for run in metrics.get("runs", []):
        if run.get("label") == label:
            return [int(t.get("n_steps", 0)) for t in run.get("tasks", [])]
    return []


def _u0_label(summary: dict) -> str | None:
    return next((lab for lab in summary if lab == "u0" or lab.startswith("u0 [")), None)


def _tracking(summary: dict, label: str, n_tasks: int) -> str | None:
    """The learner's task RMS and noise-free tail against u0's, task by task, seeds better."""
    u0 = _u0_label(summary)
    if u0 is None or label not in summary or label == u0:
        return None
    parts = []
    for t in range(n_tasks):
        rms = paired_reduction(summary, label, u0, t, "rms_error")
        tail = paired_reduction(summary, label, u0, t, "final_rms_error")
        if rms is None or tail is None:
            continue
        parts.append(f"task {t + 1}: RMS better on {rms['n_improved']}/{rms['n']} seeds, tail "
                     f"{_mean_sd(summary, label, t, 'final_rms_error')} against u0's {_mean_sd(summary, u0, t, 'final_rms_error')}, "
                     f"better on {tail['n_improved']}/{tail['n']}")
    if not parts:
        return None
    every = all(
        (r := paired_reduction(summary, label, u0, t, k)) is not None and r["n_improved"] >= CLEAR_FRACTION * r["n"]
        for t in range(n_tasks) for k in ("rms_error", "final_rms_error"))
    head = (f"{md_code(label)} beats the PD u0 in every task, by the task RMS and by the noise-free tail, on at least "
            f"{CLEAR_FRACTION:.0%} of the seeds" if every else
            f"{md_code(label)} does not beat the PD u0 in every task on at least {CLEAR_FRACTION:.0%} of the seeds")
    return head + " (" + "; ".join(parts) + ")."


def _critic_free_note(configs: dict, label: str | None, summary: dict) -> str | None:
    """A sentence for a learner whose actor target does not read the critic (D34's observed drift)."""
    actor = ((configs.get(label) or {}).get("actor") or {}) if label else {}
    if actor.get("target") != "observed-drift":
        return None
    others = [lab for lab in summary if lab != label and lab.startswith(f"{label}-")
              and ((configs.get(lab) or {}).get("actor") or {}).get("target") not in (None, "observed-drift")]
    tail = (" The rows whose actor does follow the critic: " + ", ".join(md_code(o) for o in others) + "."
            if others else "")
    return (f"In {md_code(label)} the actor learns the feed-forward from the observed drift (D34), not from the critic: "
            "the hybrid inner iterations and the critic's consolidation cannot change its control, so the paper's "
            "claims about them are not tested by this row; what consolidation does here is the actor's." + tail)


def _continual_families(metrics: dict, continual: dict | None = None) -> dict:
    """The suite measures of a suite study (continual.json's ``families``): ``continual`` as given, else
    where the metrics carry them."""
    c = continual or metrics.get("continual") or (metrics.get("options") or {}).get("continual") or {}
    return c.get("families") or {}


def suite_verdict(summary: dict) -> list[str]:
    """The continual-learning verdict of one family on a suite, in words, from the summary that
    continual.md's tables are written from (:func:`lhl_mujoco.analysis.continual.suite_summary`):
    whether the forgetting evidence holds, which rows meet the consolidation aim (the table's aim
    column, :func:`~lhl_mujoco.analysis.continual.aim_cell`) and, for those that miss, the measured
    cause (:func:`~lhl_mujoco.analysis.continual.aim_reason`, the table's "Why the aim is missed").
    Nothing is recomputed here, so the words cannot disagree with the table.

    Parameters
    ----------
    summary : dict
        One family of continual.json (``per_row``, ``baseline``, ``paired``, ``evidence``).

    Returns
    -------
    list of str
        Zero to three sentences: the evidence, the aim, the cause of a miss.
    """
    out = []
    base, ev = summary.get("baseline"), summary.get("evidence")
    if ev and (ev.get("max_rise") or {}).get("mean") is not None:
        rise = ev["max_rise"]
        held = "holds" if ev["holds"] else "does NOT hold on every seed"
        out.append(f"Forgetting evidence {held}: while other tasks train, a left task's frozen error under {md_code(base)} rises by "
                   f"up to {100 * rise['mean']:.0f} ± {100 * rise['sd']:.0f} % (mean ± sd), >= {100 * summary['evidence_rise']:.0f} % "
                   f"on {len(ev['seeds'])}/{ev['n']} seeds" + ("." if ev["holds"] else "; consolidation has less to protect here."))
    per = summary.get("per_row") or {}
    detecting = "detection" in (per.get(base) or {})  # a detecting family is also paired with the given-switch rows: not its own
    paired = {lab: p for lab, p in (summary.get("paired") or {}).items()
              if not is_context_label(lab) and (not detecting or "detection" in (per.get(lab) or {}))}
    if not paired:
        return out
    met = [lab for lab, p in paired.items() if aim_cell(lab, p) == "met"]
    short = {lab: aim_shortfall(p) for lab, p in paired.items() if lab not in met}
    aim = (f"the consolidation aim (revisit RMS >= {AIM_REVISIT:.0f} % below {md_code(base)}'s on >= {100 * AIM_SEEDS:.0f} % of the "
           f"seeds, the new tasks at most {AIM_NEW_COST:.0f} % worse)")
    if met:
        text = f"On the revisits, {aim} is met by " + ", ".join(
            f"{md_code(lab)} ({paired[lab]['revisit_rms']['mean']:+.1f} ± {paired[lab]['revisit_rms']['sd']:.1f} %, "
            f"{paired[lab]['revisit_seeds_20']}/{paired[lab]['revisit_rms']['n']} seeds >= {AIM_REVISIT:.0f} %)" for lab in met)
    else:
        text = f"On the revisits, no row meets {aim}"
    missed = [f"{md_code(lab)} ({why})" for lab, why in short.items() if why]
    same = [md_code(lab) for lab, why in short.items() if not why]
    if missed:
        text += ("; it is missed by " if met else ": ") + ", ".join(missed)
    if same:
        text += f"; {', '.join(same)} {'has' if len(same) == 1 else 'have'} the baseline's own numbers"
    out.append(text + ".")
    if any("lower, ends them" in why for why in short.values() if why):
        out.append("A row that starts the revisits lower but ends them higher " + HOLDS_WHAT_MOVES
                   + " (continual.md, \"Why the aim is missed\").")
    return out


def verdict(metrics: dict, continual: dict | None = None) -> list[str]:
    """The verdict of a study, one paragraph (a Markdown bullet) per finding.

    Parameters
    ----------
    metrics : dict
        metrics.json's content (``summary``, ``configs``, ``runs``, ``seeds``; on a suite, its
        continual-learning measures under ``continual`` or ``options.continual``: continual.json's
        content, whose words :func:`suite_verdict` gives per family).
    continual : dict, optional
        continual.json's content (a suite study's continual-learning measures), in place of the one
        the metrics may carry.

    Returns
    -------
    list of str
        Sentences; empty when the study compared nothing.
    """
    out = []
    n_seeds = len(metrics.get("seeds", []))
    runs = metrics.get("runs", [])
    for fam, entry in metrics.get("summary", {}).items():
        summary = entry.get("per_controller", {})
        method, baseline = entry.get("method"), entry.get("baseline")
        n_tasks = max((len(s["tasks"]) for s in summary.values()), default=0)
        prefix = f"**{md_text(fam)}**: " if len(metrics.get("summary", {})) > 1 else ""
        steps = _task_steps(metrics, method)
        start = _learn_start(metrics.get("configs", {}), method)
        if start is not None and steps and max(steps) <= start:
            out.append(f"{prefix}**This is a smoke run.** Every task ({', '.join(map(str, steps))} steps) ends before the actor's "
                       f"learning window opens (task step {start}), so nothing was learned and the comparisons below are noise. "
                       "Run the full schedule for numbers.")
        claims = (entry.get("claims") or {}).get("claims")
        if claims and method != baseline:
            said = []
            for key, words in _CLAIM_WORDS:
                c = claims.get(key) or {}
                if c.get("mean") is None:
                    continue
                said.append(f"{words} {_change({**c, 'n_improved': c.get('n_improved', 0)})}; the paper reports "
                            f"{PAPER_CLAIMS[key]:.0f} %")
            if said:
                c3 = claims["task3_rms_reduction"]
                judge = _judge({**c3, "n_improved": c3.get("n_improved", 0)}) if c3.get("mean") is not None else "n/a"
                if judge == "clearly better" and c3["mean"] < 0.5 * PAPER_CLAIMS["task3_rms_reduction"]:
                    judge += f", but by a fraction of the paper's {PAPER_CLAIMS['task3_rms_reduction']:.0f} %"
                out.append(f"{prefix}LHL ({md_code(method)}) against no LHL ({md_code(baseline)}), n = {c3.get('n', n_seeds)} seeds, paired: "
                           + "; ".join(said) + f". On task 3 that is {judge}.")
            else:
                gone = [lab for lab in (method, baseline) if lab in summary
                        and summary[lab]["total"].get("n_diverged", 0) >= summary[lab]["n_records"]]
                if gone:
                    out.append(f"{prefix}The paper's claims cannot be measured here: every run of "
                               + " and ".join(f"{md_code(g)}" for g in gone) + " diverged.")
        critic_free = _critic_free_note(metrics.get("configs", {}), method, summary)
        if critic_free:
            out.append(prefix + critic_free)
        for lab, c in (entry.get("convergence") or {}).items():
            fb, st = c.get("faster_than_baseline"), c.get("steps_to_baseline_level") or {}
            base = (entry.get("convergence") or {}).get(baseline, {}).get("steps_to_baseline_level") or {}
            if fb and st.get("mean") is not None and base.get("mean") is not None:
                out.append(f"{prefix}Hybrid learning: the TD error of {md_code(lab)} reaches the level of {md_code(baseline)} in "
                           f"{st['mean']:.0f} ± {st['sd']:.0f} steps against {base['mean']:.0f} ± {base['sd']:.0f} "
                           f"(faster on {fb['n_faster']}/{fb['n']} seeds).")
        hybrid_only = f"{method}-hybrid-only"
        if method and hybrid_only in summary and n_tasks >= 1:
            t = n_tasks - 1
            r = paired_reduction(summary, method, hybrid_only, t, "rms_error")
            tail = paired_reduction(summary, method, hybrid_only, t, "final_rms_error")
            tot = paired_reduction(summary, method, hybrid_only, None, "cost")
            if r and tot:
                out.append(f"{prefix}Consolidation alone ({md_code(method)} against {md_code(hybrid_only)}, which differs only in having none): "
                           f"the last task's RMS is {_change(r)}"
                           + (f", its noise-free tail {_change(tail)}" if tail else "")
                           + f", the total cost {_change(tot)}: {_judge_both(r, tail)} on the last task.")
        for label in dict.fromkeys([method, baseline]):
            line = _tracking(summary, label, n_tasks) if label else None
            if line:
                out.append(prefix + line)
        cont = _continual_families(metrics, continual).get(fam)
        if cont:
            out += [prefix + line for line in suite_verdict(cont)]
    div = [r for r in runs if r.get("diverged_at") is not None]
    if runs:
        if div:
            who = sorted({r["label"] for r in div})
            out.append(f"{len(div)} of {len(runs)} runs diverged ({', '.join(f'{md_code(w)}' for w in who)}); "
                       "they are left out of the statistics and listed under Divergence reports.")
        else:
            out.append(f"No run diverged ({len(runs)} runs).")
    if 0 < n_seeds < 3:
        out.append(f"Only {n_seeds} seed{'s' if n_seeds != 1 else ''}: a mean ± sd over so few says nothing about the spread.")
    return out
