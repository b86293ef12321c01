"""The verdict in words (analysis/verdict.py) on hand-made metrics whose answers are known."""
from __future__ import annotations

import pytest

from lhl_mujoco.analysis.metrics import summarize
from lhl_mujoco.analysis.verdict import paired_reduction, verdict


def _controller(seeds, rms, tails, cost, diverged=0):
    tasks = [{"task": t, "segment": t, "n_diverged": 0, "rms_error": summarize(rms[t]), "final_rms_error": summarize(tails[t]),
              "cost": summarize([c / 3 for c in cost])} for t in range(len(rms))]
    return {"seeds": list(seeds), "n_records": len(seeds), "tasks": tasks,
            "total": {"n_diverged": diverged, "rms_error": summarize([sum(x) for x in zip(*rms)]), "cost": summarize(cost)}}


def _metrics(steps=(3000, 3000, 4000)):
    seeds = range(5)
    u0 = _controller(seeds, [[0.3] * 5] * 3, [[0.29] * 5] * 3, [100.0] * 5)
    lhl = _controller(seeds, [[0.2, 0.21, 0.19, 0.2, 0.2]] * 3, [[0.03, 0.02, 0.04, 0.03, 0.3]] * 3, [80.0, 81, 79, 80, 82])
    base = _controller(seeds, [[0.25] * 5] * 3, [[0.1] * 5] * 3, [90.0] * 5)
    claims = {"claims": {k: {"mean": 10.0, "sd": 2.0, "n": 5, "n_improved": 5}
                         for k in ("task3_rms_reduction", "task3_cost_reduction", "total_cost_reduction")}}
    runs = [{"label": "lhl", "seed": 0, "diverged_at": None, "tasks": [{"n_steps": s} for s in steps]}]
    return {"seeds": list(seeds), "configs": {"lhl": {"actor": {"learn_window": [1000, 2000]}}}, "runs": runs,
            "summary": {"fam": {"method": "lhl", "baseline": "lhl-no", "claims": claims,
                                "per_controller": {"lhl": lhl, "lhl-no": base, "u0 [fam]": u0}}}}


def test_paired_reduction_is_seed_by_seed():
    pc = _metrics()["summary"]["fam"]["per_controller"]
    r = paired_reduction(pc, "lhl", "u0 [fam]", 0, "final_rms_error")
    assert r["n"] == 5 and r["n_improved"] == 4  # the seed with tail 0.3 is worse than u0's 0.29
    assert r["mean"] == pytest.approx(sum(100 * (0.29 - t) / 0.29 for t in (0.03, 0.02, 0.04, 0.03, 0.3)) / 5)
    assert paired_reduction(pc, "lhl", "nobody", 0) is None


def test_the_verdict_gives_n_mean_sd_seeds_and_judges_the_tail():
    lines = verdict(_metrics())
    text = "\n".join(lines)
    assert "LHL (`lhl`) against no LHL (`lhl-no`), n = 5 seeds" in text and "task-3 RMS lower by 10.0 ± 2.0 % (better on 5/5 seeds)" in text
    assert "the paper reports 44 %" in text and "but by a fraction of the paper's 44 %" in text
    # one seed's tail is worse than u0's: 4/5 = 80 % still counts as beating it; the sentence gives the numbers
    assert "`lhl` beats the PD u0 in every task" in text and "better on 4/5" in text
    assert "`lhl-no` beats the PD u0" in text
    assert "No run diverged (1 runs)." in text and "smoke run" not in text


def test_a_run_too_short_to_learn_says_it_is_a_smoke_run():
    text = "\n".join(verdict(_metrics(steps=(300, 300, 300))))
    assert "**This is a smoke run.** Every task (300, 300, 300 steps) ends before the actor's learning window opens" in text


def test_clearly_needs_the_mean_beyond_two_standard_errors_as_well_as_the_seeds():
    from lhl_mujoco.analysis.verdict import _judge, _judge_both
    # 4 of 5 seeds better, but the mean (1.3) is within two standard errors (2 * 1.6 / sqrt(5) = 1.43)
    assert _judge({"mean": 1.3, "sd": 1.6, "n": 5, "n_improved": 4}) == "no clear difference"
    assert _judge({"mean": 2.2, "sd": 0.8, "n": 5, "n_improved": 5}) == "clearly better"
    assert _judge({"mean": -2.2, "sd": 0.8, "n": 5, "n_improved": 0}) == "clearly worse"
    assert _judge({"mean": 5.0, "sd": 0.0, "n": 1, "n_improved": 1}) == "no clear difference"  # one seed says nothing
    better, worse = {"mean": 2.2, "sd": 0.8, "n": 5, "n_improved": 5}, {"mean": -2.2, "sd": 0.8, "n": 5, "n_improved": 0}
    assert _judge_both(better, worse).startswith("mixed")
    assert _judge_both(better, None) == "clearly better"


