# offline critic diagnostic: fixed policy u0+noise (trajectory independent of the critic),
# replay LSPE exactly as the controller does, for many settings; compare with exact V^u0 on linearised arm
import numpy as np, sys, scipy.linalg as sl
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core import laws
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import single_task
from lhl_mujoco.runs.baselines import arm_linearization, augmented_linear_model
from lhl_mujoco.core.networks import QuadraticFeatures
A,B,c=arm_linearization()
sch=single_task(3000); Phi,phi0=sch.tasks[0].reference.transition(0.01)
Az,Bz=augmented_linear_model(A,B,c,Phi,phi0)
class Arm:
    n,m=4,2
    def reset(s,x0): s.x=np.array(x0,float); return s.x.copy()
    def step(s,u): s.x=dyn.step_rk4(s.x,u); return s.x.copy()
class Lin(Arm):
    def step(s,u): s.x=A@s.x+B@u+c; return s.x.copy()
gam=0.99; R=1e-4*np.eye(2)
K0=np.hstack([100*np.eye(2),20*np.eye(2)]); K0z=np.hstack([K0,np.zeros((2,5))])
Qz=np.zeros((9,9)); Qz[:4,:4]=np.eye(4)
Acl=Az-Bz@K0z
Pex=sl.solve_discrete_lyapunov(np.sqrt(gam)*Acl.T, Qz+K0z.T@R@K0z)
def greedy(P): return gam*np.linalg.solve(R+gam*Bz.T@P@Bz, Bz.T@P@Az)
Kex=greedy(Pex)
def traj(kind,sig,seed):
    cfg=get_preset('stable').replace(**{'actor.alpha_u':0.0,'noise_std':sig})
    ctl=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),seed)
    r=rollout(Lin() if kind=='lin' else Arm(),ctl,sch,seed=seed)
    X=np.hstack([r.x-r.xd, r.xd]); L=laws.utility(X[:-1,:4],r.u,np.eye(4),R)
    return X,L
def lspe(X,L,rho,delta,scale,eta=0.5,iters=11,snap=(1000,2000,2999)):
    s=np.ones(8) if scale is None else np.asarray(scale,float)
    f=QuadraticFeatures(8); Ph=f(X*s); p=Ph.shape[1]
    Sff=np.zeros((p,p)); Sfd=np.zeros((p,p)); SfL=np.zeros(p); n=0; w=np.zeros(p); out={}
    S=np.diag(np.r_[s,1.0])
    for k in range(len(L)):
        phi,phi1=Ph[k],Ph[k+1]; dphi=gam*phi1-phi
        Sff=rho*Sff+np.outer(phi,phi); Sfd=rho*Sfd+np.outer(phi,dphi); SfL=rho*SfL+phi*L[k]; n=rho*n+1
        ch=np.linalg.cholesky(Sff+delta*n*np.eye(p)); prev=np.inf
        for _ in range(iters):
            w2,st=laws.lspe_step(w,ch,SfL,Sfd,eta); sz=st@st
            if sz>prev: break
            prev=sz; w=w2
        if k+1 in snap:
            out[k+1]=S@f.to_matrix(w)@S
    return out,X
def visit(P,X,k):
    Z=np.hstack([X[k-500:k],np.ones((500,1))]); u0=-Z[:,:4]@K0.T
    uh=-Z@greedy(P).T; ue=-Z@Kex.T
    return f"vis[{k-500},{k}): mean(u*-u0) hat={np.mean(uh-u0,0).round(1)} exact={np.mean(ue-u0,0).round(1)} rms(u*hat-u*ex)={np.sqrt(np.mean((uh-ue)**2,0)).round(1)}"

def rep(P,k,tag):
    K=greedy(P); ee=np.s_[:4,:4]
    re=np.linalg.norm(P[ee]-Pex[ee])/np.linalg.norm(Pex[ee])
    return f"{tag} k={k}: ee-err={re:.2f} Kp={np.diag(K[:,:2]).round(0)} Kd={np.diag(K[:,2:4]).round(0)} ff={(-K[:,-1]).round(1)}"
if __name__=='__main__':
    print(f"exact: Kp={np.diag(Kex[:,:2]).round(0)} Kd={np.diag(Kex[:,2:4]).round(0)} ff={(-Kex[:,-1]).round(1)}  Pee diag={np.diag(Pex)[:4].round(3)} Pe1={Pex[:4,-1].round(3)}")
    kind=sys.argv[1]; sig=float(sys.argv[2]); seed=int(sys.argv[3])
    X,L=traj(kind,sig,seed)
    e=X[:2000,:4]; print(kind,'sig',sig,'std e',e[500:2000].std(0).round(4),'std xd', X[:2000,4:].std(0).round(3))
    sc=1/np.r_[e[500:2000].std(0), np.ones(4)]
    for (rho,delta,scale,eta,it) in eval(sys.argv[4]):
        scl={'none':None,'e':sc}[scale]
        o,_=lspe(X,L,rho,delta,scl,eta,it)
        print(f"rho={rho} delta={delta} scale={scale} eta={eta} L={it-1}:: "+" | ".join(rep(P,k,'') for k,P in o.items()),flush=True)
        print('     '+' | '.join(visit(P,X,k) for k,P in o.items() if k<=2000),flush=True)
