"""dm_control environments: deterministic, the paper's reward, named errors."""
import os

import numpy as np
import pytest
from dm_control.rl import control

from lhl_mujoco import envs
from lhl_mujoco.plants.plant import MujocoPlant
from lhl_mujoco.runs import schedule as trajectories


def run(env, actions):
    ts = env.reset()
    obs, rewards = [ts.observation], []
    for a in actions:
        ts = env.step(a)
        obs.append(ts.observation)
        rewards.append(ts.reward)
    return obs, rewards, ts


def test_load_track_spec():
    env = envs.load("track")
    assert isinstance(env, control.Environment)
    assert env.control_timestep() == pytest.approx(0.01)
    assert env.physics.timestep() == pytest.approx(0.01)
    spec = env.action_spec()
    # finite bounds, the Gymnasium env's: the MJCF's motors have no ctrlrange, so +-DEFAULT_ACTION_BOUND
    from lhl_mujoco.envs.task import DEFAULT_ACTION_BOUND

    assert spec.shape == (2,) and np.all(spec.minimum == -DEFAULT_ACTION_BOUND) and np.all(spec.maximum == DEFAULT_ACTION_BOUND)
    assert list(env.observation_spec()) == ["position", "velocity", "reference", "error"]
    ts = env.reset()
    assert np.array_equal(np.r_[ts.observation["position"], ts.observation["velocity"]], envs.PAPER_X0)
    assert np.allclose(ts.observation["reference"], [0.0, 1.0, 1.0, -0.25])
    assert np.allclose(ts.observation["error"], [0.0, 0.0, 0.0, 0.25])


def test_same_seed_same_episode():
    actions = np.random.default_rng(0).normal(scale=3.0, size=(60, 2))
    a = run(envs.load("track", seed=7, perturbation=0.2, steps=60), actions)
    b = run(envs.load("track", seed=7, perturbation=0.2, steps=60), actions)
    c = run(envs.load("track", seed=8, perturbation=0.2, steps=60), actions)
    for oa, ob in zip(a[0], b[0]):
        for k in oa:
            assert np.array_equal(oa[k], ob[k])
    assert a[1] == b[1]
    assert not np.array_equal(a[0][0]["position"], c[0][0]["position"])


def test_reward_is_minus_the_stage_cost():
    Q, R = np.diag([1.0, 2.0, 3.0, 4.0]), 0.5 * np.eye(2)
    env = envs.load("track", steps=20, Q=Q, R=R)
    ts = env.reset()
    rng = np.random.default_rng(1)
    for _ in range(20):
        e, u = ts.observation["error"], rng.normal(size=2)
        ts = env.step(u)
        assert ts.reward == pytest.approx(-(e @ Q @ e + u @ R @ u), rel=1e-12)
    assert ts.last() and ts.discount == 1.0
    default = envs.load("track", steps=3)
    ts = default.reset()
    e, u = ts.observation["error"], np.array([1.0, -2.0])
    assert default.step(u).reward == pytest.approx(-(e @ e + 0.01 * u @ u))


def test_episode_follows_the_schedule_and_matches_the_plant():
    env = envs.load("track", steps=50)
    xd = trajectories.single_task_schedule(50).xd_array()
    plant = MujocoPlant(x0=envs.PAPER_X0)
    ts, k = env.reset(), 0
    while not ts.last():
        u = -np.array([[100, 0, 20, 0], [0, 100, 0, 20]]) @ ts.observation["error"]
        assert np.array_equal(ts.observation["reference"], xd[k])
        ts, k = env.step(u), k + 1
        x = plant.step(u)
        assert np.array_equal(np.r_[ts.observation["position"], ts.observation["velocity"]], x)
    assert k == 50


def test_multitask_length_and_switch():
    env = envs.load("multitask", steps=(5, 5, 5))
    sched = trajectories.paper_schedule((5, 5, 5))
    n, ts = 0, env.reset()
    refs = [ts.observation["reference"]]
    while not ts.last():
        ts = env.step(np.zeros(2))
        refs.append(ts.observation["reference"])
        n += 1
    assert n == 15
    assert np.array_equal(np.array(refs), sched.xd_array())


