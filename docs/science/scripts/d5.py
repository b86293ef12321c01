import numpy as np, sys
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_multitask
exec(open('shim.py').read())
over={k:eval(v) for k,v in (a.split('=',1) for a in sys.argv[1:])}
cfg=get_preset('stable').replace(**over)
c=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),0)
r=rollout(P(),c,paper_multitask((3000,3000,4000)),seed=0)
e=r.x[:-1]-r.xd[:-1]
for k in list(range(6000,7200,100)):
    sl=slice(k,k+100)
    print(k, f"e={np.sqrt(np.mean(np.sum(e[sl]**2,1))):.3f} wc={np.nanmax(r.critic_norm[sl]):.3g} td={np.nanmax(np.abs(r.td[sl])):.3g} ff={r.feedforward[k].round(1)} it={np.nanmean(r.inner_iterations[sl]):.1f} umax={np.nanmax(np.abs(r.u[sl])):.1f}")
