import numpy as np
import pytest

from lhl_mujoco.core.config import ControllerConfig, CriticConfig
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.errors import ControllerDiverged
from lhl_mujoco.plants.plant import AnalyticPlant, MujocoPlant
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_schedule, single_task_schedule


def make(name="stable", seed=0, plant=None, **over):
    plant = plant or AnalyticPlant()
    cfg = get_preset(name).replace(**over)
    return plant, LHLController(cfg, plant, seed)


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_runs_and_never_returns_nan(name):
    plant, ctrl = make(name)
    rec = rollout(plant, ctrl, paper_schedule((60, 60, 60)))
    n = rec.valid_steps
    assert np.all(np.isfinite(rec.x[: n + 1])) and np.all(np.isfinite(rec.u[:n]))
    if rec.diverged_at is not None:
        assert rec.meta["divergence_reason"]


def test_literal_paper_laws_end_in_a_divergence_report():
    """(21)/(29) as printed: the hidden layers blow up within a few dozen steps (D4, D5)."""
    plant, ctrl = make("paper-hybrid")
    rec = rollout(plant, ctrl, single_task_schedule(500))
    assert rec.diverged_at is not None and rec.diverged_at < 100
    assert "diverged" in rec.meta["divergence_reason"] and "hidden" in rec.meta["divergence_reason"]
    assert np.all(np.isnan(rec.u[rec.diverged_at:]))
    assert np.all(np.isfinite(rec.u[: rec.diverged_at]))


def test_repaired_hidden_laws_stay_bounded():
    plant, ctrl = make("paper-hybrid", **{"critic.hidden_law": "normalized", "critic.inner_td": "recompute", "actor.hidden_law": "normalized"})
    rec = rollout(plant, ctrl, single_task_schedule(500))
    assert rec.diverged_at is None


@pytest.mark.parametrize("name", ["stable", "paper-lifelong"])
def test_checkpoint_round_trip_continues_bit_identically(tmp_path, name):
    sched = paper_schedule((80, 80, 80))
    xd = sched.xd_array()
    plant, ctrl = make(name, **({"critic.hidden_law": "normalized", "actor.hidden_law": "normalized"} if name != "stable" else {"actor.learn_window": (50, 1000), "critic.lspe_delta": 1e-3}))
    x = plant.reset(np.array([0.0, 1.0, 1.0, 0.0]))
    for k in range(150):
        if k in sched.switch_steps:
            ctrl.task_switch()
        u = ctrl.act(x, xd[k])
        x1 = plant.step(u)
        ctrl.learn(x, xd[k], u, x1, xd[k + 1])
        x = x1
    path = ctrl.save(tmp_path / "ckpt.npz")
    twin = LHLController.load(path, plant)
    for k in range(150, 240):
        if k in sched.switch_steps:
            ctrl.task_switch()
            twin.task_switch()
        u, u2 = ctrl.act(x, xd[k]), twin.act(x, xd[k])
        assert np.array_equal(u, u2)
        x1 = plant.step(u)
        d1 = ctrl.learn(x, xd[k], u, x1, xd[k + 1])
        d2 = twin.learn(x, xd[k], u, x1, xd[k + 1])
        assert d1["td"] == d2["td"] or (np.isnan(d1["td"]) and np.isnan(d2["td"]))
        x = x1
    assert np.array_equal(ctrl.w_c, twin.w_c) and np.array_equal(ctrl.W_a, twin.W_a)
    for a, b in zip(ctrl.cfeat.weights + ctrl.afeat.weights, twin.cfeat.weights + twin.afeat.weights):
        assert np.array_equal(a, b)


def test_sizes_come_from_the_plant_not_constants():
    """A 3-joint arm (n = 6, m = 3) with a made-up g(x)."""
    cfg = get_preset("stable").replace(Q=(1.0,) * 6, R=(1e-4,) * 3)
    g = lambda x: np.vstack([1e-4 * np.eye(3), 1e-2 * np.eye(3)])
    ctrl = LHLController(cfg, n=6, m=3, input_matrix=g, seed=1)
    assert ctrl.cfeat.dim == (13 * 14) // 2
    x, xd = np.zeros(6), np.full(6, 0.1)
    u = ctrl.act(x, xd)
    assert u.shape == (3,)
    d = ctrl.learn(x, xd, u, x + 0.01, xd)
    assert np.isfinite(d["td"])


