"""Switch detectors (core/switching.py) on references with known switch times, and their scoring."""
from __future__ import annotations

import numpy as np
import pytest

from lhl_mujoco.core.config import ControllerConfig
from lhl_mujoco.core.switching import ReferenceChangeDetector, TDSurgeDetector, make_detector, score_detections
from lhl_mujoco.runs.schedule import DecayingSinusoid, ReferenceSchedule, Task, paper_schedule
from lhl_mujoco.runs.suites import SUITES, BlendedSinusoid, suite_schedule


def _detect(schedule, detector):
    xd, xn = schedule.xd_array(), schedule.xd_next_array()
    return [k + 1 for k in range(schedule.total_steps) if detector.update(xd[k], xn[k])]


def _random_schedule(seed: int) -> ReferenceSchedule:
    """Tasks of random length, point, frequency and amplitude, some with a blend and some jumping."""
    rng = np.random.default_rng(seed)
    tasks, start = [], (0.0, 1.0)
    for i in range(6):
        point = tuple(rng.uniform(-1.0, 1.5, 2))
        ref = BlendedSinusoid(point=point, start=start, blend=float(rng.choice([0.0, 2.0, 3.0])),
                              amplitude=tuple(rng.uniform(0.05, 0.3, 2)), frequency=float(rng.uniform(0.5, 2.0)),
                              phase=tuple(rng.uniform(0, 2 * np.pi, 2)))
        tasks.append(Task(ref, int(rng.integers(900, 2500)), True, f"t{i}"))
        start = point
    return ReferenceSchedule(tuple(tasks))


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_reference_detector_finds_known_switches_within_two_steps(seed):
    s = _random_schedule(seed)
    sc = score_detections(s.switch_steps, _detect(s, ReferenceChangeDetector(4)))
    assert sc["missed"] == 0 and sc["false_alarms"] == [], sc
    assert sc["max_delay"] <= 2, sc


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SUITES))
def test_reference_detector_on_every_suite(name):
    s = suite_schedule(name)
    sc = score_detections(s.switch_steps, _detect(s, ReferenceChangeDetector(4)))
    assert sc["delays"] == [1] * len(s.switch_steps) and sc["false_alarms"] == [], sc


@pytest.mark.slow
def test_reference_detector_on_the_paper_schedule_and_where_nothing_changes():
    s = paper_schedule((3000, 3000, 4000), True)  # a restarted clock: the reference jumps
    assert score_detections(s.switch_steps, _detect(s, ReferenceChangeDetector(4)))["delays"] == [1, 1]
    # the printed global clock: by task 2 the reference is regulation to ~0, nothing to see and no alarm
    assert _detect(paper_schedule((3000, 3000, 4000), False), ReferenceChangeDetector(4)) == []
    one = ReferenceSchedule((Task(DecayingSinusoid(frequency=1.3), 8000, True, "one"),))
    assert _detect(one, ReferenceChangeDetector(4)) == []


def test_reference_detector_holds_off():
    s = suite_schedule("revisit", (1000,) * 5)
    # a hold-off longer than a task (the run starts held off) hides every other switch
    sc = score_detections(s.switch_steps, _detect(s, ReferenceChangeDetector(4, holdoff=1500)))
    assert sc["delays"] == [None, 1, None, 1] and sc["false_alarms"] == [], sc
    assert score_detections(s.switch_steps, _detect(s, ReferenceChangeDetector(4, holdoff=400)))["delays"] == [1] * 4


def test_td_detector_on_a_synthetic_surge():
    rng = np.random.default_rng(0)
    K, switches = 20000, [5000, 9000, 15000]
    scale = np.full(K, 0.01)
    for s in switches:  # the TD error grows 30-fold after each switch, then decays back over ~300 steps
        scale[s:] += 0.3 * np.exp(-np.arange(K - s) / 300.0)
    td = scale * rng.standard_normal(K)
    d = TDSurgeDetector()
    sc = score_detections(switches, [k + 1 for k in range(K) if d.update(td=td[k])])
    assert sc["missed"] == 0 and sc["false_alarms"] == [], sc
    assert sc["max_delay"] <= 20, sc
    # stationary noise alone: no alarm over 50000 steps
    d = TDSurgeDetector()
    assert not any(d.update(td=v) for v in 0.01 * rng.standard_normal(50000))


def test_score_detections():
    sc = score_detections([100, 200, 300], [50, 101, 103, 250, 330], tolerance=40)
    assert sc["delays"] == [1, None, 30]
    assert sc["false_alarms"] == [50, 103, 250] and sc["missed"] == 1
    assert sc["mean_delay"] == 15.5 and sc["max_delay"] == 30
    assert score_detections([], [])["mean_delay"] is None


def test_make_detector_follows_the_config():
    assert make_detector(ControllerConfig(), 4) is None
    d = make_detector(ControllerConfig(switch_detect="reference", switch_holdoff=77), 4)
    assert isinstance(d, ReferenceChangeDetector) and d.holdoff == 77 and d.threshold == 100.0
    d = make_detector(ControllerConfig(switch_detect="td", switch_threshold=7.0), 4)
    assert isinstance(d, TDSurgeDetector) and d.threshold == 7.0
    with pytest.raises(ValueError, match="switch_detect"):
        ControllerConfig(switch_detect="oracle")
    with pytest.raises(ValueError, match="switch_holdoff"):
        ControllerConfig(switch_holdoff=0)
