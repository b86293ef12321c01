"""Issue 13, "any arm": the example scenarios of the other arms load, their u0 gains keep the sampled
loop stable over their reference (the paper's gains do not), and `stable` runs on them without
diverging.  The science (stable beats u0 in every task, 10 seeds) is docs/science-notes.md, rounds 6-7."""
from pathlib import Path

import numpy as np
import pytest

from lhl_mujoco.analysis.metrics import task_metrics
from lhl_mujoco.plants.linear import u0_warning
from lhl_mujoco.plants.model import is_paper_arm
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.schedule import build_schedule
from lhl_mujoco.runs.spec import make_controller, make_plant, run_spec

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
ARMS = {"scenario_three_link.toml": (3, (490.0, 93.4, 61.2), (24.5, 4.67, 3.06)),
        "scenario_heavy_tip.toml": (2, (500.0, 117.6), (25.0, 5.88))}


@pytest.mark.parametrize("name", sorted(ARMS))
def test_arm_scenario_gains_are_sampled_stable_and_the_papers_are_not(name):
    sc = load_scenario(EXAMPLES / name)
    joints, kp, kd = ARMS[name]
    assert sc.model and not is_paper_arm(sc.model) and sc.n == 2 * joints
    assert sc.g_source == "mujoco" and (sc.config.kp, sc.config.kd) == (kp, kd)
    xd = build_schedule(sc.tasks).xd_array()
    assert u0_warning(sc.model, kp, kd, xd, sc.x0) is None
    line = u0_warning(sc.model, 100.0, 20.0, xd, sc.x0)
    assert line is not None and line.startswith("warning: u0 (kp=100, kd=20) makes the sampled loop unstable") and "try kd <=" in line


@pytest.mark.parametrize("name", sorted(ARMS))
def test_stable_and_u0_run_on_the_arm(name):
    sc = load_scenario(EXAMPLES / name)
    sc = sc.replace(tasks=tuple({**t, "steps": 150} for t in sc.tasks))  # short: 3 x 150 steps
    specs, _ = scenario_specs(sc, [0], backend="numpy")
    assert sorted({s.label for s in specs}) == ["stable", "u0"]
    for spec in specs:
        rec = run_spec(spec)
        m = task_metrics(rec)
        assert len(m) == 3 and not any(t["diverged"] for t in m)
        assert all(np.isfinite(t["rms_error"]) for t in m)


@pytest.mark.parametrize("name", sorted(ARMS))
def test_per_joint_gains_reach_u0_and_the_controller(name):
    """The scenario's per-joint gains are the u0 of both the PD context row and the learner."""
    sc = load_scenario(EXAMPLES / name)
    joints, kp, kd = ARMS[name]
    sc = sc.replace(tasks=tuple({**t, "steps": 5} for t in sc.tasks))
    specs, _ = scenario_specs(sc, [0], backend="numpy")
    K = np.hstack([np.diag(kp), np.diag(kd)])
    built = {}
    for spec in specs:
        plant = make_plant(spec)
        built[spec.label] = make_controller(spec, plant, spec.schedule())
    pd, learner = built["u0"], built["stable"]
    np.testing.assert_array_equal(pd.K, K)
    np.testing.assert_array_equal(learner.K0, K)


def test_per_joint_gains_of_the_wrong_length_are_refused(tmp_path):
    text = (EXAMPLES / "scenario_three_link.toml").read_text().replace("kp = [490.0, 93.4, 61.2]", "kp = [490.0, 93.4]")
    text = text.replace('"../models/', f'"{EXAMPLES.parent}/models/')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ValueError, match="controller.kp must have 3 entries"):
        load_scenario(bad)


def test_the_warning_names_per_joint_gains_and_a_scaled_hint():
    sc = load_scenario(EXAMPLES / "scenario_three_link.toml")
    line = u0_warning(sc.model, (100.0, 100.0, 100.0), (20.0, 20.0, 20.0), None, sc.x0)
    assert line.startswith("warning: u0 (kp=(100, 100, 100), kd=(20, 20, 20)) makes the sampled loop unstable")
    assert "try kd <= (" in line and "(the same ratios)" in line
