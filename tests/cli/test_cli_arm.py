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
    steps = tuple(t["steps"] for t in sc.tasks)
    assert steps == (3600, 3600, 4000)  # the suite's 3000 / 3000 / 4000, tasks 1-2 lengthened by a period for D41's margin
    np.testing.assert_allclose(xd, suite_schedule("conflict", steps, model="jaco").xd_array(), atol=1e-12)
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
    (["arm", "jaco", "--settle", "-1"], "--settle"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, needle, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_the_rbf_lattice_covers_both_sweeps_and_stays_small():
    from lhl_mujoco.cli.arm import MAX_RBF_CENTRES, RBF_MARGIN, rbf_lattice
    from lhl_mujoco.plants.arms import SUITE_AMPLITUDE
    pts = np.array([[0.3, -0.3], [1.6, 1.2]])
    grid, (low, high), width = rbf_lattice(pts)
    assert grid == 5 and low <= -0.3 - SUITE_AMPLITUDE - RBF_MARGIN + 0.01 and high >= 1.6 + SUITE_AMPLITUDE + RBF_MARGIN - 0.01
    assert width == pytest.approx(2 / 3 * (high - low) / (grid - 1), rel=1e-2)
    for nq, expect in ((3, 5), (4, 5), (5, 3), (6, 3), (7, 2)):
        g, _, _ = rbf_lattice(np.zeros((2, nq)))
        assert g == expect and (g ** nq <= MAX_RBF_CENTRES or g == 2)


def test_the_default_learner_gets_its_lattice_and_its_no_lhl_row(jaco_scenario):
    from lhl_mujoco.cli.arm import DEFAULT_PRESET, rbf_lattice
    sc = load_scenario(jaco_scenario)
    assert sc.preset == DEFAULT_PRESET and sc.compare == (f"{DEFAULT_PRESET}-no-lhl",) and sc.context
    grid, rng, width = rbf_lattice(arm_suite("conflict", "jaco").points[:2])
    a = sc.config.actor
    assert (a.inputs, a.rbf_grid, a.rbf_range, a.rbf_width) == ("rbf", grid, rng, width)
    assert a.alpha_u > 1 and a.error_clip == 3.0  # six joints: a larger gain; the Jaco's torques swing less than the paper arm's
    assert "centres per joint (3^6 = 729 in all)" in jaco_scenario.read_text()


def test_another_preset_is_written_as_asked_and_a_bad_one_refused(tmp_path, capsys, monkeypatch):
    out = tmp_path / "yp.toml"
    assert main(["arm", str(YAW_PITCH), "--scenario", str(out), "--preset", "stable"]) == 0
    sc = load_scenario(out)
    assert sc.preset == "stable" and sc.compare == ("stable-no-lhl",) and "[controller.actor]" not in out.read_text()
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["arm", str(YAW_PITCH), "--preset", "stabel"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--preset: unknown preset 'stabel'; did you mean 'stable'?" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["yp.toml"]  # nothing else written


def test_the_actor_gain_keeps_the_presets_rate_per_step_on_any_lattice():
    from lhl_mujoco.cli.arm import _phi2, _rate, rbf_alpha, rbf_lattice
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.runs.suites import get_suite
    c = get_preset("lifelong-rbf")
    a = c.actor
    paper = get_suite("conflict").points[:2]
    assert rbf_alpha(c, paper, (a.rbf_grid, a.rbf_range, a.rbf_width)) == pytest.approx(a.alpha_u, rel=1e-2)
    target = _rate(a.alpha_u, _phi2(paper, a.rbf_grid, a.rbf_range, a.rbf_width))
    for pts in (np.array([[0.65, -0.4, -0.29], [2.13, 0.87, -0.19]]), np.linspace(0.5, 2.5, 12).reshape(2, 6)):
        lat = rbf_lattice(pts)
        alpha = rbf_alpha(c, pts, lat)
        assert alpha > a.alpha_u  # more joints, smaller |phi|^2, a larger gain for the same rate
        assert _rate(alpha, _phi2(pts, *lat)) == pytest.approx(target, rel=5e-3)


def test_the_clip_scales_with_the_arms_torque_swing():
    from lhl_mujoco.cli.arm import rbf_clip
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.plants.arms import actuated, holding_torques
    from lhl_mujoco.runs.suites import get_suite
    c = get_preset("lifelong-rbf")
    paper = actuated("paper")
    tau = [holding_torques(paper, p) for p in get_suite("conflict").points[:2]]
    assert rbf_clip(c, tau) == pytest.approx(c.actor.error_clip, rel=1e-2)
    assert rbf_clip(c, 2 * np.asarray(tau)) == pytest.approx(2 * c.actor.error_clip, rel=1e-2)
    assert rbf_clip(c, 0.1 * np.asarray(tau)) == c.actor.error_clip  # never lowered


def test_an_arm_with_dry_friction_gets_the_velocity_block_and_one_without_does_not(jaco_scenario, tmp_path):
    """D39: the Jaco (friction loss 1-2 N m) gets actor.velocity_features with its reason in the file;
    the yaw-pitch arm (no friction loss) does not, and its actor is D36's as before."""
    from lhl_mujoco.cli.arm import _phi2, rbf_lattice, rbf_velocity
    from lhl_mujoco.runs.suites import get_suite
    a = load_scenario(jaco_scenario).config.actor
    pts = arm_suite("conflict", "jaco").points[:2]
    v0, scale = a.velocity_features
    peak = 0.2 * get_suite("conflict").tasks[0].frequency
    assert v0 == pytest.approx(0.1 * peak, rel=1e-2)
    block = 6 * scale ** 2 * (np.tanh(peak / v0) ** 2 + peak ** 2)  # the block's |.|^2 at the peak speed
    assert block == pytest.approx(_phi2(pts, *rbf_lattice(pts)), rel=1e-2)
    assert "velocity_features = [" in jaco_scenario.read_text() and "dry friction" in jaco_scenario.read_text()
    yp = actuated(str(YAW_PITCH))
    assert not np.any(yp.dof_frictionloss > 0) and rbf_velocity(yp, pts, rbf_lattice(pts)) == ()
    out = tmp_path / "yp.toml"
    assert main(["arm", str(YAW_PITCH), "--scenario", str(out)]) == 0
    assert load_scenario(out).config.actor.velocity_features == () and "velocity_features" not in out.read_text()


@pytest.mark.parametrize("model", ["seven_link_arm.xml", "three_link_arm.xml"])
def test_u0s_gains_are_stable_wherever_the_run_checks_them(tmp_path, model):
    """The gains are proposed over the whole reference, not the two points alone: the run's own check
    (u0_warning, every 100th reference pose and x0) finds u0's sampled loop stable. On the 7-DoF chain
    the points' gains were unstable in task 2 (|lambda| 1.12), and every learning row diverged there."""
    from lhl_mujoco.plants.linear import u0_warning

    out = tmp_path / "s.toml"
    assert main(["arm", str(Path(__file__).resolve().parents[2] / "models" / model), "--scenario", str(out), "--seeds", "1"]) == 0
    sc = load_scenario(out)
    specs, _ = scenario_specs(sc, [0])
    assert u0_warning(sc.model, sc.config.kp, sc.config.kd, specs[0].schedule().xd_array(), sc.x0) is None


def test_settle_steps_are_time_constants_of_the_slowest_mode():
    """D41's margin: n time constants of the mode with |lambda| = rho (tau = -1/ln rho samples), rounded up
    to 100, capped; an unstable loop gets the cap."""
    from lhl_mujoco.cli.arm import MAX_SETTLE, settle_steps
    assert settle_steps(0.99) == 400  # tau 99.5: 4 tau = 398
    assert settle_steps(0.9754) == 200 and settle_steps(0.5) == 100 and settle_steps(0.0) == 0
    assert settle_steps(0.99, n_tau=1.0) == 100 and settle_steps(np.exp(-1.0 / 50.0), every=1) == 200
    assert settle_steps(0.9999) == MAX_SETTLE and settle_steps(1.05) == MAX_SETTLE


def test_tasks_are_lengthened_only_where_the_tail_would_meet_the_noise():
    from lhl_mujoco.cli.arm import task_steps
    from lhl_mujoco.core.presets import get_preset
    c = get_preset("lifelong-rbf")  # noise in each task's first 2000 steps
    assert (c.noise_steps, c.noise_per_task) == (2000, True)
    assert task_steps(c, 0) == (3000, 3000, 4000)  # --settle 0: the suite's layout
    assert task_steps(c, 400) == (3400, 3400, 4000)  # task 3 has 1000 steps between the noise and its tail already
    assert task_steps(c, 1500) == (4500, 4500, 4500)
    # by whole periods: the next task's blend starts from this task's centre
    assert task_steps(c, 400, period=600) == (3600, 3600, 4000) and task_steps(c, 1500, period=600) == (4800, 4800, 4600)
    once = c.replace(noise_per_task=False)  # the noise in task 1 only
    assert task_steps(once, 400) == (3400, 3000, 4000)


def test_each_tail_starts_the_margin_after_the_noise_stops(jaco_scenario, tmp_path):
    """The tail (the reports' last 1000 steps) of every task starts at least 4 time constants of u0's slowest
    sampled-loop mode after the probing noise's window, with the eigenvalues at the run's own poses, so
    u0 alone (no noise) and the learner are scored on steps the noise no longer reaches; the file says so.
    ``--settle 0`` writes the suite's layout (the tail starts as the noise stops)."""
    from lhl_mujoco.plants.linear import check_pd
    sc = load_scenario(jaco_scenario)
    specs, _ = scenario_specs(sc, [0])
    xd = specs[0].schedule().xd_array()
    rho = check_pd(actuated("jaco"), sc.config.kp, sc.config.kd, np.vstack([sc.x0[:6], xd[::100, :6]])).rho
    for t in sc.tasks:
        gap = t["steps"] - sc.config.noise_steps - 1000
        assert gap >= 4 * (-1.0 / np.log(rho)) and gap >= 100
    text = jaco_scenario.read_text()
    assert "D41" in text and "# probing noise in the first 2000 steps, then 600 without it" in text
    period = 2 * np.pi / sc.tasks[0]["frequency"] / 0.01  # tasks 1-2 end at their centre: whole periods
    assert all(abs(t["steps"] / period - round(t["steps"] / period)) < 1e-9 for t in sc.tasks[:2])
    assert np.abs(np.diff(xd[:, :6], axis=0)).max() < 0.02  # no jump at a switch (0.17 rad with 3400-step tasks); the blend 0.0095 a step
    out = tmp_path / "s0.toml"
    assert main(["arm", str(YAW_PITCH), "--scenario", str(out), "--settle", "0"]) == 0
    assert [t["steps"] for t in load_scenario(out).tasks] == [3000, 3000, 4000]
