"""Runs: reference schedules, run specs, the closed loop (rollout) and its record, the context
baselines, the Section IV studies, scenario files and the speed benchmark."""
