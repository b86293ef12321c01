"""The Gymnasium environment lhl_mujoco/ArmTrack-v0: the API checker, the same trajectory as the
dm_control env and the rollout, rendering with the ghost, seeding, blow-ups, options."""
from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lhl_mujoco import envs
from lhl_mujoco.envs.gym import DEFAULT_ACTION_BOUND, ENV_ID, ArmTrackEnv, make_env, make_schedule
from lhl_mujoco.errors import StateError
from lhl_mujoco.plants.model import MODELS_DIR
from lhl_mujoco.plants.plant import MujocoPlant
from lhl_mujoco.runs import schedule as trajectories
from lhl_mujoco.runs.baselines import PDController
from lhl_mujoco.runs.rollout import rollout

STEPS = (40, 40, 40)  # the paper's three tasks, shortened: two switches in 120 steps
SMALL = {"width": 64, "height": 48}


def _make(**kw):
    return gymnasium.make(ENV_ID, **kw)


def _run(env, policy, seed=0, options=None):
    """Step until the episode ends; x (K+1, n), u, rewards, infos, and the last flags."""
    obs, info = env.reset(seed=seed, options=options)
    xs, us, rewards, infos = [obs["x"]], [], [], [info]
    terminated = truncated = False
    while not (terminated or truncated):
        u = policy(obs, len(us))
        obs, r, terminated, truncated, info = env.step(u)
        xs.append(obs["x"])
        us.append(u)
        rewards.append(r)
        infos.append(info)
    return np.array(xs), np.array(us), np.array(rewards), infos, (terminated, truncated)


def test_registered_with_the_schedule_as_time_limit():
    env = _make()
    assert env.spec.id == ENV_ID and env.spec.max_episode_steps == 10000  # the paper's 3000 + 3000 + 4000
    assert _make(schedule="single").spec.max_episode_steps == 3000
    assert _make(schedule="paper", steps=STEPS).spec.max_episode_steps == 120
    assert isinstance(env.unwrapped, ArmTrackEnv)
    assert env.action_space == gymnasium.spaces.Box(-DEFAULT_ACTION_BOUND, DEFAULT_ACTION_BOUND, (2,), np.float64)
    assert set(env.observation_space.spaces) == {"x", "x_d", "e"}
    assert env.metadata["render_fps"] == pytest.approx(100.0)


def test_passes_the_gymnasium_env_checker():
    """check_env is clean but for one warning, by design: the action is a torque in N m (so that it
    equals the rollout's control), not a [-1, 1] box; RescaleAction gives one."""
    env = _make(schedule="paper", steps=STEPS, render_mode="rgb_array", **SMALL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and "recommend using a symmetric and normalized space" in messages[0], messages
    env.close()


def test_same_trajectory_as_the_rollout_and_the_dm_control_env():
    sched = trajectories.paper_schedule(STEPS)
    pd = PDController()
    rec = rollout(MujocoPlant(), pd, sched, x0=envs.PAPER_X0)
    x, u, rewards, infos, (terminated, truncated) = _run(_make(schedule="paper", steps=STEPS),
                                                         lambda obs, k: pd.act(obs["x"], obs["x_d"]))
    assert len(u) == 120 and truncated and not terminated
    assert np.max(np.abs(x - rec.x)) <= 1e-12 and np.max(np.abs(u - rec.u)) <= 1e-12
    assert np.allclose(rewards, -rec.cost, rtol=1e-12, atol=0)
    assert [i["task"] for i in infos[1:]] == list(rec.task) and [i["step"] for i in infos] == list(range(121))
    for i, r in zip(infos[1:], rewards):
        assert i["tracking_cost"] + i["control_cost"] == i["stage_cost"] == -r
    # dm_control, driven with the same actions
    dmc = envs.load("multitask", steps=STEPS)
    ts = dmc.reset()
    xd, r_dmc = [np.r_[ts.observation["position"], ts.observation["velocity"]]], []
    for uk in u:
        ts = dmc.step(uk)
        xd.append(np.r_[ts.observation["position"], ts.observation["velocity"]])
        r_dmc.append(ts.reward)
    assert ts.last() and np.max(np.abs(np.array(xd) - x)) <= 1e-12
    assert np.allclose(r_dmc, rewards, rtol=1e-12, atol=0)


def test_fixed_action_trajectory_matches_and_observation_is_consistent():
    sched = trajectories.single_task_schedule(30)
    u_fixed = np.array([25.0, -3.0])
    plant = MujocoPlant(x0=envs.PAPER_X0)
    x_ref = np.array([envs.PAPER_X0] + [plant.step(u_fixed) for _ in range(30)])
    x, _, rewards, _, (_, truncated) = _run(_make(schedule="single", steps=30), lambda obs, k: u_fixed)
    assert truncated and np.max(np.abs(x - x_ref)) <= 1e-12
    e = x[:-1] - sched.xd_array()[:-1]
    assert np.allclose(rewards, -(np.sum(e * e, axis=1) + 0.01 * u_fixed @ u_fixed), rtol=1e-12, atol=0)
    env = _make(schedule="single", steps=30)
    obs, _ = env.reset()
    obs, *_ = env.step(u_fixed)
    assert np.array_equal(obs["e"], obs["x"] - obs["x_d"]) and np.array_equal(obs["x_d"], sched.xd_array()[1])


def test_same_seed_same_episode():
    kw = dict(schedule="single", steps=30, perturbation=0.2)
    actions = np.random.default_rng(0).normal(scale=5.0, size=(30, 2))
    a = _run(_make(**kw), lambda obs, k: actions[k], seed=7)
    b = _run(_make(**kw), lambda obs, k: actions[k], seed=7)
    c = _run(_make(**kw), lambda obs, k: actions[k], seed=8)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[2], b[2])
    assert not np.array_equal(a[0][0], c[0][0])
    assert np.all(np.abs(a[0][0] - np.array(envs.PAPER_X0)) <= 0.2)
    # an explicit x0 replaces the perturbed one
    d = _run(_make(**kw), lambda obs, k: actions[k], seed=7, options={"x0": a[0][0]})
    assert np.array_equal(d[0], a[0])


