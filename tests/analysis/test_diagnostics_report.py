"""The issue-17 diagnostic in a study's run directory: metrics.json's per-run ``operating_points``
(exactly the issue's keys), the family's summary, the report's section and the greedy-gain figure."""
from __future__ import annotations

import json

import numpy as np
import pytest

from lhl_mujoco.analysis.diagnostics import operating_point_summary, operating_points_markdown
from lhl_mujoco.analysis.figures import DIAGNOSTIC_CAPTIONS as CAPTIONS
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.runs.diagnostics import OPERATING_POINT_KEYS
from lhl_mujoco.runs.record import Record
from lhl_mujoco.runs.spec import RunSpec, run_spec
from lhl_mujoco.runs.studies import StudyResult, build_specs

# 400-step tasks (the actor's window [1000, 2000) is cut to the task: its quarter is [300, 400)); numpy, no compile
SPEC = RunSpec(label="lhl", controller="lifelong-conflict-quadratic", seed=0, suite="conflict", steps=(400, 400, 400),
               diagnose_every=100, backend="numpy")


@pytest.fixture(scope="module")
def diagnosed():
    return run_spec(SPEC)


def test_run_spec_records_the_diagnostic(diagnosed):
    d = diagnosed.meta["diagnostics"]
    ops = d["operating_points"]
    assert len(ops) == 3 and all(tuple(op) == OPERATING_POINT_KEYS for op in ops)
    np.testing.assert_allclose(ops[0]["q"], (0.3, -0.3))
    np.testing.assert_allclose(ops[1]["holding_torque"], (-9.8, -9.2), atol=0.05)
    assert all(np.asarray(op["greedy_gain_critic"]).shape == (2, 2) for op in ops)
    assert 0.0 <= ops[0]["clipped_fraction"] <= 1.0
    assert len(d["samples"]["k"]) >= 3 * 400 // 100


def test_no_diagnostic_unless_asked():
    rec = run_spec(RunSpec(label="lhl", controller="lifelong-conflict-quadratic", seed=0, suite="conflict", steps=(100, 100, 100),
                           backend="numpy"))
    assert "diagnostics" not in rec.meta


def test_lifelong_study_turns_the_diagnostic_on():
    specs, _ = build_specs("lifelong", ["stable"], [0], steps=(300, 300, 300), context=False)
    assert all(s.diagnose_every > 0 for s in specs)
    specs, _ = build_specs("hybrid", ["stable"], [0], steps=(300,), context=False)
    assert all(s.diagnose_every == 0 for s in specs)


def test_summary_counts_the_right_sign_and_the_feedforward(diagnosed):
    (rows,) = operating_point_summary({"lhl": [diagnosed]}).values()
    assert [r["task"] for r in rows] == [0, 1, 2] and all(r["n"] == 1 for r in rows)
    for r in rows:
        kc, kt = np.array(r["gain_critic"]), np.array(r["gain_true"])
        assert r["n_gain_sign_right"] == int(np.all(np.sign(kc) == np.sign(kt)))
        ff, g = np.array(r["feedforward"]), np.array(r["holding_torque"])
        assert r["n_feedforward_within"] == int(np.all(np.abs(ff - g) <= 0.1 * np.abs(g)))
    assert "seeds with the true sign" in operating_points_markdown({"lhl": rows})


@pytest.mark.slow
def test_run_directory_has_the_diagnostic(tmp_path, diagnosed):
    u0 = RunSpec(label="u0 [lhl]", controller="u0", cost_preset=SPEC.controller, suite="conflict", steps=SPEC.steps)
    fams = {"lhl": {"method": "lhl", "baseline": "lhl", "labels": ["lhl", "u0 [lhl]"], "cost_preset": SPEC.controller}}
    write_run(StudyResult("lifelong", [diagnosed, run_spec(u0)], [SPEC, u0], fams, {"seeds": [0], "suite": "conflict"}),
              tmp_path / "run", video=False, figure_workers=1)
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    lhl = next(r for r in m["runs"] if r["label"] == "lhl")
    assert [tuple(op) for op in lhl["operating_points"]] == [OPERATING_POINT_KEYS] * 3
    assert "operating_points" not in next(r for r in m["runs"] if r["label"] == "u0 [lhl]")
    assert m["summary"]["lhl"]["operating_points"]["lhl"][1]["task"] == 1
    report = (tmp_path / "run" / "report.md").read_text()
    assert "### Is the critic right?" in report
    assert (tmp_path / "run" / "lhl_greedy_gain.png").is_file() and "![lhl_greedy_gain](lhl_greedy_gain.png)" in report
    assert "*" + CAPTIONS["greedy_gain"].replace("*", "\\*") + "*" in report  # its own du*/de_q escaped inside the italics
    # the samples survive the record's save / load (the figure reads them)
    rec = Record.load_npz(tmp_path / "run" / "records" / "lhl_lhl_seed0.npz")
    assert len(rec.meta["diagnostics"]["samples"]["k"]) == len(diagnosed.meta["diagnostics"]["samples"]["k"])


