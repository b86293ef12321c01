"""Plants: the arm of eqs (38)-(40) in closed form and in MuJoCo, behind one interface.

* :mod:`~lhl_mujoco.plants.dynamics`: the analytic M, N, f, g and their discrete maps;
* :mod:`~lhl_mujoco.plants.model`: MJCF loading and checks, g(x) from MuJoCo's mass matrix;
* :mod:`~lhl_mujoco.plants.plant`: :class:`Plant`, :class:`MujocoPlant`, :class:`AnalyticPlant`;
* :mod:`~lhl_mujoco.plants.callback`: the one owner of ``mujoco.set_mjcb_control``.

The analytic and physics plants are checked against each other in :mod:`lhl_mujoco.runs.crosscheck`.
"""
from lhl_mujoco.plants.model import ARM_XML, INTEGRATORS, check_model, is_paper_arm, load_model, mujoco_input_matrix
from lhl_mujoco.plants.plant import AnalyticPlant, MujocoPlant, Plant, make_plant

__all__ = ["Plant", "MujocoPlant", "AnalyticPlant", "make_plant", "ARM_XML", "INTEGRATORS", "load_model", "check_model",
           "is_paper_arm", "mujoco_input_matrix"]
