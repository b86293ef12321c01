"""The control-callback route equals the data.ctrl route bit for bit, and fails cleanly."""
import mujoco
import numpy as np
import pytest

from lhl_mujoco import ARM_XML
from lhl_mujoco.errors import PlantDiverged, StateError
from lhl_mujoco.plants.callback import control_callback, installed
from lhl_mujoco.plants.plant import MujocoPlant

X0 = np.array([0.0, 1.0, 1.0, 0.0])
STEPS = 300


class CountingPolicy:
    """Nonlinear, time-varying state feedback that records every call."""

    def __init__(self, fail_at=None, exc=None):
        self.calls = []
        self.fail_at, self.exc = fail_at, exc

    def __call__(self, t, x):
        self.calls.append((t, x.copy()))
        if self.fail_at is not None and len(self.calls) > self.fail_at:
            raise self.exc
        return np.array([-60 * np.sin(x[0]) - 12 * x[2] * abs(x[2]) + 5 * np.cos(2 * t),
                         -30 * np.tanh(x[1]) - 6 * x[3] + x[0] * x[3]])


def ctrl_route(steps=STEPS):
    plant, policy = MujocoPlant(integrator="rk4", x0=X0), CountingPolicy()
    xs, us = [plant.state], []
    for _ in range(steps):
        us.append(policy(plant.time, plant.state))
        xs.append(plant.step(us[-1]))
    return np.array(xs), np.array(us), plant


def test_callback_route_is_bitwise_identical_to_ctrl_route_under_rk4():
    xs_ref, us_ref, _ = ctrl_route()
    plant, policy = MujocoPlant(integrator="rk4", x0=X0), CountingPolicy()
    xs, us = [plant.state], []
    with plant.controlled_by(policy) as cb:
        assert installed()
        for k in range(STEPS):
            xs.append(cb.step() if k % 2 else plant.step())  # both forms
            us.append(cb.last_control)
    assert not installed()
    assert np.array_equal(np.array(xs), xs_ref)
    assert np.array_equal(np.array(us), us_ref)
    # once per sample (not 4 times per RK4 step), at the state and time of the sample's start
    assert len(policy.calls) == cb.n_calls == cb.samples == STEPS
    assert np.array_equal(np.array([x for _, x in policy.calls]), xs_ref[:-1])
    assert [t for t, _ in policy.calls][:3] == [0.0, 0.01, 0.02]


def test_bare_context_manager_with_substeps(tmp_path):
    xml = ARM_XML.read_text().replace('timestep="0.01"', 'timestep="0.005"')
    path = tmp_path / "arm_half_step.xml"
    path.write_text(xml)
    plant = MujocoPlant(path, expect_joints=2)
    assert plant.substeps == 2
    policy = CountingPolicy()
    ref = MujocoPlant(path, expect_joints=2)
    with plant.controlled_by(policy):
        for _ in range(20):
            x = plant.step()
    assert len(policy.calls) == 20  # once per 10 ms sample, not per mj_step
    ref_policy = CountingPolicy()
    for _ in range(20):
        y = ref.step(ref_policy(ref.time, ref.state))
    assert np.array_equal(x, y)


def test_policy_exception_is_reraised_and_data_restored():
    plant = MujocoPlant(x0=X0)
    policy = CountingPolicy(fail_at=5, exc=KeyError("controller lost its weights"))
    with plant.controlled_by(policy) as cb:
        for _ in range(5):
            cb.step()
        d = plant.data
        before = {k: np.copy(getattr(d, k)) for k in ("qpos", "qvel", "act", "ctrl", "time")}
        with pytest.raises(KeyError, match="controller lost its weights"):
            cb.step()
        for k, v in before.items():
            assert np.array_equal(getattr(d, k), v), k
        assert mujoco.get_mjcb_control() is None  # removed at once, not only on exit
        assert not cb.active
        with pytest.raises(StateError, match="not installed"):
            cb.step()
    assert mujoco.get_mjcb_control() is None
    mujoco.MjModel.from_xml_path(str(ARM_XML))  # compiling works again