def test_the_greedy_gain_figure_names_identical_rows_together(diagnosed, tmp_path, monkeypatch):
    """Two rows with the same gains on every seed are one line whose legend names both; a row with
    other gains keeps its own line."""
    import copy

    import matplotlib.pyplot as plt

    from lhl_mujoco.analysis.figures import diagnostics as F

    twin = copy.deepcopy(diagnosed)
    twin.label = "twin"
    other = copy.deepcopy(diagnosed)
    other.label = "other"
    samples = other.meta["diagnostics"]["samples"]
    samples["gain_critic"] = (np.asarray(samples["gain_critic"]) * 2).tolist()
    seen = {}
    real_save = F.save

    def keep(fig, path):
        seen["labels"] = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
        return real_save(fig, path)

    monkeypatch.setattr(F, "save", keep)
    F.plot_greedy_gain([diagnosed, twin, other], tmp_path / "g.png")
    plt.close("all")
    assert "lhl = twin: critic" in seen["labels"] and "other: critic" in seen["labels"]
    assert not any(lab.startswith("twin") for lab in seen["labels"])


def test_the_table_gives_the_net_clipped_fraction_beside_the_raw_one():
    from lhl_mujoco.analysis.diagnostics import NET_CLIPPED_NOTE, operating_points_markdown

    row = {"task": 0, "q": [1.1, 0.4], "n": 3, "gain_critic": [-1.0, -2.0], "gain_true": [-1.0, -2.0], "n_gain_sign_right": 3,
           "feedforward": [9.5, 0.7], "feedforward_sd": [0.1, 0.0], "holding_torque": [9.6, 0.7], "n_feedforward_within": 3,
           "clipped_fraction": 0.78, "clipped_net_fraction": 0.70, "clipped_net_fraction_window": 0.05, "climb": None, "n_climb": 0, "n_climbing": 0}
    md = operating_points_markdown({"lhl": [row], "old": [{**row, "clipped_net_fraction": None, "clipped_net_fraction_window": None}]})
    head, _, lhl, old = md.splitlines()[:4]
    cols = [c.strip() for c in head.strip("|").split("|")]
    i = cols.index("clipped (last quarter)")
    assert cols[i + 1:i + 3] == ["net clipped (one-sided)", "net clipped, last 3/4 of the window"]
    assert [c.strip() for c in lhl.strip("|").split("|")][i:i + 3] == ["78 %", "70 %", "5 %"]
    assert [c.strip() for c in old.strip("|").split("|")][i:i + 3] == ["78 %", "n/a", "n/a"]  # a record from before the measure
    assert len(cols) == len(lhl.strip("|").split("|")) and NET_CLIPPED_NOTE in md


def test_the_greedy_gain_figure_shades_the_sign_opposite_to_the_true_gain(diagnosed, tmp_path, monkeypatch):
    """Where the true value's gain on a joint is positive (another arm can have one), the wrong sign
    shaded is the negative half, not the positive one."""
    import copy

    import matplotlib.pyplot as plt

    from lhl_mujoco.analysis.figures import diagnostics as F

    flipped = copy.deepcopy(diagnosed)
    s = flipped.meta["diagnostics"]["samples"]
    s["gain_true"] = (-np.asarray(s["gain_true"])).tolist()
    s["gain_critic"] = (-np.asarray(s["gain_critic"])).tolist()
    spans = {}
    real_save = F.save

    def keep(fig, path):
        spans[path.name] = [sorted([p.get_y(), p.get_y() + p.get_height()]) for ax in fig.axes[:1] for p in ax.patches]
        return real_save(fig, path)

    monkeypatch.setattr(F, "save", keep)
    true0 = np.nanmedian(np.asarray(diagnosed.meta["diagnostics"]["samples"]["gain_true"])[:, 0, 0])
    assert true0 < 0  # the fixture's arm: the paper's
    F.plot_greedy_gain([diagnosed], tmp_path / "a.png")
    F.plot_greedy_gain([flipped], tmp_path / "b.png")
    plt.close("all")
    (lo_a, hi_a), = spans["a.png"]
    (lo_b, hi_b), = spans["b.png"]
    assert lo_a == 0.0 and hi_a > 0 and hi_b == 0.0 and lo_b < 0


def test_a_joint_that_carries_no_gravity_is_not_judged():
    from lhl_mujoco.analysis.diagnostics import feedforward_within
    within, judged = feedforward_within([[-0.007, 4.92], [0.3, 4.0]], [0.0, 4.9])
    assert judged.tolist() == [False, True] and within.tolist() == [True, False]
    within, judged = feedforward_within([[1.0, 4.92]], [0.5, 4.9])  # a small but non-zero torque is judged
    assert judged.all() and not within.any()
    within, judged = feedforward_within([[0.1, 0.2]], [0.0, 0.0])  # no gravity at all: nothing to judge
    assert not judged.any() and not within.any()
