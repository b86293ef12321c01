"""The whole pipeline (arm tool -> run -> metrics -> report, figures, video) on arms that no one here
wrote a scenario for: dm_control's 6-DoF Jaco (no actuators in its file) and a two-joint arm whose
first joint carries no gravity.  Each runs a study and is marked slow; the compiled backend runs them, except where a test names numpy."""
import json
import re
from pathlib import Path

import mediapy
import numpy as np
import pytest

from lhl_mujoco.analysis.rendering import configure_ffmpeg
from lhl_mujoco.cli import main
from lhl_mujoco.cli.arm import DEFAULT_PRESET

YAW_PITCH = Path(__file__).resolve().parents[1] / "data" / "yaw_pitch_arm.xml"
#: the rows of the scenario `lhl-mujoco arm` writes: its default learner, that learner without LHL, u0
ROWS = {DEFAULT_PRESET, f"{DEFAULT_PRESET}-no-lhl", "u0"}


def _scenario(tmp_path, model, steps, seeds=1):
    p = tmp_path / "arm.toml"
    assert main(["arm", str(model), "--scenario", str(p), "--seeds", str(seeds)]) == 0
    p.write_text(re.sub(r"^steps = \d+$", f"steps = {steps}", p.read_text(), flags=re.M))
    return p


def _check_run(out, labels, n_joints, video, figures=True):
    m = json.loads((out / "metrics.json").read_text())
    assert {r["label"] for r in m["runs"]} == set(labels)
    assert all(r["diverged_at"] is None for r in m["runs"])
    assert all(len(r["tasks"]) == 3 and all(np.isfinite(t["rms_error"]) for t in r["tasks"]) for r in m["runs"])
    assert (out / "manifest.json").is_file() and not (out / "INCOMPLETE").exists()
    text = (out / "report.md").read_text()
    assert "### Per task" in text and ">Per task (" in (out / "report.html").read_text()
    pngs = sorted(out.glob("*.png"))
    if figures:
        assert len(pngs) >= 6 and all(p.stat().st_size > 5000 for p in pngs) and (out / "report.html").stat().st_size > 10_000
    else:  # --no-figures: the report says so
        assert not pngs and "`--no-figures`" in text
    rec = np.load(next((out / "records").iterdir()))
    assert rec["x"].shape[1] == 2 * n_joints
    if video:
        configure_ffmpeg()
        frames = mediapy.read_video(str(next(out.glob("*.mp4"))))
        assert frames.shape[0] > 10 and frames.std() > 3
        # the whole arm is in the frame: no lit pixels touch the frame's border
        lit = frames.max(axis=(0, 3)) > 40
        assert lit.any() and not (lit[0].any() or lit[-1].any() or lit[:, 0].any() or lit[:, -1].any())
    return m, text


@pytest.mark.slow
def test_pipeline_on_an_arm_with_a_gravity_free_joint(tmp_path):
    p = _scenario(tmp_path, YAW_PITCH, 80)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet", "--workers", "1", "--backend", "numpy"]) == 0
    _check_run(out, ROWS, 2, video=True)


@pytest.mark.slow
def test_pipeline_on_the_jaco_short(tmp_path, capsys):
    p = _scenario(tmp_path, "jaco", 40)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet", "--workers", "1", "--backend", "numpy", "--no-video",
                 "--no-figures"]) == 0  # the Jaco's figures and video: the next test
    said = capsys.readouterr().out
    assert "changed in memory (the file is not): added 6 torque motors" in said
    _check_run(out, ROWS, 6, video=False, figures=False)


@pytest.mark.slow
def test_pipeline_on_the_jaco_with_video(tmp_path):
    p = _scenario(tmp_path, "jaco", 300, seeds=2)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    _check_run(out, ROWS, 6, video=True)


