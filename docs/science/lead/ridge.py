import sys, numpy as np
from lhl_mujoco.runs.studies import RunSpec, run_spec
ov=tuple((k, eval(v)) for k,v in (a.split('=') for a in sys.argv[1:]))
for steps in [(300,300,300),(3000,3000,4000)]:
    rows=[]
    for s in range(5):
        r=run_spec(RunSpec(label='s', controller='stable', seed=s, plant='analytic', steps=steps, overrides=ov))
        e=r.e[:-1]; b=r.task_bounds
        rows.append((r.diverged_at, [np.sqrt(np.nanmean(np.sum(e[a:c]**2,1))) for a,c in b], [np.sqrt(np.nanmean(np.sum(e[c-1000:c]**2,1))) for a,c in b], np.nanmax(r.critic_norm)))
    print(steps, 'div', [x[0] for x in rows], 'rms', np.round(np.mean([x[1] for x in rows],0),3), 'tail', np.round(np.mean([x[2] for x in rows],0),3), 'wmax %.2g'%max(x[3] for x in rows))
