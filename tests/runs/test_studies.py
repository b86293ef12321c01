"""Run directories, reproducibility, scenarios and the CLI, on short schedules."""
import json

import numpy as np
import pytest

from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.cli import main
from lhl_mujoco.errors import ScenarioError
from lhl_mujoco.runs.scenario import load_scenario
from lhl_mujoco.runs.spec import RunSpec, run_spec
from lhl_mujoco.runs.studies import run_study

SHORT = (150, 150, 150)


@pytest.fixture(scope="module")
def lifelong_study():
    return run_study("lifelong", ("stable", "paper"), seeds=(0, 1), workers=1, progress=False, plant="mujoco", steps=SHORT)


@pytest.fixture(scope="module")
def lifelong_run(tmp_path_factory, lifelong_study):
    """The study's numbers: metrics.json, the tables and report.md, without figures or video (the
    test of the whole run directory writes those)."""
    out = tmp_path_factory.mktemp("lifelong")
    metrics = write_run(lifelong_study, out, video=False, command="pytest", draw_figures=False)
    return out, lifelong_study, metrics


@pytest.mark.slow
def test_run_directory_has_every_file(lifelong_study, tmp_path):
    out = tmp_path / "run"
    write_run(lifelong_study, out, video=True, command="pytest")
    assert (out / "metrics.json").is_file() and (out / "report.md").is_file()
    for name in ("states", "errors", "controls", "td", "cumulative_cost", "u_tilde", "weight_norms", "replay_rank", "seed_bars"):
        assert (out / f"stable_{name}.png").stat().st_size > 1000, name
    video = out / "lifelong_switches.mp4"
    assert video.stat().st_size > 10_000
    import mediapy

    frames = mediapy.read_video(str(video))
    assert frames.shape[0] > 10 and frames.std() > 5
    report = (out / "report.md").read_text()
    assert "| task-3 RMS reduction | 44 % |" in report and "(n = 2)" in report
    assert "**Warning.** Only 2 seeds" in report  # fewer than 3 seeds: the report says the spread means nothing
    # the deviation catalogue travels with the run directory, and the report links into it
    assert (out / "deviations.md").is_file() and "](deviations.md#d12-" in report


def test_metrics_json_holds_what_users_need(lifelong_run):
    out, res, _ = lifelong_run
    m = json.loads((out / "metrics.json").read_text())
    assert m["versions"]["mujoco"] and m["seeds"] == [0, 1]
    assert "stable" in m["configs"] and m["configs"]["stable"]["critic"]["kind"] == "quadratic"
    run = m["runs"][0]
    for key in ("rms_error", "rms_position_error", "max_abs_error", "cost", "diverged", "diverged_at"):
        assert key in run["tasks"][0]
    claims = m["summary"]["stable"]["claims"]["claims"]
    assert set(claims) == {"task3_rms_reduction", "task3_cost_reduction", "total_cost_reduction"}
    assert claims["task3_rms_reduction"]["paper_percent"] == 44
    assert "sign" in m["summary"]["stable"]["claims"]
    # the paper presets as printed diverge, and say where
    paper_runs = [r for r in m["runs"] if r["label"] == "paper-lifelong"]
    assert all(r["diverged_at"] is not None and r["divergence_reason"] for r in paper_runs)


def test_report_tables_the_feedforward_at_rest_against_gravity(lifelong_run):
    """Issue 13: the learned feed-forward at rest beside the gravity torque, in metrics and report."""
    out, res, metrics = lifelong_run
    ff = metrics["summary"]["stable"]["feedforward_at_rest"]
    assert "u0" not in ff and "stable" in ff and "stable-no-lhl" in ff  # learners only
    row = ff["stable"]
    np.testing.assert_allclose(row["gravity"], [29.4, 9.8], rtol=1e-12)
    finals = np.array([r.meta["final_feedforward"] for r in res.records if r.label == "stable"])
    np.testing.assert_allclose(row["mean"], finals.mean(0))
    np.testing.assert_allclose(row["relative_error"], (finals.mean(0) - [29.4, 9.8]) / [29.4, 9.8])
    within = np.all(np.abs(finals - [29.4, 9.8]) <= 0.1 * np.array([29.4, 9.8]), axis=1).sum()
    assert row["n"] == 2 and row["n_within"] == within
    report = (out / "report.md").read_text()
    assert "### Learned feed-forward at rest" in report
    section = report.split("### Learned feed-forward at rest", 1)[1].split("###", 1)[0]
    line = next(ln for ln in section.splitlines() if ln.startswith("| stable | 2 | "))
    assert "29.4 / 9.8" in line and line.endswith(f"| {within}/2 |")


def test_same_seed_gives_identical_metrics():
    spec = RunSpec(label="s", controller="stable", seed=3, plant="analytic", steps=(120, 120, 120))
    a, b = run_spec(spec), run_spec(spec)
    assert np.array_equal(a.x, b.x, equal_nan=True) and np.array_equal(a.cost, b.cost, equal_nan=True)
    assert a.diverged_at == b.diverged_at


def test_baseline_and_method_share_plant_seed_and_noise():
    """The only difference between LHL and no-LHL runs is the feature under study."""
    a = RunSpec(label="a", controller="stable", seed=5, plant="analytic", steps=(50, 50, 50))
    b = RunSpec(label="b", controller="stable-no-lhl", seed=5, plant="analytic", steps=(50, 50, 50))
    ra, rb = run_spec(a), run_spec(b)
    # before the actor learns, the controls differ only through the critic, which u does not use yet
    assert np.array_equal(ra.u[:50], rb.u[:50])


