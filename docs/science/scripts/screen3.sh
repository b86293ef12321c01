# round 5 screening 3, seeds 0-9: the ridge on top of the norm clip, and its neighbours
N="actor.error_clip_mode=norm"
python r5.py s3-elementwise 0-9 actor.error_clip_mode=elementwise
python r5.py s3-norm 0-9 $N
for d in 2e-6 5e-6 1e-5 2e-5; do python r5.py s3-norm-d$d 0-9 $N critic.lspe_delta=$d; done
python r5.py s3-norm-d1e-5-eta1 0-9 $N critic.lspe_delta=1e-5 critic.lspe_eta=1.0
python r5.py s3-norm-d1e-5-clip2 0-9 $N critic.lspe_delta=1e-5 actor.error_clip=2.0
python r5.py s3-norm-d1e-5-clip4 0-9 $N critic.lspe_delta=1e-5 actor.error_clip=4.0
python r5.py s3-norm-d1e-5-win500 0-9 $N critic.lspe_delta=1e-5 "actor.learn_window=(500,2000)"
python r5.py s3-norm-d1e-5-noise15 0-9 $N critic.lspe_delta=1e-5 noise_std=1.5
