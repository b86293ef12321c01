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
snaps={}
orig=c.learn
def learn(*a):
    d=orig(*a)
    if c.k in (1000,2000): snaps[c.k]=(c.w_c.copy(), np.array(a[0]))
    return d
c.learn=learn
r=rollout(P(),c,single_task(3000),seed=0)
e=r.x[:-1]-r.xd[:-1]
s=[]
for a in range(0,3000,500):
    sl=slice(a,a+500)
    s.append(f"{np.sqrt(np.mean(np.sum(e[sl]**2,1))):.3f}")
out=' '.join(sys.argv[1:])+' | rms/500: '+' '.join(s)+f" ff_end={r.feedforward[-1].round(1)} ut@1000-2000={np.nanmean(r.u_tilde[1000:2000],0).round(2)}"
for k,(w,x) in snaps.items():
    Pm=c.cfeat.to_matrix(w); G=c.G(x); R=c.R; g=cfg.gamma
    Pxx=Pm[:8,:8]; H=R+g*G.T@Pxx@G
    K=np.linalg.solve(H, g*G.T@Pxx); ff=-np.linalg.solve(H,g*G.T@Pm[:8,8])
    out+=f"\n   k={k} Kp={np.diag(K[:, :2]).round(0)} Kd={np.diag(K[:,2:4]).round(0)} ffstar={ff.round(1)}"
print(out)
