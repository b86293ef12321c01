"""The actor's velocity block (``actor.velocity_features``, D39): tanh(qd_d / v0) and qd_d per joint
appended to the RBF features of q_d, on both backends."""
import numpy as np
import pytest

from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.networks import RBFReferenceFeatures, actor_features
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.plant import AnalyticPlant
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_schedule

V0, SCALE = 0.05, 0.3


def _cfg(velocity=(V0, SCALE)):
    return get_preset("lifelong-rbf").replace(**{"actor.velocity_features": velocity})


def test_the_block_values_follow_the_reference_velocity_alone():
    f = RBFReferenceFeatures(8, grid=3, velocity=(V0, SCALE))
    plain = RBFReferenceFeatures(8, grid=3)
    assert f.dim == plain.dim + 4
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, 8)  # [e (4); q_d (2); qd_d (2)]
    phi = f(X)
    np.testing.assert_array_equal(phi[: plain.dim], plain(X))  # the RBFs unchanged
    qd = X[6:8]
    np.testing.assert_allclose(phi[plain.dim:], np.concatenate([SCALE * np.tanh(qd / V0), SCALE * qd]), rtol=1e-15)
    # the sign of the velocity, not its size, once |qd_d| >> v0; nothing of e
    Y = X.copy()
    Y[:4] += 0.3
    np.testing.assert_array_equal(f(Y), phi)
    Y = X.copy()
    Y[6:8] = [2.0, -3.0]
    np.testing.assert_allclose(f(Y)[plain.dim: plain.dim + 2], [SCALE, -SCALE], rtol=1e-12)


def test_the_jacobian_matches_finite_differences():
    f = RBFReferenceFeatures(8, grid=3, low=-1.0, high=1.0, width=0.6, velocity=(V0, SCALE))
    rng = np.random.default_rng(1)
    for _ in range(5):
        X = rng.uniform(-1, 1, 8)
        X[6:8] *= 0.1  # where tanh(qd / v0) bends
        J = f.jacobian(X)
        h = 1e-6
        Jn = np.column_stack([(f(X + h * np.eye(8)[i]) - f(X - h * np.eye(8)[i])) / (2 * h) for i in range(8)])
        np.testing.assert_allclose(J, Jn, rtol=1e-6, atol=1e-8)
        assert np.any(J[-4:, 6:8] != 0) and not np.any(J[:, :4])


def test_off_is_todays_actor():
    assert get_preset("lifelong-rbf").actor.velocity_features == ()
    f = actor_features(get_preset("lifelong-rbf").actor, 8, np.random.default_rng(0))
    assert f.dim == 25 and f.velocity[0] == 0.0
    on = actor_features(_cfg().actor, 8, np.random.default_rng(0))
    assert on.dim == 29


@pytest.mark.parametrize("bad, words", [((0.0, 1.0),  "velocity_features"), ((0.05,), "velocity_features"),
                                         ((0.05, -1.0), "velocity_features"), ((float("nan"), 1.0), "velocity_features")])
def test_a_bad_value_names_the_key(bad, words):
    with pytest.raises((ConfigError, ValueError)) as exc:
        get_preset("lifelong-rbf").replace(**{"actor.velocity_features": bad})
    assert words in str(exc.value) and "\n" not in str(exc.value).strip()


def test_it_needs_the_rbf_actor():
    with pytest.raises((ConfigError, ValueError), match="velocity_features needs inputs='rbf'"):
        get_preset("stable").replace(**{"actor.velocity_features": (V0, SCALE)})


def test_a_scenario_with_a_bad_value_is_one_line_exit_2(tmp_path, capsys):
    from lhl_mujoco.cli import main

    scen = tmp_path / "s.toml"
    scen.write_text('name = "v"\n[controller]\npreset = "lifelong-rbf"\n[controller.actor]\nvelocity_features = [0.05, 0.0]\n'
                    '[[task]]\nreference = "setpoint"\nposition = [0.5, -0.5]\nsteps = 10\n')
    assert main(["run", str(scen), "--out", str(tmp_path / "o"), "--no-video", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "velocity_features" in err and len(err.splitlines()) == 1


def test_compiled_and_reference_agree_in_the_closed_loop():
    """The analytic arm through task 1's learning window (the actor learns from step 1000) and a
    switch: both backends give the same states, controls and feed-forward to 1e-6, and the velocity
    block's weights moved."""
    cfg = _cfg()
    recs, ctrls = [], []
    for be in ("numpy", "numba"):
        plant = AnalyticPlant()
        ctrls.append(LHLController(cfg, plant, 0, backend=be))
        recs.append(rollout(plant, ctrls[-1], paper_schedule((1100, 60, 10))))
    a, b = recs
    assert a.diverged_at is None and b.diverged_at is None
    for key in ("x", "u", "feedforward", "u_tilde", "actor_norm"):
        va, vb = getattr(a, key), getattr(b, key)
        err = np.max(np.abs(va - vb)) / max(np.max(np.abs(va)), 1e-300)
        assert err <= 1e-6, f"{key}: {err:.3g}"
    W = ctrls[0].state_dict()["W_a"]
    assert W.shape[0] == 29 and np.any(W[25:] != 0)


def test_the_config_round_trips():
    cfg = _cfg()
    assert ControllerConfig.from_dict(cfg.to_dict()).actor.velocity_features == (V0, SCALE)
