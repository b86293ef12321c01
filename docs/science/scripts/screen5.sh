# round 5 screening 5, seeds 0-9: LSPE forgetting rho around 0.99
N="actor.error_clip_mode=norm"
python r5.py s5-rho985-d1e-5 0-9 $N critic.lspe_delta=1e-5 critic.replay_rho=0.985
python r5.py s5-rho98-d1e-5 0-9 $N critic.lspe_delta=1e-5 critic.replay_rho=0.98
python r5.py s5-rho993-d1e-5 0-9 $N critic.lspe_delta=1e-5 critic.replay_rho=0.993
python r5.py s5-rho99-d5e-6 0-9 $N critic.lspe_delta=5e-6 critic.replay_rho=0.99
python r5.py s5-rho99-d2e-5 0-9 $N critic.lspe_delta=2e-5 critic.replay_rho=0.99
python r5.py s5-rho99-d1e-8 0-9 $N critic.replay_rho=0.99
python r5.py s5-rho99-d1e-5-elementwise 0-9 actor.error_clip_mode=elementwise critic.lspe_delta=1e-5 critic.replay_rho=0.99
