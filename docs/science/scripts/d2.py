import numpy as np, sys
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import single_task
exec(open('shim.py').read())
cfg=get_preset('stable')
over=dict(a.split('=',1) for a in sys.argv[1:])
over={k:eval(v) for k,v in over.items()}
cfg=cfg.replace(**over)
c=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),0)
# snapshots of P
snaps={}
orig=c.learn
def learn(*a):
    d=orig(*a)
    if c.k in (250,500,1000,1500,2000,2999): snaps[c.k]=(c.w_c.copy(), np.array(a[0]))
    return d
c.learn=learn
r=rollout(P(),c,single_task(3000),seed=0)
e=r.x[:-1]-r.xd[:-1]
for a in range(0,3000,250):
    sl=slice(a,a+250)
    print(a, f"rms={np.sqrt(np.mean(np.sum(e[sl]**2,1))):.3f} |td|={np.sqrt(np.nanmean(r.td[sl]**2)):.3g} ut={np.nanmean(r.u_tilde[sl],0).round(2)} ff={np.nanmean(r.feedforward[sl],0).round(2)}")
for k,(w,x) in snaps.items():
    Pm=c.cfeat.to_matrix(w); G=c.G(x); R=c.R; g=cfg.gamma
    Pxx=Pm[:8,:8]; H=R+g*G.T@Pxx@G
    K=np.linalg.solve(H, g*G.T@Pxx)  # u* = -K X - ...
    ff=-np.linalg.solve(H,g*G.T@Pm[:8,8])
    print(k,'Kp',K[:, :2].round(1).tolist(),'Kd',K[:,2:4].round(1).tolist(),'Kxd',K[:,4:].round(1).tolist(),'ff',ff.round(1), 'GtPG/R', np.diag(g*G.T@Pxx@G/R).round(2))