def test_bad_policy_output_is_named():
    plant = MujocoPlant(x0=X0)
    with plant.controlled_by(lambda t, x: np.zeros(3)) as cb:
        with pytest.raises(ValueError, match="policy control must have 2 entries, got 3"):
            cb.step()
    with plant.controlled_by(lambda t, x: np.array([np.nan, 0.0])) as cb:
        with pytest.raises(ValueError, match="policy control contains NaN"):
            cb.step()
    assert np.array_equal(plant.state, X0) and plant.time == 0.0


def test_exception_in_the_with_body_still_removes_the_callback():
    plant = MujocoPlant()
    with pytest.raises(ZeroDivisionError):
        with plant.controlled_by(CountingPolicy()):
            raise ZeroDivisionError("in the body")
    assert mujoco.get_mjcb_control() is None


def test_nesting_is_refused():
    plant = MujocoPlant()
    other = MujocoPlant()
    with plant.controlled_by(CountingPolicy()):
        with pytest.raises(StateError, match="already installed"):
            with control_callback(other.model, other.data, CountingPolicy()):
                pass
        with pytest.raises(StateError, match="already controlled"):
            with plant.controlled_by(CountingPolicy()):
                pass
        assert installed()  # the outer one is untouched
    assert not installed()


def test_compiling_inside_fails_and_after_exit_works():
    plant = MujocoPlant()
    with plant.controlled_by(CountingPolicy()):
        with pytest.raises(ValueError, match="Python exception raised"):
            mujoco.MjModel.from_xml_path(str(ARM_XML))
        with pytest.raises(StateError, match="while a MuJoCo control callback is installed"):
            MujocoPlant()
    assert MujocoPlant().model.nu == 2


def test_other_data_and_forward_calls_leave_ctrl_alone():
    plant = MujocoPlant(x0=X0)
    scratch = mujoco.MjData(plant.model)
    policy = CountingPolicy()
    with plant.controlled_by(policy) as cb:
        mujoco.mj_forward(plant.model, scratch)
        plant.reset(X0)  # runs mj_forward on the plant's data
        assert policy.calls == [] and np.array_equal(plant.data.ctrl, np.zeros(2))
        cb.step()
        g = plant.input_matrix()  # safe while the callback is installed
    assert len(policy.calls) == 1 and g.shape == (4, 2)


def test_conftest_guard_catches_and_clears_a_leaked_callback(pytester):
    from pathlib import Path

    pytester.makeconftest((Path(__file__).resolve().parents[1] / "conftest.py").read_text())
    pytester.makepyfile(test_leak="""
        import mujoco

        def test_leaks():
            mujoco.set_mjcb_control(lambda m, d: None)

        def test_after():
            assert mujoco.get_mjcb_control() is None
    """)
    outcome = pytester.runpytest_inprocess("-p", "no:cacheprovider")
    outcome.assert_outcomes(passed=2, errors=1)
    outcome.stdout.fnmatch_lines(["*left a MuJoCo control callback installed*"])
    assert mujoco.get_mjcb_control() is None


def test_divergence_inside_the_callback_route_keeps_the_last_good_state():
    """A blow-up under the callback: PlantDiverged with the pre-step state and time (read from the
    snapshot the callback shares with the plant), the data restored, as on the data.ctrl route."""
    plant = MujocoPlant(x0=X0)
    calls = []

    def policy(t, x):
        calls.append(t)
        return np.array([1.0, 1.0]) if len(calls) < 3 else np.array([1e300, 1e300])

    with plant.controlled_by(policy) as cb:
        cb.step()
        cb.step()
        good, t = plant.state, plant.time
        with pytest.raises(PlantDiverged, match="diverged") as info:
            cb.step()
    assert np.array_equal(plant.state, good) and plant.time == t
    assert np.array_equal(info.value.state, good) and info.value.time == t
    assert not installed()


def test_state_buffer_is_checked():
    plant = MujocoPlant()
    with pytest.raises(ValueError, match="state_buffer"):
        control_callback(plant.model, plant.data, lambda t, x: np.zeros(2), state_buffer=np.zeros(3))