def test_a_learner_whose_actor_ignores_the_critic_says_so():
    m = _metrics()
    assert "observed drift" not in "\n".join(verdict(m))
    m["configs"]["lhl"]["actor"]["target"] = "observed-drift"
    m["configs"]["lhl-d33"] = {"actor": {"target": "greedy-at-zero-error"}}
    m["summary"]["fam"]["per_controller"]["lhl-d33"] = m["summary"]["fam"]["per_controller"]["lhl-no"]
    text = "\n".join(verdict(m))
    assert "In `lhl` the actor learns the feed-forward from the observed drift (D34), not from the critic" in text
    assert "The rows whose actor does follow the critic: `lhl-d33`." in text


def test_a_consistent_change_too_small_to_matter_is_called_so_with_its_digits():
    """D40's `stable` on the paper's schedule: every seed better by ~0.01 %, the task-3 tail 3e-4 against 3e-5
    (900 % higher, 0.1 % of u0's 0.29): consistent, but no difference that matters, and the digits are shown."""
    seeds = range(5)
    m = _metrics()
    pc = m["summary"]["fam"]["per_controller"]
    pc["lhl"] = _controller(seeds, [[0.2] * 5] * 3, [[0.0003, 0.00031, 0.00029, 0.0003, 0.0003]] * 3, [80.0] * 5)
    pc["lhl-hybrid-only"] = _controller(seeds, [[0.20002, 0.200021, 0.200019, 0.20002, 0.20002]] * 3,
                                        [[0.00003, 0.000031, 0.000029, 0.00003, 0.00003]] * 3, [80.01] * 5)
    m["summary"]["fam"]["claims"]["claims"]["task3_rms_reduction"] = {"mean": 0.013, "sd": 0.0004, "n": 5, "n_improved": 5}
    text = "\n".join(verdict(m))
    assert "task-3 RMS lower by 0.013 ± 0.000 % (better on 5/5 seeds)" in text
    assert "On task 3 that is no difference that matters (under 1 %)." in text and "clearly better" not in text
    assert "0.00030 ± 0.00001 against 0.000030 ± 0.000001" in text
    assert "no difference that matters on the last task" in text
    # the same tails with a u0 whose own tail is as small: the tail difference then matters, the RMS still does not
    pc["u0 [fam]"] = _controller(seeds, [[0.3] * 5] * 3, [[0.002] * 5] * 3, [100.0] * 5)
    assert "clearly worse by the noise-free tail, with no clear difference in the RMS on the last task" in "\n".join(verdict(m))


def test_the_hybrid_study_says_whether_its_row_tests_the_hybrid_claim():
    m = _metrics()
    m["summary"]["fam"]["convergence"] = {"lhl-no": {"steps_to_baseline_level": {"mean": 800, "sd": 20, "n": 5}}}
    words = "this row tests the paper's hybrid claim"
    m["configs"]["lhl"]["actor"]["target"] = "greedy"
    assert "In `lhl` the actor is trained toward the critic's greedy control (25)" in "\n".join(verdict(m))
    m["configs"]["lhl"]["actor"]["target"] = "observed-drift"  # the actor ignores the critic: the other sentence
    text = "\n".join(verdict(m))
    assert words not in text and "not from the critic" in text
    m["configs"]["lhl"]["actor"]["target"] = "greedy"
    del m["summary"]["fam"]["convergence"]  # the lifelong study says nothing of the kind
    assert words not in "\n".join(verdict(m))
    m["summary"]["fam"]["convergence"] = {"lhl-no": {"steps_to_baseline_level": {"mean": 800, "sd": 20, "n": 5}}}
    assert words in "\n".join(verdict(m))
    m["summary"]["fam"]["per_controller"]["lhl"]["total"]["n_diverged"] = 5  # every run diverged: nothing tested
    assert words not in "\n".join(verdict(m))


# ------------------------------------------------------------------ the suite measures (continual.md) in words
import copy  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
from pathlib import Path  # noqa: E402

from lhl_mujoco.analysis.continual import suite_markdown  # noqa: E402
from lhl_mujoco.analysis.verdict import suite_verdict  # noqa: E402

_STORED = sorted(Path(__file__).resolve().parents[2].glob("docs/results/suite_*/continual.json"))