def test_callback_route_equals_ctrl_route_for_the_learning_controller():
    sched = single_task_schedule(150)
    recs = []
    for cb in (False, True):
        plant, ctrl = make("stable", plant=MujocoPlant())
        recs.append(rollout(plant, ctrl, sched, callback_route=cb))
    assert np.array_equal(recs[0].x, recs[1].x) and np.array_equal(recs[0].u, recs[1].u)


def test_same_seed_same_noise_across_variants():
    """Fair comparison: the probing noise depends on the seed only, not on the variant."""
    xd = np.zeros(4)
    x = np.array([0.0, 1.0, 1.0, 0.0])
    _, a = make("stable", seed=3)
    _, b = make("stable-no-lhl", seed=3)
    _, c = make("stable", seed=4)
    ua, ub, uc = a.act(x, xd), b.act(x, xd), c.act(x, xd)
    assert np.array_equal(ua, ub) and not np.array_equal(ua, uc)


@pytest.mark.parametrize("change,msg", [
    ({"gamma": 1.5}, "gamma"),
    ({"R": (0.0, 0.01)}, r"R\[0\] must be > 0"),
    ({"policy": "blend"}, "policy"),
    ({"critic.inner_iterations": -1}, "inner_iterations"),
    ({"critic.hidden_law": "magic"}, "hidden_law"),
    ({"actor.error_clip": 0.0}, "error_clip"),
    ({"critic.replay_rho": 1.0}, "replay_rho"),
    ({"noise_steps": 1.5}, "noise_steps"),
])
def test_bad_config_values_name_the_field(change, msg):
    with pytest.raises(ValueError, match=msg):
        get_preset("paper-hybrid").replace(**change)


def test_config_rejects_unknown_keys_and_incompatible_choices():
    with pytest.raises(ValueError, match="unknown config key 'critic.alpha'"):
        get_preset("stable").replace(**{"critic.alpha": 1.0})
    with pytest.raises(ValueError, match="lspe"):
        CriticConfig(kind="mlp", law="lspe")
    with pytest.raises(ValueError, match="implicit"):
        get_preset("paper-hybrid").replace(**{"actor.greedy": "implicit"})


