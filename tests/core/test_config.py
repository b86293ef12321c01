"""The configuration models (core/config.py): strict types, bounds, cross-field rules, one-line
ConfigErrors that name ``Class.field`` and suggest the closest key, and the two forms of replace()."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from lhl_mujoco.core.config import ActorConfig, ControllerConfig, CriticConfig, config_keys, did_you_mean
from lhl_mujoco.core.presets import PRESETS, get_preset
from lhl_mujoco.errors import ConfigError, LHLError


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_round_trips_through_json(name):
    cfg = get_preset(name)
    back = ControllerConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg and hash(back) == hash(cfg)


def test_section_dicts_and_dotted_keys_give_the_same_config():
    base = get_preset("stable")
    a = base.replace(critic={"inner_iterations": 3, "lspe_eta": 0.5}, gamma=0.98)
    b = base.replace(**{"critic.inner_iterations": 3, "critic.lspe_eta": 0.5}, gamma=0.98)
    assert a == b and a.critic.inner_iterations == 3 and a.critic.replay_rho == base.critic.replay_rho  # merged, not reset
    assert base.critic.inner_iterations == 10  # frozen: the original is untouched
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.gamma = 0.5


@pytest.mark.parametrize("change,needle", [
    ({"gama": 0.9}, "unknown config key 'gama'; did you mean 'gamma'?"),
    ({"critic": {"inner_iteration": 3}}, "did you mean 'critic.inner_iterations'?"),
    ({"critc.alpha_J": 1.0}, "unknown config section 'critc'"),
    ({"actor.lambda": 1.0}, "did you mean 'actor.lambda_a'?"),
    ({"zzzz": 1}, "expected one of name, gamma"),
])
def test_unknown_keys_suggest_the_closest(change, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace("?", r"\?").replace(".", r"\.")):
        get_preset("stable").replace(**change)


@pytest.mark.parametrize("change,needle", [
    ({"critic.replay": "false"}, "CriticConfig.replay must be a boolean"),  # strict: no string coercion
    ({"critic.inner_iterations": 2.5}, "CriticConfig.inner_iterations must be an integer"),
    ({"critic.inner_iterations": True}, "CriticConfig.inner_iterations must be an integer"),
    ({"gamma": float("nan")}, "ControllerConfig.gamma must be finite"),
    ({"noise_std": -1.0}, "ControllerConfig.noise_std must be >= 0"),
    ({"actor.activation": ("relu", "tanh")}, "ActorConfig.activation[0] must be one of 'sigmoid'"),
    ({"actor.learn_window": (5, 2)}, "ActorConfig.learn_window must be () or (start, stop)"),
    ({"actor.learn_window": (1, 2, 3)}, "ActorConfig.learn_window must be () or (start, stop)"),
    ({"kp": (1.0, -2.0)}, "ControllerConfig.kp must be one finite non-negative number or one per joint"),
    ({"kp": (1.0, 2.0), "kd": (1.0,)}, "kp and kd must have one entry per joint each"),
    ({"critic.hidden": (0,)}, "CriticConfig.hidden[0] must be >= 1"),
    ({"actor.rbf_range": (1.0, 1.0)}, "ActorConfig.rbf_range must be (low, high) with low < high"),
])
def test_bad_values_are_one_line_config_errors_naming_the_field(change, needle):
    with pytest.raises(ConfigError) as info:
        get_preset("paper-hybrid").replace(**change)
    msg = str(info.value)
    assert needle in msg and "\n" not in msg and isinstance(info.value, LHLError)


def test_lists_and_numpy_scalars_are_accepted_as_tuples_and_numbers():
    cfg = get_preset("stable").replace(Q=[1, 2, 3, 4], kp=[10.0, 20.0], gamma=np.float64(0.9), noise_steps=np.int64(5),
                                       **{"actor.learn_window": [10, 20]})
    assert cfg.Q == (1.0, 2.0, 3.0, 4.0) and cfg.kp == (10.0, 20.0) and cfg.actor.learn_window == (10, 20)
    assert type(cfg.noise_steps) is int and cfg.gamma == 0.9
    assert CriticConfig(kind="mlp", hidden=(3, 4, 5), activation="tanh").activation == ("tanh",) * 3


def test_cross_field_rules_are_checked_after_the_fields():
    with pytest.raises(ConfigError, match="needs kind='quadratic'"):
        CriticConfig(kind="mlp", law="lspe")
    with pytest.raises(ConfigError, match="needs a quadratic critic"):
        get_preset("paper-hybrid").replace(**{"actor.greedy": "implicit"})
    with pytest.raises(ConfigError, match="needs kind='mlp'"):
        ActorConfig(kind="affine", inputs="rbf")
    with pytest.raises(ConfigError, match="average_from"):
        ActorConfig(learn_window=(0, 10), average_from=20)


def test_average_last_is_relative_to_the_learning_window():
    """actor.average_last: the last fraction of learn_window, so moving the window moves the average;
    lifelong-rbf's 0.25 of (1000, 2000) is the absolute 1750 it replaced; one of the two, at least a step."""
    rbf = get_preset("lifelong-rbf")
    assert rbf.actor.average_start == 1750 and get_preset("lifelong-cl").actor.average_start == 1400
    assert rbf.replace(**{"actor.learn_window": (100, 600)}).actor.average_start == 475
    assert ActorConfig(learn_window=(0, 10), average_from=4).average_start == 4 and ActorConfig().average_start == -1
    with pytest.raises(ConfigError, match="average_last needs average_from -1"):
        rbf.replace(**{"actor.average_from": 1800})
    with pytest.raises(ConfigError, match="average_last must cover at least one step"):
        ActorConfig(learn_window=(0, 10), average_last=0.01)
    with pytest.raises(ConfigError, match="average_last"):
        ActorConfig(average_last=0.5)


def test_config_keys_lists_every_field_once():
    keys = config_keys()
    assert len(keys) == len(set(keys)) and "critic.inner_iterations" in keys and "actor.lambda_a" in keys and "gamma" in keys
    assert "critic" not in keys and "actor" not in keys
    assert did_you_mean("stabel", PRESETS) == "; did you mean 'stable'?" and did_you_mean("qqqqqq", ["a", "b"]) == ""
