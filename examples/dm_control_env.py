"""A viewer-free dm_control rollout of the arm under the PD policy u0 of Section IV.

    python examples/dm_control_env.py [--short]
"""
import numpy as np
from _short import parser

from lhl_mujoco import envs

args = parser(__doc__).parse_args()
env = envs.load("track", seed=0, steps=200 if args.short else 3000)
ts = env.reset()
K = np.array([[100.0, 0.0, 20.0, 0.0], [0.0, 100.0, 0.0, 20.0]])
ret, steps = 0.0, 0
while not ts.last():
    ts = env.step(-K @ ts.observation["error"])
    ret += ts.reward
    steps += 1
print(f"return (sum of -L(X_a, u)) over {steps} steps: {ret:.1f}")
print("final tracking error:", np.round(ts.observation["error"], 4))