def test_bad_runtime_inputs_are_named():
    plant, ctrl = make("stable")
    with pytest.raises(ValueError, match="shape"):
        ctrl.act(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        ctrl.act(np.array([np.nan, 0, 0, 0]), np.zeros(4))
    with pytest.raises(ValueError, match="Q has 4"):
        LHLController(get_preset("stable"), n=6, m=3, input_matrix=plant.input_matrix)
    bad = LHLController(get_preset("stable"), n=4, m=2, input_matrix=lambda x: np.zeros((3, 2)))
    with pytest.raises(ValueError, match="input_matrix"):
        bad.learn(np.zeros(4), np.zeros(4), np.zeros(2), np.zeros(4), np.zeros(4))


def test_config_round_trips_through_dict():
    for c in PRESETS.values():
        assert ControllerConfig.from_dict(c.to_dict()) == c


def test_diverged_controller_raises_with_step():
    plant, ctrl = make("stable")
    ctrl.w_c[:] = np.nan
    with pytest.raises(ControllerDiverged, match="NaN"):
        ctrl.check_divergence()


def test_stable_preset_on_the_mujoco_arm_beats_u0_and_stays_bounded():
    """The bar of issue 3: on the MuJoCo arm and the paper's reference (task 1 of Section IV-B),
    `stable` stays bounded on every seed and tracks better than u0 alone; and issue 17's item 2 (D40):
    on every seed its noise-free tail is within twice the LQ tracker's 0.018 and its feed-forward at
    rest within 10 % of gravity on both joints (10 seeds measured: tail 0.0020, ff (29.37, 9.79) N m
    against (29.40, 9.80); the critic-driven `stable-critic` meets the feed-forward aim on 2/10 seeds)."""
    from lhl_mujoco.plants.dynamics import gravity_torque
    from lhl_mujoco.runs.spec import RunSpec, run_spec

    g = gravity_torque(np.zeros(2))

    u0 = run_spec(RunSpec(label="u0", controller="u0", cost_preset="stable", seed=0, steps=(3000,)))
    u0_rms = np.sqrt(np.mean(np.sum(u0.e[:-1] ** 2, 1)))
    for seed in (0, 1, 2):
        r = run_spec(RunSpec(label="stable", controller="stable", seed=seed, steps=(3000,)))
        assert r.diverged_at is None
        e = r.e[:-1]
        assert np.sqrt(np.mean(np.sum(e**2, 1))) < u0_rms
        assert np.sqrt(np.mean(np.sum(e[-1000:] ** 2, 1))) < 0.8 * np.sqrt(np.mean(np.sum(u0.e[-1001:-1] ** 2, 1)))
        assert np.sqrt(np.mean(np.sum(e[-1000:] ** 2, 1))) < 0.036, seed
        ff = np.asarray(r.meta["final_feedforward"])
        assert np.all(np.abs(ff - g) < 0.10 * np.abs(g)), (seed, ff)


# ----------------------------------------------------------------------------- issue 10: inputs, divergence, checkpoints
def _ctrl(backend="numpy"):
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.plants.plant import AnalyticPlant

    p = AnalyticPlant()
    return LHLController(get_preset("stable"), p, 0, backend=backend), p


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("bad", ["x", "u", "x_next"])
def test_learn_refuses_non_finite_inputs_before_touching_state(backend, bad):
    c, _ = _ctrl(backend)
    x = xd = np.zeros(4)
    u = c.act(x, xd)
    before = {k: np.copy(v) for k, v in c.state_dict().items() if isinstance(v, np.ndarray)}
    args = {"x": x, "u": u, "x_next": x}
    args[bad] = np.full_like(args[bad], np.nan if bad != "x" else np.inf)
    with pytest.raises(ValueError, match=bad):
        c.learn(args["x"], xd, args["u"], args["x_next"], xd)
    after = c.state_dict()
    assert all(np.array_equal(v, after[k], equal_nan=True) for k, v in before.items())
    assert c.k == 0
    c.act(x, xd)  # still healthy


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_diverged_step_marks_the_controller_broken(backend):
    from lhl_mujoco.errors import ControllerDiverged

    c, _ = _ctrl(backend)
    x = xd = np.zeros(4)
    c.act(x, xd)
    with pytest.raises(ControllerDiverged):
        c.learn(x, xd, np.full(2, 1e150), np.full(4, 1e150), xd)
    with pytest.raises(ControllerDiverged, match="diverged earlier"):
        c.act(x, xd)


def test_save_returns_the_path_it_wrote(tmp_path):
    c, p = _ctrl()
    path = c.save(tmp_path / "ck" / "noext")
    assert path == tmp_path / "ck" / "noext.npz" and path.is_file()
    assert LHLController.load(path, p).k == c.k


def _tamper(tmp_path, **changes):
    c, p = _ctrl()
    s = c.state_dict()
    s.update(changes)
    path = tmp_path / "t.npz"
    np.savez(path, **{k: np.asarray(v) for k, v in s.items() if v is not None})
    return path, p


@pytest.mark.parametrize("changes,needle", [
    ({"k": -5}, "k = -5"),
    ({"W_a": np.zeros((3, 2))}, "W_a has shape"),
    ({"w_c": np.full(46, np.nan)}, "NaN"),
    ({"format_version": 1}, "format version"),
    ({"config_fingerprint": "0" * 64}, "fingerprint"),
])
def test_checkpoints_are_checked_on_load(tmp_path, changes, needle):
    from lhl_mujoco.errors import ConfigError

    c, _ = _ctrl()
    if "w_c" in changes:
        changes = {"w_c": np.full(c.w_c.shape, np.nan)}
    path, p = _tamper(tmp_path, **changes)
    with pytest.raises(ConfigError, match=needle):
        LHLController.load(path, p)


def test_checkpoint_weights_past_the_threshold_and_truncated_files(tmp_path):
    from lhl_mujoco.errors import ConfigError

    c, p = _ctrl()
    path, _ = _tamper(tmp_path, W_a=np.full(c.W_a.shape, 1e13))
    with pytest.raises(ConfigError, match="divergence_weights"):
        LHLController.load(path, p)
    good = c.save(tmp_path / "good.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ConfigError, match="checkpoint"):
        LHLController.load(cut, p)
    # a state of another configuration
    from lhl_mujoco.core.presets import get_preset

    other = LHLController(get_preset("stable").replace(gamma=0.9), p, 0)
    with pytest.raises(ConfigError, match="another configuration"):
        other.load_state_dict(c.state_dict())


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_non_finite_state_is_refused_before_the_plants_g_sees_it(backend):
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.plants.plant import AnalyticPlant

    calls = []

    def g(x):
        calls.append(np.array(x))
        return AnalyticPlant().input_matrix(x)

    c = LHLController(get_preset("stable"), n=4, m=2, input_matrix=g, backend=backend)
    x = xd = np.zeros(4)
    u = c.act(x, xd)
    with pytest.raises(ValueError, match="x contains NaN/inf"):
        c.learn(np.array([np.inf, 0, 0, 0.0]), xd, u, x, xd)
    assert not calls and c.k == 0
    c.learn(x, xd, u, x, xd)
    assert len(calls) == 1


# ----------------------------------------------------------------------------- issue 20 item 10: every entry checked
@pytest.mark.parametrize("name", ["stable", "paper-lifelong", "lifelong-rbf-critic-ewc", "stable-pi"])
def test_every_array_and_counter_of_a_checkpoint_is_checked(tmp_path, name):
    """Each float array shrunk, widened, made NaN or float-typed garbage; each counter out of range;
    the noise state not JSON: one ConfigError naming the key, and nothing loaded."""
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.errors import ConfigError
    from lhl_mujoco.plants.plant import AnalyticPlant

    plant = AnalyticPlant()
    c = LHLController(get_preset(name), plant, 0, backend="numpy")
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, xd = rng.uniform(-0.5, 0.5, 4), np.zeros(4)
        c.learn(x, xd, c.act(x, xd), x, xd)
    c.task_switch()
    good = c.state_dict()
    LHLController(get_preset(name), plant, 0).load_state_dict(good)  # the untouched state loads
    bad = []
    for key, v in good.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f" and v.size and not key.startswith("pi_"):
            bad += [(key, v.ravel()[:1].copy()), (key, np.concatenate([v.ravel(), [0.0]])), (key, np.full(v.shape, np.nan))]
    bad += [("k", 2**62), ("task_k", -1), ("noise_rng", "{not json"), ("noise_rng", '{"bit_generator": "MT19937"}'),
            ("rank", np.array([1e300, -5.0])), ("rank", np.array([2.5, 0.1])), ("W_cnt", 10**9), ("pi_n", -1)]
    if c.buffer is not None:
        bad += [("buffer/size", c.buffer.capacity + 1), ("buffer/next_slot", -1)]
    if c.sums is not None:
        bad += [("sums/n_eff", 1e9), ("sums/rscale", -1.0), ("sums/rscale", 1e6)]
    bad += [("critic_ewc/tasks_consolidated", 99), ("actor_ewc/acc_count_0", -3)]
    for key, value in bad:
        target = LHLController(get_preset(name), plant, 0)
        before = target.state_dict()
        with pytest.raises(ConfigError) as info:
            target.load_state_dict({**good, key: value})
        msg = str(info.value)
        assert "\n" not in msg and key in msg, (key, msg)
        after = target.state_dict()
        assert all(np.array_equal(v, after[k2], equal_nan=True) for k2, v in before.items() if isinstance(v, np.ndarray)), key
    # and through a file: a 1-element Sff (issue 20: numpy broadcast it, numba died with a typing error)
    if c.sums is not None:
        path = tmp_path / "t.npz"
        np.savez(path, **{k: np.asarray(v) for k, v in {**good, "sums/Sff": np.zeros(1)}.items() if v is not None})
        with pytest.raises(ConfigError, match="sums/Sff has shape"):
            LHLController.load(path, plant)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_copy_continues_as_the_original(backend):
    """controller.copy(): an independent controller in the same state (what the probes' frozen copies are)."""
    from lhl_mujoco.core.presets import get_preset
    from lhl_mujoco.plants.plant import AnalyticPlant

    plant = AnalyticPlant()
    a = LHLController(get_preset("lifelong-rbf-critic-ewc"), plant, 4, backend=backend)
    rng = np.random.default_rng(3)
    data = [(rng.uniform(-0.5, 0.5, 4), rng.uniform(-0.5, 0.5, 4)) for _ in range(40)]
    for i, (x, xd) in enumerate(data[:20]):
        if i == 10:
            a.task_switch()
        a.learn(x, xd, a.act(x, xd), x, xd)
    b = a.copy()
    assert b.backend == backend and b.w_c is not a.w_c and b.state.sums.Sff is not a.state.sums.Sff
    for x, xd in data[20:]:
        ua, ub = a.act(x, xd), b.act(x, xd)
        assert np.array_equal(ua, ub)
        assert a.learn(x, xd, ua, x, xd)["td"] == b.learn(x, xd, ub, x, xd)["td"]
    b.W_a[:] = 7.0
    assert not np.any(a.W_a == 7.0)
