# round 5 screening 4, seeds 0-9, on top of norm clip + lspe_delta 1e-5
B="actor.error_clip_mode=norm critic.lspe_delta=1e-5"
python r5.py s4-au01-win500 0-9 $B actor.alpha_u=0.01 "actor.learn_window=(500,2000)"
python r5.py s4-au03 0-9 $B actor.alpha_u=0.03
python r5.py s4-affine 0-9 $B actor.kind=affine
python r5.py s4-rho99 0-9 $B critic.replay_rho=0.99
python r5.py s4-L20 0-9 $B critic.inner_iterations=20
python r5.py s4-clip3-d7e-6 0-9 actor.error_clip_mode=norm critic.lspe_delta=7e-6
