"""Continual-learning probes (runs/probes.py): a frozen copy leaves the live run alone, is
deterministic, and what it records survives a save / load."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lhl_mujoco.analysis import figures
from lhl_mujoco.analysis.report import write_run
from lhl_mujoco.plants import dynamics
from lhl_mujoco.runs.probes import Prober, frozen_copy, frozen_policy, probe_references, rest_torque, segment
from lhl_mujoco.runs.record import Probes, Record
from lhl_mujoco.runs.spec import RunSpec, make_controller, make_plant, run_spec
from lhl_mujoco.runs.studies import StudyResult, build_specs
from lhl_mujoco.runs.suites import get_suite, suite_schedule

# the quadratic critic runs on numba (fast); 1200-step tasks let the actor learn 200 steps in each
# (its window is task-local [1000, 2000))
SPEC = RunSpec(label="lhl", controller="lifelong-conflict-quadratic", seed=0, suite="conflict", steps=(1200, 1200, 1200),
               probe_every=400, probe_window=(300, 500))


@pytest.fixture(scope="module")
def probed():
    return run_spec(SPEC)


def test_distinct_tasks_share_a_probe():
    tasks, same_as, refs = probe_references(suite_schedule("conflict"), (300, 800))
    assert tasks == [0, 1] and same_as == [0, 1, 0]  # task 3 returns to task 1's reference
    assert len(refs) == 2 and refs[0].shape == (501, 4)
    with pytest.raises(ValueError, match="window"):
        probe_references(suite_schedule("conflict", (500, 500, 500)), (300, 800))


def test_segment_extends_past_both_points():
    s, q = segment([[0.0, 0.0], [1.0, 2.0]], extend=0.25, n=7)
    assert s[0] == -0.25 and s[-1] == 1.25
    np.testing.assert_allclose(q[:, 1], 2 * s)


def test_rest_torque_is_gravity_on_both_plants():
    q = get_suite("conflict").points
    want = dynamics.gravity_torque(q)
    np.testing.assert_allclose(rest_torque(make_plant(RunSpec(label="a", controller="u0")), q), want, atol=1e-6)
    np.testing.assert_allclose(rest_torque(make_plant(RunSpec(label="a", controller="u0", plant="analytic")), q), want)


def test_probes_do_not_change_the_live_run(probed):
    plain = run_spec(dataclasses.replace(SPEC, probe_every=0))
    assert plain.probes is None
    for name in ("x", "u", "feedforward", "td"):
        np.testing.assert_array_equal(getattr(probed, name), getattr(plain, name))


def test_probes_are_deterministic_and_shaped(probed):
    p = probed.probes
    assert list(p.steps) == [0, 400, 800, 1200, 1600, 2000, 2400, 2800, 3200, 3600]
    assert list(p.tasks) == [0, 1] and list(p.same_as) == [0, 1, 0] and list(p.window) == [300, 500]
    assert p.rms.shape == (10, 2) and np.all(np.isfinite(p.rms)) and np.all(p.rms > 0)
    assert list(p.ff_steps) == [1200, 2400, 3600] and p.ff.shape == (3, 61, 2)
    np.testing.assert_allclose(p.gravity, dynamics.gravity_torque(p.ff_q), atol=1e-6)
    np.testing.assert_allclose(p.ff_points, get_suite("conflict").points[:2])
    # nothing learned before the actor's window: the frozen copy is u0 (u_hat = 0), then it moves
    assert p.rms[0, 0] == p.rms[1, 0] == p.rms[2, 0]
    assert p.rms[-1, 0] != p.rms[0, 0]
    again = run_spec(SPEC).probes
    for name in ("rms", "ff", "steps"):
        np.testing.assert_array_equal(getattr(again, name), getattr(p, name))


def test_frozen_copy_is_a_copy():
    sched = SPEC.schedule()
    plant = make_plant(SPEC)
    ctrl = make_controller(SPEC, plant, sched)
    ctrl.W_a[:] = 0.5  # as if learned
    x, xd = np.array([0.3, -0.3, 0.0, 0.0]), np.array([0.3, -0.3, 0.0, 0.0])
    frozen = frozen_copy(ctrl)
    act, ff = frozen_policy(frozen)
    before = ctrl.state_dict()
    np.testing.assert_allclose(ff(xd, xd), ctrl.feedforward(ctrl.augmented(x, xd)))
    for _ in range(5):  # acting on the copy draws no noise from, and moves nothing in, the live one
        act(x, xd, xd)
    frozen.W_a[:] = 0.0
    after = ctrl.state_dict()
    assert after["noise_rng"] == before["noise_rng"]
    np.testing.assert_array_equal(after["W_a"], before["W_a"])
    np.testing.assert_allclose(act(x, xd, xd), ctrl.policy(x, xd)[0] - ctrl.feedforward(ctrl.augmented(x, xd)), atol=1e-12)


def test_prober_scores_a_diverging_probe_nan():
    sched = suite_schedule("conflict", (600, 600, 600))
    plant = make_plant(RunSpec(label="a", controller="u0", plant="analytic"))

    class Wild:
        def act(self, x, xd, xd_next=None):
            return np.array([1e4, -1e4])

    pr = Prober(sched, plant, every=300, window=(0, 100), divergence_state=50.0)
    pr.checkpoint(0, Wild())
    pr.task_end(600, Wild())
    res = pr.result().validate()
    assert np.all(np.isnan(res.rms)) and res.ff.shape == (1, 61, 2)
    short = Prober(suite_schedule("conflict", (200, 200, 200)), plant, every=100)  # tasks shorter than the window
    assert short.window == (100, 200) and short.checkpoints(600) == [0, 100, 200, 300, 400, 500, 600]


def test_record_saves_and_loads_probes(probed, tmp_path):
    path = probed.save_npz(tmp_path / "r.npz")
    back = Record.load_npz(path)
    assert isinstance(back.probes, Probes)
    assert back.probes.names == probed.probes.names
    for name in ("steps", "rms", "ff", "gravity", "ff_q", "same_as", "window"):
        np.testing.assert_array_equal(getattr(back.probes, name), getattr(probed.probes, name))
    plain = dataclasses.replace(probed, probes=None)
    assert Record.load_npz(plain.save_npz(tmp_path / "p.npz")).probes is None


def test_probes_validate_names_the_field(probed):
    bad = dataclasses.replace(probed.probes, rms=probed.probes.rms[:, :1])
    with pytest.raises(ValueError, match="probes.rms"):
        bad.validate()
    with pytest.raises(ValueError, match="same_as"):
        dataclasses.replace(probed, probes=dataclasses.replace(probed.probes, same_as=np.array([0, 1]))).validate()


@pytest.mark.slow
def test_suite_study_writes_the_probe_figures_with_captions(probed, tmp_path, monkeypatch):
    monkeypatch.setattr(figures, "plan_all", lambda *a, **k: [])  # only the probe figures: seconds, not tens
    specs, _ = build_specs("lifelong", ["lifelong-conflict"], [0], suite="conflict")
    assert {s.probe_every for s in specs} == {250}  # the suite study asks for the probes ...
    assert {s.probe_every for s in build_specs("lifelong", ["stable"], [0])[0]} == {0}  # ... the paper's does not
    u0 = dataclasses.replace(SPEC, label="u0 [lhl]", controller="u0", cost_preset="lifelong-conflict-quadratic")
    specs = [SPEC, u0]
    records = [probed, run_spec(u0)]
    fams = {"lhl": {"method": "lhl", "baseline": "lhl", "labels": ["lhl", "u0 [lhl]"], "cost_preset": SPEC.controller}}
    write_run(StudyResult("lifelong", records, specs, fams, {"seeds": [0], "suite": "conflict"}), tmp_path / "run",
              video=False, figure_workers=1)
    report = (tmp_path / "run" / "report.md").read_text()
    for stem in ("lhl_forgetting", "lhl_workspace_feedforward"):
        assert (tmp_path / "run" / f"{stem}.png").is_file() and (tmp_path / "run" / f"{stem}.svg").is_file()
        assert f"![{stem}]({stem}.png)" in report
    for caption in figures.CAPTIONS.values():
        assert f"*{caption}*" in report
    assert Record.load_npz(tmp_path / "run" / "records" / "lhl_lhl_seed0.npz").probes is not None


def _learned(spec, scale):
    sched = spec.schedule()
    plant = make_plant(spec)
    ctrl = make_controller(spec, plant, sched)
    ctrl.W_a[:] = scale * np.random.default_rng(0).standard_normal(ctrl.W_a.shape)  # as if learned
    return sched, ctrl


@pytest.mark.parametrize("scale,limits,bound", [(0.05, None, 1e3), (0.05, 3.0, 1e3), (50.0, None, 2.0), (1e9, None, 1e12)],
                         ids=["learned", "clipped", "out-of-bound", "mujoco-flags-qacc"])
def test_compiled_probe_window_matches_the_python_loop(scale, limits, bound):
    sched, ctrl = _learned(SPEC, scale)
    plant = make_plant(SPEC)
    if limits is not None:  # actuator limits, applied by both loops as MuJoCo would apply them
        plant._limits = (np.full(plant.m, -limits), np.full(plant.m, limits))
    pr = Prober(sched, plant, every=400, window=(300, 500), divergence_state=bound)
    frozen = frozen_copy(ctrl)
    compiled = frozen.compiled_policy()
    assert compiled is not None and pr._native is not None
    for w in pr.windows:
        c0 = plant.clipped
        fast = pr._compiled_track(compiled, w)
        c1 = plant.clipped
        slow = pr._track(frozen_policy(frozen)[0], w)
        assert fast is not None
        if np.isnan(slow):
            assert np.isnan(fast)
        else:
            assert fast == pytest.approx(slow, rel=1e-12, abs=0)
        if limits is not None:
            assert c1 - c0 > 0 and plant.clipped - c1 == c1 - c0  # the same samples clipped
    assert pr.n_compiled == len(pr.windows)
    pr.checkpoint(0, ctrl)  # the checkpoint takes the compiled loop
    assert pr.n_compiled == 2 * len(pr.windows)
    if scale > 1:  # left the bound, or MuJoCo flagged a bad acceleration (PlantDiverged): NaN on both loops
        assert np.all(np.isnan(pr.rms[-1]))


def test_a_fixed_policy_is_probed_once():
    spec = dataclasses.replace(SPEC, controller="u0")
    sched = spec.schedule()
    pr = Prober(sched, make_plant(spec), every=400, window=(300, 500))
    ctrl = make_controller(spec, pr.plant, sched)
    assert ctrl.fixed_policy
    pr.checkpoint(0, ctrl)
    steps = pr.n_probe_steps
    pr.checkpoint(400, ctrl)
    assert pr.n_probe_steps == steps  # reused, not run again
    fresh = Prober(sched, make_plant(spec), every=400, window=(300, 500))
    fresh.checkpoint(400, ctrl)
    np.testing.assert_array_equal(pr.rms[1], fresh.rms[0])
    np.testing.assert_array_equal(pr.rms[0], pr.rms[1])


@pytest.mark.slow
def test_reproduce_probe_every_gives_the_paper_schedule_its_climb(tmp_path):
    """``reproduce lifelong --probe-every N``: the paper's schedule probed, so each operating point of the
    report carries its climb (without it the paper study has no frozen probes and no climb)."""
    import json

    from lhl_mujoco.cli import main

    out = tmp_path / "rest"
    assert main(["reproduce", "lifelong", "--preset", "stable", "--seeds", "1", "--steps", "1300,200,200", "--probe-every", "100",
                 "--no-context", "--no-video", "--no-figures", "--workers", "1", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert "--probe-every 100" in m["command"]
    run = next(r for r in m["runs"] if r["label"] == "stable")
    first = run["operating_points"][0]["climb"]
    assert first is not None and first["climb"] >= 0 and first["lowest"] > 0
    assert "climb in the window" in (out / "report.md").read_text()
