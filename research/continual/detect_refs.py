"""The reference-change detector (core/switching.py) on every suite's reference and the paper's
schedules, and on random schedules with known switch times: delays and false alarms.  The detector
reads x_d alone, so this is what it does in any run of these schedules, whatever the learner.

    python research/continual/detect_refs.py [N_RANDOM]
"""
from __future__ import annotations

import sys

import numpy as np

from lhl_mujoco.core.switching import ReferenceChangeDetector, score_detections
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task, paper_schedule
from lhl_mujoco.runs.suites import SUITES, BlendedSinusoid, suite_schedule


def detect(s, holdoff=500):
    d = ReferenceChangeDetector(s.n_state, holdoff=holdoff)
    xd, xn = s.xd_array(), s.xd_next_array()
    return score_detections(s.switch_steps, [k + 1 for k in range(s.total_steps) if d.update(xd[k], xn[k])])


def random_schedule(seed):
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


def main(argv):
    n_random = int(argv[0]) if argv else 10
    rows = [(name, suite_schedule(name)) for name in SUITES]
    rows += [("paper (restarted clock)", paper_schedule((3000, 3000, 4000), True)),
             ("paper (global clock, as printed)", paper_schedule((3000, 3000, 4000), False))]
    rows += [(f"random {i}", random_schedule(i)) for i in range(n_random)]
    print("| schedule | switches | found | delays (steps) | false alarms |\n|---|---|---|---|---|")
    for name, s in rows:
        sc = detect(s)
        found = sc["n_given"] - sc["missed"]
        print(f"| {name} | {sc['n_given']} | {found} | {sorted(set(d for d in sc['delays'] if d is not None))} | {len(sc['false_alarms'])} |")


if __name__ == "__main__":
    main(sys.argv[1:])