def test_rgb_array_with_and_without_the_ghost():
    frames = {}
    for ghost in (True, False):
        env = _make(schedule="single", steps=10, render_mode="rgb_array", ghost=ghost, **SMALL)
        env.reset(seed=0)
        for _ in range(5):
            env.step(np.array([40.0, -40.0]))  # off the reference, so the ghost shows
        frames[ghost] = env.render()
        assert frames[ghost].shape == (48, 64, 3) and frames[ghost].dtype == np.uint8
        env.close()
        env.close()  # closing twice is allowed
    assert np.any(frames[True] != frames[False])
    env = _make(schedule="single", steps=10)
    env.reset()
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None


def test_blow_up_terminates_and_says_why():
    env = _make(schedule="single", steps=20, action_bound=1e12)  # wide enough for an action beyond mjMAXVAL
    obs0, _ = env.reset()
    obs1, *_ = env.step(np.zeros(2))
    obs, reward, terminated, truncated, info = env.step(np.array([1e12, -1e12]))  # beyond mjMAXVAL: BADCTRL
    assert terminated and not truncated and "BADCTRL" in info["diverged"]
    assert np.array_equal(obs["x"], obs1["x"]) and np.all(np.isfinite(obs["x"]))  # the last good state
    assert np.isfinite(reward) and info["step"] == 1
    with pytest.raises(StateError, match="episode ended .*BADCTRL.*call reset"):
        env.step(np.zeros(2))
    obs, _ = env.reset()
    assert np.array_equal(obs["x"], obs0["x"])
    env.step(np.zeros(2))


def test_bare_env_truncates_at_the_end_of_its_schedule():
    env = make_env(time_limit=False, schedule="single", steps=3)
    assert isinstance(env, ArmTrackEnv)
    env.reset()
    flags = [env.step(np.zeros(2))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    with pytest.raises(StateError, match="truncated at the end of its schedule; call reset"):
        env.step(np.zeros(2))
    env.reset()
    env.step(np.zeros(2))
    with pytest.raises(StateError, match="call reset"):
        ArmTrackEnv(schedule="single", steps=3).step(np.zeros(2))


def test_huge_actions_are_clipped_and_the_reward_stays_finite():
    env = _make(schedule="single", steps=5)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([1e200, -1e200]))
    assert np.isfinite(reward) and info["action_clipped"]
    assert info["control_cost"] == pytest.approx(0.01 * 2 * 500.0 ** 2)
    _, _, _, _, info = env.step(np.zeros(2))
    assert not info["action_clipped"]


