"""The method of Section III, numpy only: configurations and presets, the update laws, the
features, the replay stack, online EWC and :class:`~lhl_mujoco.core.controller.LHLController`.

Nothing here imports MuJoCo; a plant enters only through its g(x) callable."""
