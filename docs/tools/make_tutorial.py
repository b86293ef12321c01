"""Writes examples/tutorial.ipynb (without outputs) from the cells below: python docs/tools/make_tutorial.py.

The notebook writes files only under a temporary directory (tests/project/test_tutorial.py checks that its working
directory stays empty)."""
import nbformat as nbf

cells = []
md = lambda s: cells.append(nbf.v4.new_markdown_cell(s.strip()))
code = lambda s: cells.append(nbf.v4.new_code_cell(s.strip()))

md("""
# lhl-mujoco in one sitting

This notebook walks through the package the way [MuJoCo's own tutorials](https://github.com/google-deepmind/mujoco)
do: load the arm, check it, run the learning controller on it, look at what it learned, watch a
task switch, and carry the learning over through a checkpoint.

The method is lifelong hybrid learning optimal adaptive tracking (LHL-OAT; Farzanegan et al., IEEE TNNLS,
doi:10.1109/TNNLS.2023.3301383). Equation numbers below are the paper's. Every cell runs in a few seconds.
""")
code("""
import os

os.environ.setdefault("MUJOCO_GL", "egl")   # off-screen rendering; set before mujoco is imported

import matplotlib.pyplot as plt
import mediapy
import numpy as np

from lhl_mujoco import LHLController, MujocoPlant, get_preset, paper_schedule, rollout
from lhl_mujoco.plants import dynamics
from lhl_mujoco.runs.crosscheck import crosscheck, format_table
""")
md("""
## 1. The arm, and a cross-check of MuJoCo against the analytic model

`models/two_link_arm.xml` is the arm of eqs (38)-(40): 1 kg point masses on massless 1 m links, stepped by
MuJoCo's RK4 at the paper's 10 ms. The controller is given g(x) of eq (1) from the analytic model; the
cross-check compares MuJoCo's mass matrix, bias forces and one-step maps with the closed form.
""")
code("""
plant = MujocoPlant()          # the paper's arm; MujocoPlant("my_arm.xml", g_source="mujoco") for your own
print(plant)
result = crosscheck(n_states=100)
print(format_table(result))
""")
md("""
## 2. A short LHL rollout

`stable` is the well-posed configuration (docs/deviations.md lists every departure from the paper). The
schedule is the paper's three tasks (eq (41), its doubled frequency, eq (41) again), shortened to 15 s each.
The controller runs as MuJoCo's control callback (`callback_route=True`).
""")
code("""
cfg = get_preset("stable")
ctrl = LHLController(cfg, plant, seed=0)
schedule = paper_schedule((1500, 1500, 1500))
rec = rollout(plant, ctrl, schedule, callback_route=True, label="stable", seed=0)
e = rec.x[:-1] - rec.xd[:-1]
for task in range(3):
    k = rec.task == task
    print(f"task {task + 1}: RMS |e| = {np.sqrt(np.mean(np.sum(e[k] ** 2, axis=1))):.3f}")
""")
md("""
## 3. Tracking, and the feed-forward the actor learned

The actor (25)/(29) learns a torque on top of the PD policy u0. At rest the arm needs the gravity torque
G(q); the dashed lines show it at the reference's rest pose.
""")
code("""
t = np.arange(rec.n_steps) * rec.dt
fig, axs = plt.subplots(1, 2, figsize=(11, 3.5), layout="constrained")
for j in range(2):
    axs[0].plot(t, rec.x[:-1, j], label=f"q{j + 1}")
    axs[0].plot(t, rec.xd[:-1, j], "k--", lw=0.8)
axs[0].set(xlabel="t (s)", ylabel="rad", title="joint angles (dashed: reference)")
axs[0].legend(loc="upper right")
g_rest = dynamics.gravity_torque(np.zeros(2))
for j in range(2):
    axs[1].plot(t, rec.feedforward[:, j], label=f"learned, joint {j + 1}")
    axs[1].axhline(g_rest[j], color=f"C{j}", ls="--", lw=1, label=f"gravity at rest, joint {j + 1}")
axs[1].set(xlabel="t (s)", ylabel="N m", title="actor feed-forward")
axs[1].legend(loc="lower right", fontsize=8)
for ax in axs:
    for k in schedule.switch_steps:
        ax.axvline(k * rec.dt, color="grey", lw=0.8)
plt.show()
""")
md("""
## 4. Watch a task switch

The arm around the switch to task 2, with a translucent ghost at the reference pose, rendered off-screen.
""")
code("""
from lhl_mujoco.analysis.rendering import configure_ffmpeg, render_frames

configure_ffmpeg()  # mediapy uses the ffmpeg that the imageio-ffmpeg wheel ships

k = schedule.switch_steps[0]
steps = np.arange(k - 100, k + 200, 4)
frames = render_frames(plant.model_path, rec.x[steps], reference_qpos=rec.xd[steps], width=320, height=240,
                       captions=[f"t = {s * rec.dt:5.2f} s" for s in steps], fast=True)
mediapy.show_video(frames, fps=25)
""")
md("""
## 5. Save, load, and keep learning

A checkpoint holds everything learned and counted (weights, replay, anchors, Fisher, counters, the noise
generator), so a loaded controller continues exactly where the saved one stopped. The notebook writes it into a
temporary directory, removed when the cell ends, so running the tutorial leaves nothing behind.
""")
code("""
import tempfile
from pathlib import Path

with tempfile.TemporaryDirectory(prefix="lhl-tutorial-") as tmp:
    path = ctrl.save(Path(tmp) / "tutorial_ckpt.npz")
    print(f"checkpoint: {path.name}, {path.stat().st_size / 1e3:.0f} kB (in a temporary directory)")
    again = LHLController.load(path, plant)
second = rollout(plant, again, schedule, callback_route=True, label="stable, second pass", seed=0)


def task_rms(r):
    err = r.x[:-1] - r.xd[:-1]
    return [round(float(np.sqrt(np.mean(np.sum(err[r.task == i] ** 2, axis=1)))), 3) for i in range(3)]


print("first pass, RMS |e| per task: ", task_rms(rec))
print("second pass from the checkpoint:", task_rms(second))
""")
md("""
Next: `lhl-mujoco reproduce lifelong --seeds 5` runs the paper's lifelong study with its baselines and writes
a report; `lhl-mujoco sweep examples/sweep.toml` sweeps settings; `docs/architecture.md` maps the package.
""")
nb = nbf.v4.new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
                                                "language_info": {"name": "python"}})
nbf.write(nb, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "examples" / "tutorial.ipynb"))
