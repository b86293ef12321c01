class P:
    n,m,dt=4,2,0.01
    def reset(self,x0): self.x=np.array(x0,float); return self.x.copy()
    def step(self,u): self.x=dyn.step_rk4(self.x,u); return self.x.copy()
    def input_matrix(self,x): return dyn.input_matrix(x)