def test_errors_are_named():
    with pytest.raises(ValueError, match="unknown environment 'cartpole'; available: track, multitask"):
        envs.load("cartpole")
    with pytest.raises(ValueError, match="Q must be 4x4"):
        envs.load("track", Q=np.eye(3))
    env = envs.load("track", steps=5)
    env.reset()
    with pytest.raises(ValueError, match=r"action must have shape \(2,\), got \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match=r"action must have shape \(2,\), got \(1, 2\)"):
        env.step(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="action contains NaN"):
        env.step([np.nan, 0.0])


@pytest.mark.parametrize("name", envs.ENV_NAMES)
def test_physics_error_ends_the_episode(name):
    # bounds this wide let an action beyond mjMAXVAL through (the default 500 N m clips it)
    env = envs.load(name, steps=(20, 20, 20) if name == "multitask" else 20, action_bound=1e12)
    env.reset()
    env.step(np.zeros(2))
    with pytest.raises(envs.PhysicsError):
        env.step(np.array([1e12, -1e12]))  # beyond mjMAXVAL: MuJoCo flags BADCTRL and resets its data
    ts = env.step(np.zeros(2))  # never continues from the reset state: a new episode starts
    assert ts.first() and np.allclose(ts.observation["position"], [0.0, 1.0])


@pytest.mark.parametrize("key,value,match", [("R", [-1, -1], "R must be positive definite"), ("R", [0, 1], "R must be positive definite"),
                                             ("Q", [1, 1, -1, 1], "Q must be positive semidefinite"),
                                             ("Q", [[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "Q must be symmetric"),
                                             ("R", [1.0, np.nan], "NaN")])
def test_bad_weights_refused(key, value, match):
    with pytest.raises(ValueError, match=match):
        envs.load("track", **{key: value})


def test_one_task_two_adapters():
    """dm_control's TrackingTask and the Gymnasium env both run a TrackingEpisode: same reward,
    same terms."""
    dmc = envs.load("track", steps=5, Q=np.diag([1.0, 2.0, 3.0, 4.0]))
    gym_env = envs.ArmTrackEnv(schedule="single", steps=5, Q=np.diag([1.0, 2.0, 3.0, 4.0]))
    assert isinstance(dmc.task.episode, envs.TrackingEpisode) and isinstance(gym_env.episode, envs.TrackingEpisode)
    assert dmc.task.last_transition is None
    dmc.reset()
    gym_env.reset()
    for u in ([3.0, -1.0], [0.5, 2.0]):
        ts = dmc.step(u)
        _, r, _, _, info = gym_env.step(u)
        tr = dmc.task.last_transition
        assert ts.reward == r == tr.reward and info["tracking_cost"] == tr.tracking_cost and info["control_cost"] == tr.control_cost
    assert dmc.task.step_index == gym_env.episode.step_index == 2


def test_tracking_episode():
    sched = trajectories.paper_schedule((2, 2, 2))
    ep = envs.TrackingEpisode(sched, R=[0.5, 0.25], perturbation=0.1)
    assert ep.n == 4 and ep.m == 2 and ep.total_steps == 6 and np.array_equal(ep.R, np.diag([0.5, 0.25]))
    e, u = np.array([0.1, -0.2, 0.3, 0.4]), np.array([2.0, -1.0])
    qe, ru = ep.cost_terms(e, u)
    assert qe + ru == ep.stage_cost(e, u) and ru == pytest.approx(0.5 * 4 + 0.25)
    # the perturbation comes from the adapter's random source: RandomState (dm_control) or Generator (Gymnasium)
    for make_rng in (np.random.RandomState, np.random.default_rng):
        a, b = ep.initial_state(make_rng(3)), ep.initial_state(make_rng(3))
        assert np.array_equal(a, b) and 0 < np.max(np.abs(a - np.array(envs.PAPER_X0))) <= 0.1
    with pytest.raises(ValueError, match="random source"):
        ep.initial_state(None)
    tasks = []
    ep.reset()
    while not ep.time_up:
        tr = ep.transition(ep.reference(), u)
        assert np.array_equal(tr.e, np.zeros(4)) and tr.step == ep.step_index
        tasks.append(tr.task)
        ep.advance()
    assert tasks == [0, 0, 1, 1, 2, 2] and ep.task_index() == 2 and np.array_equal(ep.reference(), sched.xd_array()[-1])
    ep.diverge("boom")
    assert ep.terminated and ep.diverged == "boom"
    ep.reset()
    assert not ep.terminated and ep.step_index == 0
    with pytest.raises(ValueError, match="perturbation must be a non-negative number"):
        envs.TrackingEpisode(sched, perturbation=-1)
    with pytest.raises(TypeError, match="ReferenceSchedule"):
        envs.TrackingEpisode("paper")


def test_actions_are_bounded_and_clipped_the_gymnasium_way():
    """Both envs: the same finite bounds; an action outside them is clipped (finite reward);
    uniform random actions within them run without a PhysicsError."""
    from lhl_mujoco.envs.gym import ArmTrackEnv

    env = envs.load("track", seed=0, steps=300)
    spec = env.action_spec()
    gym_space = ArmTrackEnv(schedule="single", steps=3).action_space
    assert np.array_equal(spec.minimum, gym_space.low) and np.array_equal(spec.maximum, gym_space.high)
    env.reset()
    ts = env.step(np.array([1e200, -1e200]))
    assert np.isfinite(ts.reward) and env.task.action_clipped
    rng = np.random.default_rng(0)
    for _ in range(299):
        ts = env.step(rng.uniform(spec.minimum, spec.maximum))
    assert ts.last() and np.all(np.isfinite(ts.observation["position"]))


@pytest.mark.slow
def test_importing_the_envs_opens_no_egl_display():
    """dm_control opens an EGL display when first imported under MUJOCO_GL=egl; on Mesa that loads
    llvmpipe's LLVM, and a later `import triton` (torch, stable-baselines3) then segfaulted
    (issue 20).  lhl_mujoco.envs defers dm_control's EGL context to its first render: after the
    import no Mesa LLVM is loaded, and a dm_control physics still renders."""
    import subprocess
    import sys

    code = ("import lhl_mujoco.envs as e\n"
            "llvm = lambda: any('libLLVM' in l for l in open('/proc/self/maps'))\n"
            "print(llvm(), e._gl.deferred)\n"
            "print(e.load('track', steps=3).physics.render(24, 32).shape)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[:2] == ["False True", "(24, 32, 3)"], r.stdout
