import numpy as np
from lhl_mujoco.plants import dynamics as dyn
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import single_task
exec(open('shim.py').read())
res={}
for L in (10,0):
  for s in range(5):
    c=LHLController(get_preset('stable').replace(**{'critic.inner_iterations':L}),4,2,lambda x: dyn.input_matrix(x),s)
    r=rollout(P(),c,single_task(1000),seed=s)
    sm=np.convolve(np.abs(r.td),np.ones(25)/25,'valid'); res[(L,s)]=sm
for s in range(5):
    f10=np.median(res[(10,s)][500:]); f0=np.median(res[(0,s)][500:])
    lvl=1.5*max(f10,f0)
    print(s, f"floor L10={f10:.3g} L0={f0:.3g}  own-floor hit L10={np.argmax(res[(10,s)]<=1.5*f10)} L0={np.argmax(res[(0,s)]<=1.5*f0)}  common-level({lvl:.3g}) hit L10={np.argmax(res[(10,s)]<=lvl)} L0={np.argmax(res[(0,s)]<=lvl)}")
