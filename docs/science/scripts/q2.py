import numpy as np, sys, json
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import paper_multitask
exec(open('shim.py').read())
name=sys.argv[1]; seeds=[int(s) for s in sys.argv[2].split(',')]
over={k:eval(v) for k,v in (a.split('=',1) for a in sys.argv[3:])}
cfg=get_preset(name).replace(**over)
sch=paper_multitask((3000,3000,4000))
res=[]
for seed in seeds:
    c=LHLController(cfg,4,2,lambda x: dyn.input_matrix(x),seed)
    r=rollout(P(),c,sch,seed=seed)
    e=r.x[:-1]-r.xd[:-1]; row={'seed':seed,'div':r.diverged_at}
    for i,(a,b) in enumerate(sch.bounds):
        ee=e[a:b]
        row[f'rms{i+1}']=float(np.sqrt(np.mean(np.sum(ee**2,1)))); row[f'tail{i+1}']=float(np.sqrt(np.mean(np.sum(ee[-1000:]**2,1))))
        row[f'cost{i+1}']=float(np.sum(r.cost[a:b])); row[f'ff{i+1}']=np.round(r.feedforward[b-1],1).tolist()
    td=np.abs(r.td[:1000]); sm=np.convolve(td,np.ones(25)/25,'valid'); floor=np.median(sm[500:975])
    row['tde_hit']=int(np.argmax(sm<=1.5*floor)); row['total']=sum(row[f'cost{i}'] for i in (1,2,3))
    res.append(row)
    print(json.dumps(row),flush=True)
tag=sys.argv[-1] if len(sys.argv)>3 else name
json.dump(res,open(f'res_{name}_{abs(hash(str(over)))%10**6}.json','w'))
