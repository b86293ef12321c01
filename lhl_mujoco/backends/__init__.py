"""Controller backends: the numpy reference (in :mod:`lhl_mujoco.core.controller`) and the
compiled numba step (:mod:`lhl_mujoco.backends.numba_step`)."""
