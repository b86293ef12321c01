"""Reports for any arm: a joint with no gravity shows n/a (never a crash), many joints get one row
each, and a figure or table that fails costs only itself: everything else is written, the run is
marked incomplete and the error names what is missing."""
import json
from pathlib import Path

import numpy as np
import pytest

from lhl_mujoco.analysis import figures, report
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.errors import ReportError
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.studies import StudyResult, run_many

YAW_PITCH = Path(__file__).resolve().parents[1] / "data" / "yaw_pitch_arm.xml"
SCENARIO = f"""name = "yp"
seeds = 2
x0 = [0.0, 0.3, 0.0, 0.0]
[plant]
model = "{YAW_PITCH}"
[controller]
kp = [282.0, 260.0]   # the D29 rule's (plants.arms.inertia_gains)
kd = [14.1, 13.0]
[noise]
std = 1.5
[[task]]
reference = "sinusoid"
amplitude = [0.3, 0.3]
steps = 100
[[task]]
reference = "sinusoid"
frequency = 2.0
amplitude = [0.3, 0.3]
steps = 100
[[task]]
reference = "sinusoid"
amplitude = [0.3, 0.3]
steps = 1200
"""


def _study(folder, text):
    p = folder / "s.toml"
    p.write_text(text)
    sc = load_scenario(p)
    specs, fam = scenario_specs(sc, backend="numpy")
    records = run_many(specs, 1, progress=False)
    return StudyResult("scenario", records, specs, fam, {"plant": "mujoco", "scenario": str(p), "seeds": sc.seeds})


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Two seeds of stable and u0 on the yaw-pitch arm (no gravity on the yaw joint); its tasks decay to rest at q = 0."""
    return _study(tmp_path_factory.mktemp("yp"), SCENARIO)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The same, one seed, 3 x 60 steps: what the failure tests need."""
    return _study(tmp_path_factory.mktemp("yp"), SCENARIO.replace("seeds = 2", "seeds = 1").replace("steps = 100", "steps = 60")
                  .replace("steps = 1200", "steps = 60"))


@pytest.mark.slow
def test_a_joint_with_no_gravity_shows_na(study, tmp_path):
    m = write_run(study, tmp_path / "run", video=False, figure_workers=1, draw_figures=False)
    ff = m["summary"]["yp"]["feedforward_at_rest"]["stable"]
    assert ff["gravity"][0] == pytest.approx(0.0, abs=1e-12) and abs(ff["gravity"][1]) > 1
    assert ff["joints"] == ["yaw", "pitch"]
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())["summary"]["yp"]["feedforward_at_rest"]["stable"]
    assert saved["relative_error"][0] is None and saved["relative_error"][1] is not None
    finals = np.array([r.meta["final_feedforward"] for r in study.records if r.label == "stable"])
    g = ff["gravity"][1]
    assert ff["n_within"] == int(np.sum(np.abs(finals[:, 1] - g) <= 0.1 * abs(g)))  # the yaw joint is not counted
    text = (tmp_path / "run" / "report.md").read_text()
    section = text.split("### Learned feed-forward at rest", 1)[1].split("###", 1)[0]
    row = next(ln for ln in section.splitlines() if ln.startswith("| stable | 2 | "))
    assert "| n/a / " in row and "%" in row
    assert (tmp_path / "run" / "manifest.json").is_file() and not (tmp_path / "run" / "INCOMPLETE").exists()


def test_many_joints_get_one_row_each():
    entry = {"feedforward_at_rest": {"stable": {
        "n": 3, "mean": [0.1, 7.6, -1.5, 0.2, 0.0, 0.0], "sd": [0.01] * 6, "gravity": [0.0, 7.73, -1.52, 0.153, 0.006, 0.0],
        "relative_error": [None, -0.02, 0.01, 0.3, -1.0, None], "n_within": 1, "joints": [f"joint_{i}" for i in range(1, 7)]}}}
    lines = report._feedforward_lines(entry)
    rows = [ln for ln in lines if ln.startswith("| ") and "joint\\_" in ln]  # names are Markdown-escaped
    assert len(rows) == 6 and rows[0].startswith("| stable | joint\\_1 | 0.10 ± 0.01 | 0.00 | n/a | 1/3 |")
    assert rows[1] == "|  | joint\\_2 | 7.60 ± 0.01 | 7.73 | -2.0 % |  |" and rows[5].endswith("| n/a |  |")


def _explode(*args, **kwargs):
    raise TypeError("a figure bug")


@pytest.fixture
def few_figures(monkeypatch):
    """One figure per family (the tracking errors): the failure tests need a figure, not all of them."""
    monkeypatch.setattr(figures, "plan_all", lambda records, out, prefix="", **kw: [
        (figures.plot_errors, (records, Path(out) / f"{prefix}errors.png"), {})])


def test_a_failing_figure_costs_only_itself(small, tmp_path, monkeypatch, few_figures):
    monkeypatch.setattr(figures, "plot_errors", _explode)
    out = tmp_path / "run"
    with pytest.raises(ReportError, match=r"figure yp_errors\.png \(TypeError: a figure bug\)") as e:
        write_run(small, out, video=False, figure_workers=1)
    assert "\n" not in str(e.value) and "everything else" in str(e.value)
    assert (out / "metrics.json").is_file() and (out / "report.md").is_file() and (out / "report.html").is_file()
    assert not (out / "yp_errors.png").exists() and any((out / "records").iterdir())
    text = (out / "report.md").read_text()
    assert "**figure yp_errors.png could not be drawn** (TypeError: a figure bug)" in text and "### Per task" in text
    assert "figure yp_errors.png" in (out / "INCOMPLETE").read_text()
    assert json.loads((out / "manifest.json").read_text())["complete"] is False


def test_a_failing_table_costs_only_itself(small, tmp_path, monkeypatch, few_figures):
    def broken(entry):
        raise ValueError("a table bug")

    monkeypatch.setattr(report, "_per_task_lines", broken)
    out = tmp_path / "run"
    with pytest.raises(ReportError, match=r"the per-task table of family yp \(ValueError: a table bug\)"):
        write_run(small, out, video=False, figure_workers=1)
    text = (out / "report.md").read_text()
    assert "**the per-task table of family yp could not be written** (ValueError: a table bug)" in text
    assert "### Per task" not in text
    assert "## Figures" in text and (out / "yp_errors.png").is_file()


def test_failing_metrics_keep_every_record(small, tmp_path, monkeypatch, few_figures):
    def broken(*a, **k):
        raise KeyError("metrics bug")

    monkeypatch.setattr(report, "build_metrics", broken)
    out = tmp_path / "run"
    with pytest.raises(ReportError, match="metrics.json could not be computed"):
        write_run(small, out, video=False, figure_workers=1)
    assert len(list((out / "records").iterdir())) == len(small.records)
    assert "every record is in records/" in (out / "INCOMPLETE").read_text()