def _stored_families():
    out = []
    for path in _STORED:
        for fam, summary in json.loads(path.read_text())["families"].items():
            if summary.get("paired"):
                out.append(pytest.param(summary, id=f"{path.parent.name}:{fam}"))
    return out


def _table(md: str) -> dict:
    """{row: (revisit RMS mean as printed, aim cell)} from continual.md's paired table."""
    rows, inside = {}, False
    for line in md.splitlines():
        if line.startswith("| row | pairs | revisit RMS"):
            inside = True
            continue
        if inside and not line.startswith("|"):
            break
        if inside and not line.startswith("|---"):
            c = [x.strip() for x in line.strip("|").split("|")]
            rows[c[0]] = (c[2].split(" ± ")[0], c[-1])
    return rows


def _said(text: str) -> tuple[set, dict]:
    """The rows the verdict says meet the aim, and {row: revisit RMS} of those it says miss it."""
    m = re.search(r"is met by (.*?)(; it is missed by|; `|\.$)", text)
    met = set(re.findall(r"`([^`]+)` \(", m.group(1))) if m else set()
    miss = dict(re.findall(r"`([^`]+)` \([^`]*?revisit RMS ([+-]\d+\.\d) %", text.split("missed by", 1)[-1]
                           if "missed by" in text else text.split(": ", 1)[-1] if "no row meets" in text else ""))
    return met, miss


@pytest.mark.skipif(not _STORED, reason="no stored suite run")
@pytest.mark.parametrize("summary", _stored_families())
def test_the_suite_verdict_says_what_continual_md_tabulates(summary):
    """On every stored suite: the rows the verdict says meet the aim are those continual.md's aim column
    marks 'met', each row it says misses shows the table's revisit RMS, and the evidence word agrees."""
    md, lines = suite_markdown(summary), suite_verdict(summary)
    table = _table(md)
    per = summary["per_row"]
    own = {lab for lab in table if not lab.endswith("]")
           and ("detection" in per[lab]) == ("detection" in per[summary["baseline"]])}
    aim = next(line for line in lines if line.startswith("On the revisits"))
    met, miss = _said(aim)
    assert met == {lab for lab in own if table[lab][1] == "met"}
    for lab, rv in miss.items():
        assert table[lab][1] == "not met" and rv == table[lab][0], lab
    same = aim.rsplit("; ", 1)[-1]
    same = set(re.findall(r"`([^`]+)`", same)) if "the baseline's own numbers" in same else set()
    assert {lab for lab in own if table[lab][1] == "not met"} == set(miss) | same
    holds = "(holds)" in md
    assert lines[0].startswith("Forgetting evidence holds" if holds else "Forgetting evidence does NOT hold")


def test_the_suite_verdict_follows_the_table_when_the_numbers_change():
    """A row flipped to meeting the aim, and the evidence to failing, change the words and the table alike."""
    summary = copy.deepcopy(json.loads(_STORED[0].read_text())["families"]) if _STORED else None
    if summary is None:
        pytest.skip("no stored suite run")
    s = next(iter(summary.values()))
    row = next(lab for lab, p in s["paired"].items() if not p["aim_met"] and not lab.endswith("]"))
    s["paired"][row]["aim_met"] = True
    s["evidence"]["holds"] = False
    met, _ = _said(suite_verdict(s)[1])
    assert row in met and _table(suite_markdown(s))[row][1] == "met"
    assert suite_verdict(s)[0].startswith("Forgetting evidence does NOT hold") and "does NOT hold" in suite_markdown(s)


def test_the_report_verdict_carries_the_suite_measures_only_with_them():
    m = _metrics()
    plain = verdict(m)
    s = {"baseline": "lhl-no", "evidence_rise": 0.3, "per_row": {"lhl": {}, "lhl-no": {}},
         "evidence": {"seeds": [0, 1], "n": 2, "holds": True, "max_rise": {"mean": 1.5, "sd": 0.1}},
         "paired": {"lhl": {"aim_met": True, "revisit_seeds_20": 2,
                            "revisit_rms": {"mean": 30.0, "sd": 1.0, "n": 2}, "new_rms": {"mean": 0.0}}}}
    lines = verdict(m, {"families": {"fam": s}})
    m["continual"] = {"families": {"fam": s}}
    assert verdict(m) == lines
    assert lines[:len(plain) - 1] == plain[:-1]
    words = "\n".join(lines)
    assert "Forgetting evidence holds" in words and "is met by `lhl` (+30.0 ± 1.0 %, 2/2 seeds >= 20 %)" in words
