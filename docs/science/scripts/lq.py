import numpy as np, scipy.linalg as sl
from lhl_mujoco.plants import dynamics as dyn
x0=np.zeros(4); u0=np.array([29.4,9.8])
f=lambda x,u: dyn.step_rk4(x,u)
eps=1e-6
A=np.array([(f(x0+eps*np.eye(4)[i],u0)-f(x0-eps*np.eye(4)[i],u0))/(2*eps) for i in range(4)]).T
B=np.array([(f(x0,u0+eps*np.eye(2)[i])-f(x0,u0-eps*np.eye(2)[i]))/(2*eps) for i in range(2)]).T
g=0.99; Q=np.eye(4); R=1e-4*np.eye(2)
K0=np.hstack([100*np.eye(2),20*np.eye(2)])
Acl=A-B@K0
P=sl.solve_discrete_lyapunov(np.sqrt(g)*Acl.T, Q+K0.T@R@K0)
K=np.linalg.solve(R+g*B.T@P@B, g*B.T@P@A)
print('greedy on V^u0: K=',K.round(1)); print('GtPG/R',np.diag(g*B.T@P@B/R))
Ps=sl.solve_discrete_are(np.sqrt(g)*A,B,Q,R/g) 
Ks=np.linalg.solve(R+g*B.T@Ps@B, g*B.T@Ps@A); print('optimal K',Ks.round(1))
print('P_u0 diag',np.diag(P).round(3))
