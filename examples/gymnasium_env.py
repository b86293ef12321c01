"""The Gymnasium environment lhl_mujoco/ArmTrack-v0 under the PD policy u0 of Section IV.

    python examples/gymnasium_env.py [--short]
"""
import gymnasium
from _short import parser

from lhl_mujoco.runs.baselines import PDController

args = parser(__doc__).parse_args()
# the "module:" prefix imports lhl_mujoco.envs, which registers the id (Gymnasium 1.x has no env plugins)
env = gymnasium.make("lhl_mujoco.envs:lhl_mujoco/ArmTrack-v0", schedule="single", steps=200 if args.short else 3000)
pd = PDController()
obs, info = env.reset(seed=0)
ret, done = 0.0, False
while not done:
    obs, reward, terminated, truncated, info = env.step(pd.act(obs["x"], obs["x_d"]))
    ret += reward
    done = terminated or truncated
print(f"return over {info['step']} steps (sum of -(e'Qe + u'Ru)): {ret:.1f}; final |e| = {abs(obs['e']).max():.4f}")
env.close()
