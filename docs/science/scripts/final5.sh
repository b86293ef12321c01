# round 5 final, seeds 0-9: the chosen settings (norm clip, lspe_delta 1e-5, replay_rho 0.98) and the old stable,
# each with its no-LHL and hybrid-only ablations (same overrides); then the numpy reference on seed 0
P="stable,stable-no-lhl,stable-hybrid-only"
python r5.py final-new 0-9 $P actor.error_clip_mode=norm critic.lspe_delta=1e-5 critic.replay_rho=0.98
python r5.py final-old 0-9 $P actor.error_clip_mode=elementwise critic.lspe_delta=1e-8 critic.replay_rho=0.995
R5_BACKEND=numpy python r5.py check-numpy 0 stable actor.error_clip_mode=norm critic.lspe_delta=1e-5 critic.replay_rho=0.98
python r5.py check-numba 0 stable actor.error_clip_mode=norm critic.lspe_delta=1e-5 critic.replay_rho=0.98
