import numpy as np, time, sys
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_multitask, single_task
class P:
    n,m,dt=4,2,0.01
    def reset(self,x0): self.x=np.array(x0,float); return self.x.copy()
    def step(self,u): self.x=dyn.step_rk4(self.x,u); return self.x.copy()
    def input_matrix(self,x): return dyn.input_matrix(x)
name=sys.argv[1]; steps=[int(s) for s in sys.argv[2].split(',')]; seeds=range(int(sys.argv[3]) if len(sys.argv)>3 else 1)
for seed in seeds:
    cfg=get_preset(name)
    c=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),seed)
    sch=paper_multitask(steps) if len(steps)==3 else single_task(steps[0])
    t=time.time(); r=rollout(P(),c,sch,seed=seed); el=time.time()-t
    e=r.x[:-1]-r.xd[:-1]
    out=[]
    for a,b in sch.bounds:
        ee=e[a:b]; ee=ee[np.isfinite(ee).all(1)]
        tail=ee[-1000:] if len(ee) else ee
        out.append(f"rms={np.sqrt(np.mean(np.sum(ee**2,1))) if len(ee) else np.nan:.3f} tail={np.sqrt(np.mean(np.sum(tail**2,1))) if len(tail) else np.nan:.3f} cost={np.nansum(r.cost[a:b]):.1f} ff={np.nanmean(r.feedforward[b-100:b],0).round(1)}")
    print(name, seed, f"{el:.1f}s {1e6*el/sch.total_steps:.0f}us/step div={r.diverged_at} {r.meta.get('divergence_reason')}", *out, sep='\n  ')
