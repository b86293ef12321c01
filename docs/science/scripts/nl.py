import numpy as np, sys, json, time
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.runs.baselines import PDController
from lhl_mujoco.plants.plant import AnalyticPlant
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_multitask
name=sys.argv[1]; seeds=[int(s) for s in sys.argv[2].split(',')]
over={k:eval(v) for k,v in (a.split('=',1) for a in sys.argv[3:])}
sch=paper_multitask((3000,3000,4000))
for seed in seeds:
    t=time.time()
    if name=='u0': c=PDController(Q=np.eye(4),R=1e-4*np.eye(2))
    else: c=LHLController(get_preset(name).replace(**over),4,2,lambda x: dyn.input_matrix(x),seed)
    r=rollout(AnalyticPlant(),c,sch,seed=seed)
    e=r.x[:-1]-r.xd[:-1]; row={'name':name,'seed':seed,'div':r.diverged_at,'sec':round(time.time()-t)}
    for i,(a,b) in enumerate(sch.bounds):
        ee=e[a:b]; row[f'rms{i+1}']=float(np.sqrt(np.mean(np.sum(ee**2,1)))); row[f'tail{i+1}']=float(np.sqrt(np.mean(np.sum(ee[-1000:]**2,1))))
        row[f'cost{i+1}']=float(np.sum(r.cost[a:b]))
        if name!='u0': row[f'ff{i+1}']=np.round(r.feedforward[b-1],1).tolist()
    if name!='u0': row['W_ff_rest']=np.round(c.W_a[-1]+c.W_a[4:8].T@np.zeros(4),1).tolist()
    row['total']=row['cost1']+row['cost2']+row['cost3']
    print(json.dumps(row),flush=True)