SCENARIO = """
name = "t"
seeds = [0]
[plant]
engine = "analytic"
[controller]
preset = "stable"
[controller.critic]
inner_iterations = 2
[[task]]
reference = "sinusoid"
steps = 80
[[task]]
reference = "setpoint"
position = [0.2, 0.1]
steps = 80
"""


def test_scenario_runs(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENARIO)
    sc = load_scenario(p)
    assert sc.config.critic.inner_iterations == 2 and len(sc.tasks) == 2
    assert main(["run", str(p), "--out", str(tmp_path / "out"), "--no-video", "--no-figures", "--quiet", "--workers", "1"]) == 0
    assert (tmp_path / "out" / "metrics.json").is_file()


@pytest.mark.parametrize("edit,key", [
    (('steps = 80\n[[task]]', 'steps = 80\nspeed = 3\n[[task]]'), "task[1].speed"),
    (('engine = "analytic"', 'engine = "bullet"'), "plant.engine"),
    (('inner_iterations = 2', 'inner_iterations = -2'), "inner_iterations"),
    (('preset = "stable"', 'preset = "best"'), "controller.preset"),
    (('seeds = [0]', 'seeds = [0]\nfoo = 1'), "foo"),
    (('position = [0.2, 0.1]', 'position = [0.2]'), "task[2].position"),
    (('[plant]', '[plant]\nmodel = "nope.xml"'), "plant.model"),
])
def test_bad_scenario_names_the_key(tmp_path, edit, key):
    p = tmp_path / "s.toml"
    p.write_text(SCENARIO.replace(*edit, 1))
    with pytest.raises(ScenarioError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_scenario(p)


def test_scenario_with_a_malformed_model(tmp_path):
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><body></mujoco>")
    p = tmp_path / "s.toml"
    p.write_text(SCENARIO.replace('[plant]', '[plant]\nmodel = "bad.xml"').replace('engine = "analytic"', 'engine = "mujoco"'))
    with pytest.raises(ScenarioError, match="plant.model"):
        load_scenario(p)


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(SCENARIO.replace("steps = 80", "steps = 0", 1))
    assert main(["run", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lhl-mujoco: error:") and "task[1].steps" in err[0]
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "lifelong", "--seeds", "zero"])
    assert e.value.code == 2
    assert main(["reproduce", "lifelong", "--preset", "nonsense", "--no-video"]) == 2


def test_cli_presets_prints_a_preset_in_full(capsys):
    assert main(["presets", "stable"]) == 0
    out = capsys.readouterr().out
    assert "inner_iterations = 10" in out and "gamma = 0.99" in out


def test_hybrid_study_reports_convergence(tmp_path):
    res = run_study("hybrid", ("stable",), seeds=(0,), workers=1, progress=False, plant="analytic", steps=(1000,), context=False, L_values=(0, 10))
    m = write_run(res, tmp_path, video=False, draw_figures=False)
    conv = m["summary"]["stable"]["convergence"]
    assert set(conv) == {"stable L=0", "stable L=10"}
    for c in conv.values():  # per-seed steps (None where the level is not reached and kept)
        v = c["steps_to_baseline_level"]["values"]
        assert len(v) == 1 and (v[0] is None or 0 <= v[0] < 1000)
    assert "Hybrid learning" in (tmp_path / "report.md").read_text()


def test_scenario_on_another_arm(tmp_path):
    """Any fully actuated MJCF: n, m from the model, g(x) from MuJoCo's mass matrix."""
    from pathlib import Path

    model = Path(__file__).resolve().parents[2] / "models" / "three_link_arm.xml"
    p = tmp_path / "s3.toml"
    p.write_text(f"""
name = "three"
[plant]
model = "{model}"
[controller]
kp = 30.0   # the paper's 100 / 20 are discretely unstable on this lighter arm (kd dt |M^-1| > 2)
kd = 3.0
[[task]]
reference = "sinusoid"
amplitude = [0.5, 0.3, 0.2]
steps = 100
""")
    sc = load_scenario(p)
    assert (sc.n, sc.m, sc.g_source) == (6, 3, "mujoco")
    assert len(sc.config.Q) == 6 and len(sc.config.R) == 3 and len(sc.x0) == 6
    assert main(["run", str(p), "--out", str(tmp_path / "out"), "--quiet", "--workers", "1", "--no-figures"]) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert {r["label"] for r in m["runs"]} == {"stable", "u0"}
    assert all(r["diverged_at"] is None for r in m["runs"])
    # the feed-forward is compared with this arm's own gravity at q = 0 (MuJoCo's qfrc_bias), 3 joints
    g = m["summary"]["three"]["feedforward_at_rest"]["stable"]["gravity"]
    assert len(g) == 3 and g[0] > g[1] > g[2] > 0


def test_cli_internal_error_is_one_line_not_a_traceback(monkeypatch, capsys):
    def boom(args):
        raise KeyError("a bug")

    monkeypatch.delenv("LHL_MUJOCO_TRACEBACK", raising=False)
    from lhl_mujoco.cli import build_parser

    monkeypatch.setattr("lhl_mujoco.cli.build_parser", lambda: _with_handler(build_parser(), "presets", boom))
    assert main(["presets"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("lhl-mujoco: internal error: KeyError") and "Traceback" not in err and "report it" in err


def _with_handler(parser, cmd, handler):
    for action in parser._subparsers._group_actions:
        action.choices[cmd].set_defaults(handler=handler)
    return parser


def test_seed_warning_threshold():
    from lhl_mujoco.analysis.report import seed_warning

    assert "Only 1 seed:" in seed_warning(1) and "n = 1" in seed_warning(1)
    assert seed_warning(2) and seed_warning(3) is None and seed_warning(10) is None
