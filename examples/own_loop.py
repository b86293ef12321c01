"""The controller on the MuJoCo arm with your own loop: the controller runs as MuJoCo's control
callback (latched once per 10 ms sample), learning after each step.

    python examples/own_loop.py [--short]
"""
import numpy as np
from _short import parser

from lhl_mujoco import LHLController, MujocoPlant, get_preset, single_task_schedule
from lhl_mujoco.core.problem import PAPER_X0

args = parser(__doc__).parse_args()
steps = 300 if args.short else 3000
plant = MujocoPlant()  # models/two_link_arm.xml, RK4 at 10 ms
ctrl = LHLController(get_preset("stable"), plant, seed=0)  # the compiled step (backend="numpy": the reference)
xd = single_task_schedule(steps).xd_array()
x = plant.reset(np.array(PAPER_X0))
k = 0
with plant.controlled_by(lambda t, state: ctrl.act(state, xd[k])) as cb:
    for k in range(steps):
        x_next = cb.step()
        ctrl.learn(x, xd[k], cb.last_control, x_next, xd[k + 1])
        x = x_next
e = x - xd[steps]
print(f"final |e| = {np.linalg.norm(e):.4f}, learned feed-forward at rest = {ctrl.feedforward(np.zeros(8)).round(2)} N m")
path = ctrl.save("runs/own_loop_checkpoint.npz")  # continue later with LHLController.load(path, plant)
print(f"checkpoint: {path}")
