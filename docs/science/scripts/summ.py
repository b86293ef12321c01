import json,sys,numpy as np
for f in sys.argv[1:]:
    rows=[json.loads(l) for l in open(f)]
    div=sum(r['div'] is not None for r in rows)
    out=f"{f:14s} n={len(rows)} div={div} "
    for k in ['rms1','tail1','cost1','rms2','tail2','cost2','rms3','tail3','cost3','total','tde_hit']:
        v=np.array([r[k] if r[k] is not None else np.nan for r in rows],float)
        out+=f"{k}={np.nanmean(v):.3f}±{np.nanstd(v):.3f} " if 'cost' not in k and k!='total' and k!='tde_hit' else f"{k}={np.nanmean(v):.0f}±{np.nanstd(v):.0f} "
    print(out); print('   ff3:',[r['ff3'] for r in rows])
