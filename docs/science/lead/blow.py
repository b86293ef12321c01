import numpy as np
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.plants.plant import AnalyticPlant
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.schedule import paper_multitask
import sys
ov=dict((k, eval(v)) for k,v in (a.split('=') for a in sys.argv[1:]))
cfg=get_preset('stable').replace(**ov)
p=AnalyticPlant(); c=LHLController(cfg,4,2,p.input_matrix,0)
s=paper_multitask((1500,1500,1500)); xd=s.xd_array(); x=p.reset(np.array([0,1,1,0.]))
names=[]
lab=['e1','e2','e3','e4','d1','d2','d3','d4','1']
for i,j in zip(*c.cfeat.iu): names.append(lab[i]+'*'+lab[j])
for k in range(4500):
    if k in s.switch_steps: c.task_switch(); print('switch', k)
    u=c.act(x,xd[k]); x1=p.step(u)
    try: d=c.learn(x,xd[k],u,x1,xd[k+1])
    except Exception as ex: print(k, ex); break
    if k%100==0 or (1500<=k<1530):
        w=c.w_c; i=np.argsort(-np.abs(w))[:3]
        ev=np.linalg.eigvalsh(c.sums.Sff/c.sums.n_eff)
        print(k, f"|w|={np.linalg.norm(w):.3g}", [(names[t], round(float(w[t]),1)) for t in i], f"td={d['td']:.3g} it={d['inner_iterations']} evmin={ev[0]:.2g} ev10={ev[10]:.2g}")
    x=x1
