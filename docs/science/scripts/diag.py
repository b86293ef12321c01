import numpy as np, sys
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import single_task
exec(open('shim.py').read())
cfg=get_preset('stable')
over=dict(a.split('=') for a in sys.argv[1:])
over={k:eval(v) for k,v in over.items()}
cfg=cfg.replace(**over)
c=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),0)
r=rollout(P(),c,single_task(3000),seed=0)
e=r.x[:-1]-r.xd[:-1]
ustar=r.u - r.u_tilde  # approx (noise & clip aside)
for a in range(0,3000,250):
    sl=slice(a,a+250)
    print(a, f"rms={np.sqrt(np.mean(np.sum(e[sl]**2,1))):.3f} |td|={np.sqrt(np.nanmean(r.td[sl]**2)):.3g} ut={np.nanmean(r.u_tilde[sl],0).round(2)} ff={np.nanmean(r.feedforward[sl],0).round(2)} iters={np.nanmean(r.inner_iterations[sl]):.1f} rank={np.nanmean(r.replay_rank[sl]):.0f} smin={np.nanmean(r.replay_sigma_min[sl]):.2g}")
P_=c.cfeat.to_matrix(c.w_c); print('const', P_[-1,-1], 'Pee diag', np.diag(P_)[:4].round(2))
