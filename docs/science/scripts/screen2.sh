# round 5 screening 2, seeds 0-4, on top of the norm clip
N="actor.error_clip_mode=norm"
for d in 1e-6 5e-6 1e-5 3e-5; do python r5.py norm-delta$d 0-4 $N critic.lspe_delta=$d; done
python r5.py norm-d2e-6-eta1 0-4 $N critic.lspe_delta=2e-6 critic.lspe_eta=1.0
python r5.py norm-d2e-6-rho998 0-4 $N critic.lspe_delta=2e-6 critic.replay_rho=0.998
python r5.py norm-d2e-6-eta1-rho998 0-4 $N critic.lspe_delta=2e-6 critic.lspe_eta=1.0 critic.replay_rho=0.998
python r5.py norm-d2e-6-win500 0-4 $N critic.lspe_delta=2e-6 "actor.learn_window=(500,2000)"
python r5.py norm-d2e-6-clip2 0-4 $N critic.lspe_delta=2e-6 actor.error_clip=2.0
python r5.py norm-d2e-6-clip5 0-4 $N critic.lspe_delta=2e-6 actor.error_clip=5.0
python r5.py norm-d2e-6-au04 0-4 $N critic.lspe_delta=2e-6 actor.alpha_u=0.04
python r5.py norm-d2e-6-au01 0-4 $N critic.lspe_delta=2e-6 actor.alpha_u=0.01
