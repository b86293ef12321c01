"""CPU seconds of a cold start of the compiled step: one `stable` rollout on the paper arm's callback
route (the compiled closed loop), then act() and learn() called directly on a second controller.

Run it with an empty kernel cache to measure a first run:

    NUMBA_CACHE_DIR=$(mktemp -d) python research/perf/cold_compile.py

(README, Speed: 127.5 CPU-s when the loop inlined its own copy of the kernels, 97.9 since it calls the
compiled act / learn entries.)
"""
from __future__ import annotations

import time

import numpy as np

t0 = time.process_time()
from lhl_mujoco import LHLController  # noqa: E402
from lhl_mujoco.core.presets import get_preset  # noqa: E402
from lhl_mujoco.plants.plant import MujocoPlant  # noqa: E402
from lhl_mujoco.runs.rollout import rollout  # noqa: E402
from lhl_mujoco.runs.schedule import single_task_schedule  # noqa: E402


def main() -> None:
    t1 = time.process_time()
    plant = MujocoPlant()
    rec = rollout(plant, LHLController(get_preset("stable"), plant, 0), single_task_schedule(1), None, callback_route=True)
    t2 = time.process_time()
    print(f"callback-route rollout: {t2 - t1:.1f} CPU-s (compiled loop: {rec.meta.get('native_loop')})", flush=True)
    c = LHLController(get_preset("stable"), plant, 1)
    x = np.zeros(4)
    c.act(x, x)
    c.learn(x, x, np.zeros(2), x, x)
    t3 = time.process_time()
    print(f"direct act() and learn(): {t3 - t2:.1f} CPU-s; in all {t3 - t0:.1f} CPU-s (imports {t1 - t0:.1f})")


if __name__ == "__main__":
    main()
