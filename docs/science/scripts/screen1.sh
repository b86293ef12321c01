# round 5 screening, seeds 0-4, one factor at a time on top of the norm clip (and on the elementwise clip)
N="actor.error_clip_mode=norm"
E="actor.error_clip_mode=elementwise"
python r5.py base 0-4 $E
python r5.py norm 0-4 $N
for m in norm elementwise; do
  M="actor.error_clip_mode=$m"
  python r5.py $m-rho998 0-4 $M critic.replay_rho=0.998
  python r5.py $m-eta1 0-4 $M critic.lspe_eta=1.0
  python r5.py $m-delta2e-6 0-4 $M critic.lspe_delta=2e-6
  python r5.py $m-learnall 0-4 $M critic.learn_only_with_noise=False
  python r5.py $m-cinit 0-4 $M "critic.output_init_range=(-0.01,0.01)"
done
python r5.py norm-all4 0-4 $N critic.replay_rho=0.998 critic.lspe_eta=1.0 critic.lspe_delta=2e-6 critic.learn_only_with_noise=False "critic.output_init_range=(-0.01,0.01)"
