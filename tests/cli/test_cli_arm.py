"""``lhl-mujoco arm MODEL``: the inspection, the scenario it writes (which ``load_scenario`` takes as
it is and which is the conflict suite for that arm), and its refusals."""
from pathlib import Path

import numpy as np
import pytest

from lhl_mujoco.cli import main
from lhl_mujoco.plants.arms import actuated, check_x0
from lhl_mujoco.runs.scenario import load_scenario, scenario_specs
from lhl_mujoco.runs.suites import arm_suite, suite_schedule

YAW_PITCH = Path(__file__).resolve().parents[1] / "data" / "yaw_pitch_arm.xml"


@pytest.fixture(scope="module")
def jaco_scenario(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm") / "jaco.toml"
    rc = main(["arm", "jaco", "--scenario", str(out), "--seeds", "3"])
    assert rc == 0
    return out


def test_the_scenario_is_the_conflict_suite_at_the_arms_points(jaco_scenario):
    sc = load_scenario(jaco_scenario)
    assert (sc.n, sc.m, sc.g_source, sc.seeds) == (12, 6, "mujoco", (0, 1, 2))
    assert sc.model_changes and sc.model.endswith("jaco_arm.xml")
    specs, _ = scenario_specs(sc, [0])
    xd = specs[0].schedule().xd_array()
    np.testing.assert_allclose(xd, suite_schedule("conflict", (3000, 3000, 4000), model="jaco").xd_array(), atol=1e-12)
    np.testing.assert_allclose(sc.x0, xd[0], atol=1e-12)  # x0 = x_d(0)
    check_x0(actuated("jaco"), sc.x0)
    suite = arm_suite("conflict", "jaco")
    np.testing.assert_allclose([t["offset"] for t in sc.tasks], suite.points, atol=5e-4)
    cfg = sc.config
    assert len(cfg.kp) == len(cfg.kd) == 6 and cfg.noise_std > 1 and len(cfg.Q) == 12 and len(cfg.R) == 6


def test_the_scenario_says_what_was_chosen_and_why(jaco_scenario):
    text = jaco_scenario.read_text()
    for needle in ("changed in memory: added 6 torque motors", "timestep 0.002 -> 0.01 s", "Sobol", "D29 rule",
                   "holding torque at the point", 'model = "jaco"', "blend = 3.0"):
        assert needle in text, needle


def test_the_inspection_is_printed_and_an_existing_scenario_is_kept(jaco_scenario, capsys):
    before = jaco_scenario.read_text()
    assert main(["arm", "jaco", "--scenario", str(jaco_scenario)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists; pass --force" in err[0]
    assert jaco_scenario.read_text() == before
    assert main(["arm", "jaco", "--inspect-only"]) == 0
    out = capsys.readouterr().out
    for needle in ("joint_2        hinge  [0.82, 5.46]", "contacts: 41 geom pairs", "A = [", "B = [", "holding torque", "u0: kp = ["):
        assert needle in out, needle


def test_a_path_is_written_relative_to_the_scenario(tmp_path):
    model = tmp_path / "arms" / "yp.xml"
    model.parent.mkdir()
    model.write_text(YAW_PITCH.read_text())
    out = tmp_path / "scen" / "yp.toml"
    out.parent.mkdir()
    assert main(["arm", str(model), "--scenario", str(out)]) == 0
    assert 'model = "../arms/yp.xml"' in out.read_text()
    sc = load_scenario(out)
    assert Path(sc.model) == model.resolve() and sc.n == 4


@pytest.mark.parametrize("argv,needle", [
    (["arm", "nope.xml"], "MJCF model file not found"),
    (["arm", "package://no_such_pkg/a.xml"], "no installed Python package"),
    (["arm", "jaco", "--seeds", "0"], "--seeds"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, needle, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert list(tmp_path.iterdir()) == []  # nothing written