def test_scenario_schedule_and_another_model(tmp_path):
    toml = tmp_path / "two.toml"
    toml.write_text('[[task]]\nreference = "setpoint"\nposition = [0.5, -0.5]\nsteps = 7\n'
                    '[[task]]\nreference = "sinusoid"\nfrequency = 2.0\nsteps = 5\n')
    env = _make(schedule=str(toml))
    assert env.spec.max_episode_steps == 12
    obs, info = env.reset()
    assert np.array_equal(obs["x_d"], [0.5, -0.5, 0.0, 0.0]) and info["task"] == 0
    tasks = [env.step(np.zeros(2))[4]["task"] for _ in range(12)]
    assert tasks == [0] * 7 + [1] * 5
    three = MODELS_DIR / "three_link_arm.xml"
    toml3 = tmp_path / "three.toml"
    toml3.write_text(f'[plant]\nmodel = "{three}"\n[[task]]\nreference = "setpoint"\nposition = [0.1, 0.2, 0.3]\nsteps = 4\n')
    env3 = _make(schedule=toml3, model_path=three, Q=np.ones(6), R=0.1 * np.ones(3))
    assert env3.action_space.shape == (3,) and env3.observation_space["x"].shape == (6,)
    obs, _ = env3.reset()
    assert np.array_equal(obs["x"], np.zeros(6))
    _, r, *_ = env3.step(np.ones(3))
    assert r == pytest.approx(-(0.1**2 + 0.2**2 + 0.3**2 + 0.3))


def test_ctrlrange_sets_the_action_bounds(tmp_path):
    xml = (MODELS_DIR / "two_link_arm.xml").read_text().replace('<motor ctrllimited="false" gear="1"/>',
                                                                '<motor ctrllimited="true" ctrlrange="-30 30" gear="1"/>')
    assert 'ctrllimited="true"' in xml  # the MJCF has no files to resolve: it may live anywhere
    limited = tmp_path / "limited_arm.xml"
    limited.write_text(xml)
    env = _make(schedule="single", steps=3, model_path=limited, action_bound=7.0)
    assert np.array_equal(env.action_space.low, [-30, -30]) and np.array_equal(env.action_space.high, [30, 30])
    assert np.array_equal(_make(schedule="single", steps=3, action_bound=7.0).action_space.high, [7.0, 7.0])


@pytest.mark.parametrize("kw,match", [
    ({"schedule": "cartpole"}, "unknown schedule 'cartpole'; expected one of 'paper', 'single'"),
    ({"schedule": "missing.toml"}, "scenario file not found"),
    ({"Q": np.eye(3)}, "Q must be 4x4"),
    ({"R": [0.0, 1.0]}, "R must be positive definite"),
    ({"model_path": MODELS_DIR / "three_link_arm.xml"}, "references have 4 states but .* has n = 6"),
    ({"render_mode": "human"}, "render_mode must be None or one of"),
    ({"action_bound": -1.0}, "action_bound must be a positive number"),
])
def test_bad_options_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        ArmTrackEnv(**kw)


def test_bad_actions_and_reset_options_are_named():
    env = _make(schedule="single", steps=5)
    env.reset()
    with pytest.raises(ValueError, match=r"action must have shape \(2,\), got \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match=r"action must have shape \(2,\), got \(1, 2\)"):
        env.step(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="action contains NaN"):
        env.step([np.nan, 0.0])
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"x_0": [0, 0, 0, 0]})
    with pytest.raises(ValueError, match="x0 must have 4 entries"):
        env.reset(options={"x0": [0, 0]})


def test_make_schedule_names():
    assert make_schedule("paper").total_steps == 10000 and make_schedule("single").total_steps == 3000
    assert make_schedule("paper", steps=(1, 2, 3), restart_clock=False).tasks[1].restart_clock is False
    sched = trajectories.single_task_schedule(5)
    assert make_schedule(sched) is sched


@pytest.mark.slow
def test_fresh_interpreter_finds_the_id_through_the_module_prefix(tmp_path):
    """Gymnasium 1.x has no env-plugin entry points: the ``module:`` prefix (or importing
    lhl_mujoco.envs) registers the id; a bare id in a fresh interpreter is not found."""
    code = ("import gymnasium; env = gymnasium.make('lhl_mujoco.envs:lhl_mujoco/ArmTrack-v0', schedule='single'); "
            "print(env.spec.max_episode_steps)")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.split()[-1] == "3000", res.stderr[-2000:]

