"""Analysis of records: metrics, figures, the run report and off-screen rendering.

Everything here reads :class:`~lhl_mujoco.runs.record.Record` data; nothing reaches back into a
controller."""
