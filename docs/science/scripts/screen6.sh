# round 5 screening 6, seeds 0-9: shorter LSPE memory
N="actor.error_clip_mode=norm"
python r5.py s6-rho97-d1e-5 0-9 $N critic.lspe_delta=1e-5 critic.replay_rho=0.97
python r5.py s6-rho95-d1e-5 0-9 $N critic.lspe_delta=1e-5 critic.replay_rho=0.95
python r5.py s6-rho98-d2e-5 0-9 $N critic.lspe_delta=2e-5 critic.replay_rho=0.98
python r5.py s6-rho98-d1e-8 0-9 $N critic.replay_rho=0.98
python r5.py s6-rho98-d1e-5-eta1 0-9 $N critic.lspe_delta=1e-5 critic.replay_rho=0.98 critic.lspe_eta=1.0