class _NoTrace:
    """The same controller seen through a learn() without ``trace=``: rollout's dict route."""

    def __init__(self, ctrl):
        self._c = ctrl
        self.Q, self.R = ctrl.Q, ctrl.R

    def act(self, x, xd, xd_next=None):
        return self._c.act(x, xd, xd_next)

    def learn(self, x, xd, u, x_next, xd_next):
        return self._c.learn(x, xd, u, x_next, xd_next)

    def task_switch(self):
        self._c.task_switch()


def _records_equal(a, b):
    from lhl_mujoco.runs.record import OPTIONAL_TRACES

    for f in ("x", "xd", "u", "cost", "task") + OPTIONAL_TRACES:
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    # meta['native_loop']: whether the compiled closed loop ran (on the callback route, for an LHLController)
    assert a.diverged_at == b.diverged_at
    assert {k: v for k, v in a.meta.items() if k != "native_loop"} == {k: v for k, v in b.meta.items() if k != "native_loop"}


@pytest.mark.parametrize("preset, steps", [("stable", (120, 120, 120)), ("paper-hybrid", (60, 60, 60))])
def test_rollout_routes_record_the_same_bits(preset, steps, monkeypatch):
    """rollout's lean loop: learn(..., trace=) and the returned dict, data.ctrl and the callback,
    give the same trajectories and traces bit for bit (paper-hybrid also diverges, at the same
    step with the same reason); every trace is recorded.  The Python routes: the compiled closed
    loop (equal up to rounding) is checked against them in tests/backends/test_native_loop.py."""
    from lhl_mujoco.core.controller import LHLController
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.runs import rollout as rollout_mod
    from lhl_mujoco.runs.rollout import rollout
    from lhl_mujoco.runs.schedule import paper_schedule

    monkeypatch.setattr(rollout_mod, "NATIVE", False)

    sched = paper_schedule(steps)
    cfg = get_preset(preset)
    recs = []
    for wrap, cb in ((False, False), (True, False), (False, True), (True, True)):
        plant = MujocoPlant()
        ctrl = LHLController(cfg, plant, 0)
        recs.append(rollout(plant, _NoTrace(ctrl) if wrap else ctrl, sched, callback_route=cb))
    for r in recs[1:]:
        _records_equal(recs[0], r)
    r = recs[0]
    valid = r.valid_steps
    assert valid > 0
    for name in ("td", "critic_norm", "actor_norm", "replay_rank", "inner_iterations", "u_tilde", "feedforward"):
        assert np.all(np.isfinite(getattr(r, name)[:valid])), name
    if preset == "paper-hybrid":
        assert r.diverged_at is not None and r.meta["divergence_reason"]


def test_the_callback_unsets_itself_only_for_the_rest_of_a_sample():
    """After latching, the callback unsets itself (ctrl holds u through the later RK4 stages) and
    step() sets it again: installed between samples and while the policy runs."""
    plant = MujocoPlant(integrator="rk4", x0=X0)
    seen = []

    def policy(t, x):
        seen.append(installed())
        return np.array([1.0, -1.0])

    with plant.controlled_by(policy) as cb:
        for _ in range(3):
            cb.step()
            assert installed()
            assert np.array_equal(plant.data.ctrl, [1.0, -1.0])
    assert seen == [True] * 3 and not installed()


def test_suspended_lets_another_plant_step_without_firings():
    """cb.suspended(): a probe's plant steps with no firing of the loop's callback (4 Python calls per
    RK4 step otherwise); the callback is set again after, and the loop's next sample is unchanged."""
    plant = MujocoPlant()
    other = MujocoPlant()
    fired = []
    with control_callback(plant.model, plant.data, lambda t, x: fired.append(t) or np.zeros(2)) as cb:
        cb.step()
        calls = []
        orig = cb._callback
        cb._fn = lambda m, d: (calls.append(1), orig(m, d))[1]  # count the firings
        mujoco.set_mjcb_control(cb._fn)
        other.step(np.zeros(2))
        assert len(calls) == 4  # RK4: one firing per stage, each ignored
        calls.clear()
        with cb.suspended():
            assert mujoco.get_mjcb_control() is None
            for _ in range(3):
                other.step(np.zeros(2))
        assert not calls and mujoco.get_mjcb_control() is cb._fn
        cb.step()
        assert len(fired) == 2
    assert not installed()
