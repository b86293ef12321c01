# round 5 screening 7, seeds 0-9: the actor on top of norm clip + delta 1e-5 + rho 0.98
B="actor.error_clip_mode=norm critic.lspe_delta=1e-5 critic.replay_rho=0.98"
python r5.py s7-clip2.5 0-9 $B actor.error_clip=2.5
python r5.py s7-clip4 0-9 $B actor.error_clip=4.0
python r5.py s7-au015 0-9 $B actor.alpha_u=0.015
python r5.py s7-win800 0-9 $B "actor.learn_window=(800,2000)"
python r5.py s7-d5e-6 0-9 actor.error_clip_mode=norm critic.lspe_delta=5e-6 critic.replay_rho=0.98
