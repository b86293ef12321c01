"""The pairwise cover that the per-preset parity and determinism tests run (tests/preset_cover.py)."""
import itertools

from preset_cover import choices, pairwise_cover, presets_to_test

from lhl_mujoco.core.presets import PRESETS


def _pairs(cfg):
    return set(itertools.combinations(sorted(choices(cfg), key=repr), 2))


def test_the_cover_holds_every_pair_of_choices_a_shipped_preset_combines():
    cover = pairwise_cover(PRESETS)
    held = set().union(*(_pairs(PRESETS[n]) for n in cover))
    for name, cfg in PRESETS.items():
        assert _pairs(cfg) <= held, name
    assert len(set(cover)) == len(cover) and 0 < len(cover) < len(PRESETS)


def test_a_number_counts_by_its_sign_and_every_option_is_seen():
    stable = PRESETS["stable"]
    assert choices(stable.replace(**{"actor.alpha_u": 0.5})) == choices(stable)  # a size selects no branch
    assert choices(stable.replace(**{"critic.inner_iterations": 0})) != choices(stable)  # zero does
    keys = {k for k, _ in choices(stable)}
    assert {"critic.ee_block", "actor.target", "actor.learn_window", "noise_std"} <= keys


def test_a_preset_with_a_new_choice_joins_the_cover_and_a_redundant_one_does_not():
    stable = PRESETS["stable"]
    new = stable.replace(name="probe-new", noise_std=0.0)  # no shipped preset probes with zero noise
    assert all(("noise_std", 0) not in choices(c) for c in PRESETS.values())
    assert "probe-new" in pairwise_cover({**PRESETS, "probe-new": new})
    same = stable.replace(name="probe-same", **{"actor.alpha_u": 0.5})  # stable's choices exactly
    assert "probe-same" not in pairwise_cover({**PRESETS, "probe-same": same})


def test_every_preset_on_request(monkeypatch):
    monkeypatch.setenv("LHL_TEST_EVERY_PRESET", "1")
    assert presets_to_test() == list(PRESETS)
    monkeypatch.delenv("LHL_TEST_EVERY_PRESET")
    assert set(presets_to_test()) == set(pairwise_cover(PRESETS))
