import json,sys,numpy as np
rows=[json.loads(l) for f in sys.argv[1:] for l in open(f) if l.startswith('{')]
names=list(dict.fromkeys(r['name'] for r in rows)); by={n:[r for r in rows if r['name']==n] for n in names}
ms=lambda v:f"{np.nanmean(v):.3f}±{np.nanstd(v):.3f}" if np.nanmax(np.abs(v))<50 else f"{np.nanmean(v):.0f}±{np.nanstd(v):.0f}"
print("| config | div | RMS t1 | RMS t2 | RMS t3 | tail t1 | tail t2 | tail t3 | cost t1 | cost t2 | cost t3 | total |"); print("|"+"---|"*12)
for n in names:
    R=by[n]; d=sum(r['div'] is not None for r in R)
    print(f"| {n} | {d}/5 | "+" | ".join(ms(np.array([r[k] for r in R],float)) for k in ['rms1','rms2','rms3','tail1','tail2','tail3','cost1','cost2','cost3','total'])+" |")
for n in names:
    if 'ff1' in by[n][0]: print(n,'ff t1/t3:',[(r['ff1'],r['ff3']) for r in by[n]])
if 'stable-pi' in by and 'stable-pi-no-lhl' in by:
    a,b=by['stable-pi'],by['stable-pi-no-lhl']
    for k in ['rms3','cost3','total']: print('LHL vs no-LHL',k,[round(100*(x[k]/y[k]-1),1) for x,y in zip(a,b)])
