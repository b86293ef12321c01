"""A viewer-free dm_control rollout of the arm under the PD policy u0 of Section IV."""
import numpy as np

from lhl_mujoco import envs

env = envs.load("track", seed=0)
ts = env.reset()
K = np.array([[100.0, 0.0, 20.0, 0.0], [0.0, 100.0, 0.0, 20.0]])
ret = 0.0
while not ts.last():
    ts = env.step(-K @ ts.observation["error"])
    ret += ts.reward
print(f"return (sum of -L(X_a, u)) over {env._step_count if hasattr(env, '_step_count') else 'the'} steps: {ret:.1f}")
print("final tracking error:", np.round(ts.observation["error"], 4))
