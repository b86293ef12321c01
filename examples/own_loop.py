"""The controller on the MuJoCo arm with your own loop: the controller runs as MuJoCo's control
callback (latched once per 10 ms sample), learning after each step."""
import numpy as np

from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.plants.plant import MujocoPlant
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.schedule import single_task

plant = MujocoPlant()  # models/two_link_arm.xml, RK4 at 10 ms
ctrl = LHLController(get_preset("stable"), plant.n, plant.m, plant.input_matrix, seed=0)
xd = single_task(3000).xd_array()
x = plant.reset(np.array([0.0, 1.0, 1.0, 0.0]))
k = 0
with plant.controlled_by(lambda t, state: ctrl.act(state, xd[k])) as cb:
    for k in range(3000):
        x_next = cb.step()
        ctrl.learn(x, xd[k], cb.last_control, x_next, xd[k + 1])
        x = x_next
e = x - xd[3000]
print(f"final |e| = {np.linalg.norm(e):.4f}, learned feed-forward at rest = {ctrl.feedforward(np.zeros(8)).round(2)} N m")
ctrl.save("runs/own_loop_checkpoint.npz")  # continue later with LHLController.load(path, plant.input_matrix)
