import numpy as np, sys, scipy.linalg as sl
exec(open('lin.py').read().split("for seed in seeds:")[0])
from lhl_mujoco.core import laws
ctl=LHLController(cfg,4,2,lambda x: B,0)
N=cfg.actor.pi_block
def greedyK(Pm):
    # gain implied by quadratic critic z'Pz over Z=[X;1]: u* = -(R+gB'PB)^-1 g B'(P Az Z)
    Bz9=np.vstack([B,np.zeros((5,2))])
    return g*np.linalg.solve(R+g*Bz9.T@Pm@Bz9,Bz9.T@Pm@Az)
Acl=Az-Bz@K0; Pex=sl.solve_discrete_lyapunov(np.sqrt(g)*Acl.T,Qz+K0.T@R@K0)
Kex=greedyK(Pex)
orig=ctl._pi_improve
def wrap():
    S=ctl.sums; Pm=ctl.cfeat.to_matrix(ctl.w_c)
    d=np.sqrt(np.diag(S.Sff)); M=-(S.Sfd/d[:,None])/d[None,:]
    ev=np.linalg.svd(S.Sff/np.outer(d,d),compute_uv=False); print('scaled sv',np.array2string(ev[15:32],precision=1))
    wl=np.linalg.lstsq(M,S.SfL/d,rcond=1e-12)[0]/d; Pl=ctl.cfeat.to_matrix(wl)
    for nm,PP in (('lspe',Pm),('lstd',Pl)):
        Kg=greedyK(PP); print(nm,'Pee relerr',round(np.linalg.norm(PP[:4,:4]-Pex[:4,:4])/np.linalg.norm(Pex[:4,:4]),3),'greedy-gain err vs exact', round(np.linalg.norm(Kg-Kex)/np.linalg.norm(Kex),3),'e-part',round(np.linalg.norm((Kg-Kex)[:,:4])/np.linalg.norm(Kex[:,:4]),3))
    wex=ctl.cfeat.from_matrix(Pex); ic=ctl.cfeat.dim-1
    col=S.Sfd[:,ic]; r0=S.SfL+S.Sfd@wex; cst=-(col@r0)/(col@col); r=r0+cst*col
    print('resid exact/|SfL|',np.linalg.norm(r)/np.linalg.norm(S.SfL),'const',cst)
    xs=np.array([d[0][4:] for d in ctl._pi_data]); x1=np.array([d[1][4:] for d in ctl._pi_data]); print('xd Markov err',np.abs(x1-xs@Phi.T-phi0).max())
    print('cond Sff',np.linalg.cond(S.Sff/S.n_eff)); raise SystemExit
ctl._pi_improve=wrap
try: rollout(Lin(),ctl,sch,seed=0)
except SystemExit: pass
