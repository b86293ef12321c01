"""The SAC context row's wiring (examples/sac_context.py), on a 100-step run; only with the [rl] extra."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "examples"))
import sac_context  # noqa: E402


def test_zero_residual_is_u0():
    """With a = 0 the residual policy is u0: the env reproduces u0's row of the lifelong study."""
    ev = sac_context.evaluate(lambda obs: np.zeros(2), "residual")
    u0 = sac_context.lhl_rows()["u0"]["tasks"]
    assert [t["n_steps"] for t in ev["tasks"]] == list(sac_context.TASK_STEPS)
    for got, want in zip(ev["tasks"], u0):
        assert got["rms_error"] == pytest.approx(want["mean"], rel=1e-9)


def test_wrapper_spaces_and_control():
    env = sac_context.make_arm("residual", sac_context.SHORT_STEPS)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8,) and obs.dtype == np.float32
    e = obs[:4].astype(float)
    u = env.control(np.array([1.0, -1.0]))
    assert u == pytest.approx(np.array([50.0, -50.0]) - env.K @ e, rel=1e-6)
    assert env.action_space.low.tolist() == [-1.0, -1.0]
    env.close()


def test_numpy_actor_is_the_deterministic_policy():
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", sac_context.make_arm("residual", sac_context.SHORT_STEPS), policy_kwargs={"net_arch": [16, 16]}, seed=0)
    act = sac_context.numpy_actor(model)
    for obs in np.random.default_rng(0).normal(size=(5, 8)).astype(np.float32):
        assert act(obs) == pytest.approx(model.predict(obs, deterministic=True)[0], abs=1e-5)


def test_short_run_writes_the_results(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "examples")}
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "sac_context.py"), "--short", "--out", str(tmp_path)],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    run = json.loads((tmp_path / "residual-seed0.json").read_text())
    assert run["steps_done"] == 100
    assert [e["steps"] for e in run["evals"]] == [0, 50, 100]
    assert [(c["start"], c["stop"]) for c in run["chunks"]] == [(0, 50), (50, 100)]  # the second one reloads the first
    assert (tmp_path / run["model_file"]).is_file() and not (tmp_path / "residual-seed0-50.zip").exists()
    for ev in run["evals"]:
        assert len(ev["tasks"]) == 3 and math.isfinite(ev["total_cost"])
        assert all(math.isfinite(t["rms_error"]) and t["rms_error"] > 0 for t in ev["tasks"])
    assert len(run["lives"]) == 2, "each 50-step training episode's online RMS is recorded"
    assert all(math.isfinite(t["rms_error"]) for life in run["lives"] for t in life["tasks"])
    out = json.loads((tmp_path / "results.json").read_text())
    pol = out["policies"]["residual"]
    assert set(pol) >= {"seeds", "steps_done", "curve", "match", "online", "train_wall_s", "train_cpu_s", "net", "bound_Nm"}
    assert set(out["targets"]) == {"u0", "stable", "stable tail"}
    assert len(pol["match"]["stable"]) == 3
    assert (tmp_path / "results.csv").read_text().startswith("policy,steps,")
    assert "steps to reach" in (tmp_path / "table.md").read_text()