@pytest.mark.slow
@pytest.mark.parametrize("model", ["jaco", str(YAW_PITCH)], ids=["jaco", "yaw_pitch"])
def test_reproduce_the_conflict_suite_on_another_arm(tmp_path, capsys, model):
    out = tmp_path / "out"
    rc = main(["reproduce", "lifelong", "--suite", "conflict", "--model", model, "--preset", "stable", "--steps", "120,120,120", "--seeds", "1",
               "--no-video", "--no-figures", "--quiet", "--workers", "1", "--out", str(out)])  # compiled: the numpy reference costs 2-4x here
    assert rc == 0
    said = capsys.readouterr().out
    assert "point A = (" in said and "u0: kp = (" in said
    m = json.loads((out / "metrics.json").read_text())
    labels = {r["label"] for r in m["runs"]}
    assert "stable" in labels and "u0 [stable]" in labels and not any("computed-torque" in lab for lab in labels)
    assert "--model" in m["command"] and (out / "continual.md").is_file()
    assert all(r["diverged_at"] is None for r in m["runs"] if r["label"] in ("stable", "u0 [stable]"))


def test_reproduce_model_needs_a_suite(capsys):
    assert main(["reproduce", "lifelong", "--model", "jaco", "--no-video"]) == 2
    assert "--model builds a suite" in capsys.readouterr().err


def test_reproduce_model_lays_an_rbf_actor_over_the_arms_points():
    from lhl_mujoco.cli.arm import rbf_overrides
    from lhl_mujoco.cli.reproduce import arm_settings
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.runs.suites import arm_suite
    _, _, ov, lines, steps = arm_settings(str(YAW_PITCH), "conflict", (100, 100, 100), ["stable", "lifelong-rbf"], settle=False)
    from lhl_mujoco.plants.arms import actuated, holding_torques
    pts = arm_suite("conflict", str(YAW_PITCH)).points[:2]
    mj = actuated(str(YAW_PITCH))
    want = rbf_overrides(get_preset("lifelong-rbf"), pts, [holding_torques(mj, q) for q in pts])
    assert want and set(want) <= set(ov) and any("RBF lattice" in line for line in lines)
    _, _, ov, _, _ = arm_settings(str(YAW_PITCH), "conflict", (100, 100, 100), ["stable"], settle=False)
    assert not any(k.startswith("actor.") for k, _ in ov)


def test_reproduce_model_lengthens_the_tasks_as_the_arm_tool_does():
    """Without --steps, ``reproduce --suite conflict --model`` lays the tasks out as ``lhl-mujoco arm``
    writes them (D41): each noise-free tail starts a settling margin after the probing noise."""
    from lhl_mujoco.cli.arm import settled_gains
    from lhl_mujoco.cli.reproduce import arm_settings
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.plants.arms import actuated
    from lhl_mujoco.runs.suites import SUITES, arm_suite
    base = SUITES["conflict"].steps
    _, _, _, lines, steps = arm_settings(str(YAW_PITCH), "conflict", base, ["lifelong-rbf"])
    s = arm_suite("conflict", str(YAW_PITCH))
    _, margin, want, _ = settled_gains(actuated(str(YAW_PITCH)), s, s.points[sorted(set(s.distinct))], get_preset("lifelong-rbf"), base=base)
    assert steps == want and steps != tuple(base) and margin > 0
    assert any("D41" in line and str(margin) in line for line in lines)
    assert arm_settings(str(YAW_PITCH), "conflict", base, ["lifelong-rbf"], settle=False)[4] == tuple(base)


def test_an_arm_tracked_to_mrad_reads_with_two_significant_digits():
    """The Jaco's tails (0.0031 against u0's 0.0045) must not read 0.003 against 0.005 in the report's
    per-task table and verdict; errors of 0.01 and above keep three decimals, as before."""
    from lhl_mujoco.analysis.report import _pm
    from lhl_mujoco.analysis.verdict import error_decimals
    assert [error_decimals(x) for x in (0.0031, 0.0453, 0.111, 0.00072, 0.0, None, float("nan"))] == [4, 3, 3, 5, 3, 3, 3]
    assert _pm({"mean": 0.00313, "sd": 0.00002, "n": 10}, None) == "0.0031 ± 0.0000 (n = 10)"
    assert _pm({"mean": 0.0453, "sd": 0.0011, "n": 10}, None) == "0.045 ± 0.001 (n = 10)"
    assert _pm({"mean": 0.00313, "sd": 0.00002, "n": 10}) == "0.003 ± 0.000 (n = 10)"  # an explicit spec stays
