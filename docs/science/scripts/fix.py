# diagnostic of the actor's fixed point: critic frozen at end of noise (k=2000); which constant b makes
# mean(u_pol - u*) = 0 over the states visited (steps 1000-2000, same noise) ; also exact-critic fixed point
import numpy as np, sys, json, scipy.linalg as sl
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core import laws
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_multitask
from lhl_mujoco.runs.baselines import arm_linearization, augmented_linear_model
exec(open('shim.py').read())
seed=int(sys.argv[1]); over={k:eval(v) for k,v in (a.split('=',1) for a in sys.argv[2:])}
cfg=get_preset('stable').replace(**over)
sch=paper_multitask((3000,3000,4000)); xd=sch.xd_array()
gam=cfg.gamma; R=np.diag(cfg.R); K0=np.hstack([100*np.eye(2),20*np.eye(2)])
c=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),seed)
rec={'d':[], 'P':{}}
orig=c._learn_actor
def la(x,xd_,X,X1,u):
    P=c.cfeat.to_matrix(c.w_c); us,_=laws.greedy_control_implicit_quadratic(P,X1,c.G(x),u,c.R,gam)
    up=c.u0(X[:4])+c.feedforward(X)
    if 1000<=c.task_k<2000: rec['d'].append((c.task, up-us, us-c.u0(X[:4])))
    return orig(x,xd_,X,X1,u)
c._learn_actor=la
ol=c.learn
def learn(*a):
    d=ol(*a)
    if c.task_k in (1000,2000): rec['P'][(c.task,c.task_k)]=c.cfeat.to_matrix(c.w_c).copy()
    return d
c.learn=learn
r=rollout(P(),c,sch,seed=seed)
print('seed',seed,'ff end tasks', [np.round(r.feedforward[b-1],1).tolist() for a,b in sch.bounds])
for t in range(3):
    D=np.array([d[1] for d in rec['d'] if d[0]==t]); E=np.array([d[2] for d in rec['d'] if d[0]==t])
    print(f' task{t+1} window: unclipped u_pol-u*: mean {D.mean(0).round(2)} median {np.median(D,0).round(2)} clip3-mean {np.clip(D,-3,3).mean(0).round(2)} | first100 mean {D[:100].mean(0).round(1)} last200 mean {D[-200:].mean(0).round(2)} sd {D[-200:].std(0).round(1)}')
# fixed point with frozen critic: simulate steps 1000..2000 of task 1 from recorded x(1000) with u0+b+noise
rng=np.random.default_rng(123); nz=rng.standard_normal((1000,2))*cfg.noise_std
def fp(Pfun,b0,iters=30,t0=1000,t1=2000):
    b=np.array(b0,float)
    for it in range(iters):
        x=r.x[t0].copy(); D=[]
        for k in range(t0,t1):
            X=np.r_[x-xd[k],xd[k]]; u=-K0@X[:4]+b; ua=u+nz[k-t0]; x1=dyn.step_rk4(x,ua)
            X1=np.r_[x1-xd[k+1],xd[k+1]]; G=np.vstack([dyn.input_matrix(x),np.zeros((4,2))])
            us,_=laws.greedy_control_implicit_quadratic(Pfun(b),X1,G,ua,R,gam); D.append(u-us); x=x1
        D=np.array(D); b=b-0.7*D.mean(0)
    return b, D.mean(0), np.sqrt(np.mean(np.sum((r.x[t0:t1,:2]*0+ (np.array([x[:2]]) ) )**2,1)))
D=np.array([d[1] for d in rec['d'] if d[0]==0])
print(' task1 block means of u_pol-u* (100 steps):', [D[i:i+100].mean(0).round(1).tolist() for i in range(0,1000,100)])
print(' ff at 1000..2000 step 200:', [np.round(r.feedforward[k],1).tolist() for k in range(1000,2001,200)])
b,res,_=fp(lambda b:rec['P'][(0,1000)], [0,0],iters=20)
print(' frozen critic(k=1000, evaluates u0) fixed point b =',b.round(2))
P2000=rec['P'][(0,2000)]
b,res,_=fp(lambda b:P2000, r.feedforward[1999])
print(' frozen critic(k=2000) fixed point b =',b.round(2),'resid',res.round(3),' learned',np.round(r.feedforward[1999],2),' gravity(0)',dyn.gravity_torque(np.zeros(2)).round(2))
# exact critic of policy u0+b on linearised arm
A,B,cc=arm_linearization(); Phi,phi0=sch.tasks[0].reference.transition(0.01); Az,Bz=augmented_linear_model(A,B,cc,Phi,phi0)
Qz=np.zeros((9,9)); Qz[:4,:4]=np.eye(4)
def Pex(b):
    Kz=np.hstack([K0,np.zeros((2,4)),-np.asarray(b)[:,None]])
    return sl.solve_discrete_lyapunov(np.sqrt(gam)*(Az-Bz@Kz).T, Qz+Kz.T@R@Kz)
be,res,_=fp(Pex,[0,0],iters=25)
print(' exact-critic (linearised, V^{u0+b}) fixed point b =',be.round(2),'resid',res.round(3))
