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
    if c.k in (250,500,1000,2000): snaps[c.k]=(c.w_c.copy(), np.array(a[0]), c.sums.Sfd.copy(), c.sums.SfL.copy(),c.sums.Sff.copy(), c.sums.n_eff)
    return d
c.learn=learn
r=rollout(P(),c,single_task(3000),seed=0)
def gains(w,x):
    Pm=c.cfeat.to_matrix(w); G=c.G(x); R=c.R; g=cfg.gamma
    Pxx=Pm[:8,:8]; H=R+g*G.T@Pxx@G
    K=np.linalg.solve(H, g*G.T@Pxx); ff=-np.linalg.solve(H,g*G.T@Pm[:8,8])
    return f"Kp={np.diag(K[:, :2]).round(0)} Kd={np.diag(K[:,2:4]).round(0)} ffstar={ff.round(1)} const={Pm[8,8]:.1f}"
for k,(w,x,Sfd,SfL,Sff,n) in snaps.items():
    for lam in (1e-8,1e-5,1e-3):
        wl=np.linalg.solve(-Sfd+lam*n*np.eye(45),SfL)
        print(k,'lstd',lam,gains(wl,x), 'cond',f"{np.linalg.cond(Sff):.2g}")
    print(k,'lspe',gains(w,x))
