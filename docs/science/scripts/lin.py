import numpy as np, sys, json, time, scipy.linalg as sl
from lhl_mujoco.runs.baselines import arm_linearization, augmented_linear_model, discounted_lq, LQTracker
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_multitask
A,B,c=arm_linearization()
class Lin:
    n,m,dt=4,2,0.01
    def reset(self,x0): self.x=np.array(x0,float); return self.x.copy()
    def step(self,u): self.x=A@self.x+B@np.asarray(u)+c; return self.x.copy()
    def input_matrix(self,x): return B
name=sys.argv[1]; seeds=[int(s) for s in sys.argv[2].split(',')]
over={k:eval(v) for k,v in (a.split('=',1) for a in sys.argv[3:])}
cfg=get_preset(name).replace(**over)
sch=paper_multitask((3000,3000,4000)); lq=LQTracker(sch)
Qz=np.zeros((9,9)); Qz[:4,:4]=np.eye(4); R=1e-4*np.eye(2); g=0.99
K0=np.hstack([100*np.eye(2),20*np.eye(2),np.zeros((2,5))])
# exact Hewer PI on task 1 from u0
Phi,phi0=sch.tasks[0].reference.transition(0.01); Az,Bz=augmented_linear_model(A,B,c,Phi,phi0)
K=K0.copy(); Ks=lq.gains[0]
for i in range(6):
    Acl=Az-Bz@K; P=sl.solve_discrete_lyapunov(np.sqrt(g)*Acl.T,Qz+K.T@R@K)
    K=g*np.linalg.solve(R+g*Bz.T@P@Bz,Bz.T@P@Az)
    print('exact PI it',i+1,'relerr',round(np.linalg.norm(K-Ks)/np.linalg.norm(Ks),4),'ff',(-K[:,-1]).round(2))
print('LQ K1',Ks[:,4:8].round(2).tolist(),Ks[:,:4].round(1).tolist(),'ff',(-Ks[:,-1]).round(2))
for seed in seeds:
    ctl=LHLController(cfg,4,2,lambda x: B,seed)
    hist=[]; orig=ctl._pi_improve
    def wrap():
        orig(); Kf=K0-ctl.W_a.T; Kq=lq.gains[ctl.task]
        hist.append((ctl.task,ctl.task_k,round(float(np.linalg.norm(Kf-Kq)/np.linalg.norm(Kq)),3),round(float(np.linalg.norm((Kf-Kq)[:,:4])/np.linalg.norm(Kq[:,:4])),3),np.abs(Kf-Kq)[:,4:8].max().round(2),(-Kf[:,-1]).round(1).tolist()))
    ctl._pi_improve=wrap
    t=time.time(); r=rollout(Lin(),ctl,sch,seed=seed)
    e=r.x[:-1]-r.xd[:-1]; row={'seed':seed,'div':r.diverged_at,'sec':round(time.time()-t)}
    for i,(a,b) in enumerate(sch.bounds):
        ee=e[a:b]; row[f'rms{i+1}']=round(float(np.sqrt(np.mean(np.sum(ee**2,1)))),4); row[f'tail{i+1}']=round(float(np.sqrt(np.mean(np.sum(ee[-1000:]**2,1)))),4)
    print(json.dumps(row)); [print('  ',h) for h in hist]
    Kf=K0-ctl.W_a.T; print('  final K', Kf[:,:4].round(1).tolist())
