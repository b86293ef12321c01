# critic diagnostic: fixed policy u0 (+noise), compare learned P with exact discounted value on the linearised arm
import numpy as np, sys, json, scipy.linalg as sl
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import single_task
from lhl_mujoco.runs.baselines import arm_linearization, augmented_linear_model
args=sys.argv[1:]
plant_kind=args[0]; seed=int(args[1])
over={k:eval(v) for k,v in (a.split('=',1) for a in args[2:])}
cfg=get_preset('stable').replace(**{'actor.alpha_u':0.0, **over})
A,B,c=arm_linearization()
sch=single_task(3000)
Phi,phi0=sch.tasks[0].reference.transition(0.01)
Az,Bz=augmented_linear_model(A,B,c,Phi,phi0)
class Arm:
    n,m=4,2
    def reset(s,x0): s.x=np.array(x0,float); return s.x.copy()
    def step(s,u): s.x=dyn.step_rk4(s.x,u); return s.x.copy()
class Lin(Arm):
    def step(s,u): s.x=A@s.x+B@u+c; return s.x.copy()
plant=Arm() if plant_kind=='arm' else Lin()
gam=cfg.gamma; R=np.diag(cfg.R); sig=cfg.noise_std
K0=np.hstack([cfg.kp*np.eye(2),cfg.kd*np.eye(2)]); K0z=np.hstack([K0,np.zeros((2,5))])
Qz=np.zeros((9,9)); Qz[:4,:4]=np.diag(cfg.Q)
Acl=Az-Bz@K0z
Pex=sl.solve_discrete_lyapunov(np.sqrt(gam)*Acl.T, Qz+K0z.T@R@K0z)
Pex_n=Pex.copy(); Pex_n[-1,-1]+= (sig**2*np.trace(R)+gam*sig**2*np.trace(Bz.T@Pex@Bz))/(1-gam)
def greedy(P,G=Bz):
    return gam*np.linalg.solve(R+gam*G.T@P@G, G.T@P@Az)
Kex=greedy(Pex)
ctl=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),seed)
snaps={}
orig=ctl.learn
def learn(*a):
    d=orig(*a)
    if ctl.k in (500,1000,1500,2000,2999):
        S=ctl.sums
        wl=np.linalg.lstsq(S.Sfd,-S.SfL,rcond=None)[0]
        snaps[ctl.k]=(ctl.cfeat.to_matrix(ctl.w_c), ctl.cfeat.to_matrix(wl) if not hasattr(ctl,'_cscale') else None)
    return d
ctl.learn=learn
r=rollout(plant,ctl,sch,seed=seed)
print(f"exact greedy on V^u0: Kp={np.diag(Kex[:,:2]).round(1)} Kd={np.diag(Kex[:,2:4]).round(1)} ff={(-Kex[:,-1]).round(1)} (ff - u0 part: u0 ff=0)")
def rel(Ph,blk):
    return np.linalg.norm(Ph[blk]-Pex_n[blk])/np.linalg.norm(Pex_n[blk])
ee=np.s_[:4,:4]; ex=np.s_[:4,4:]; e1=np.s_[:4,-1:]
for k,(Ph,Pl) in sorted(snaps.items()):
    for nm,PP in (('lspe',Ph),('lstd',Pl)):
        if PP is None: continue
        K=greedy(PP)
        print(f"k={k} {nm}: relerr ee={rel(PP,ee):.3f} e-xd={rel(PP,ex):.3f} e-1={rel(PP,e1):.3f} const={PP[-1,-1]:.2f}/{Pex_n[-1,-1]:.2f} | Kp={np.diag(K[:,:2]).round(1)} Kd={np.diag(K[:,2:4]).round(1)} ff={(-K[:,-1]).round(1)}")
e=r.x[:-1]-r.xd[:-1]; print('rms',np.sqrt(np.mean(np.sum(e**2,1))).round(3), 'div',r.diverged_at)
