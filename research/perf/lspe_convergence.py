"""Do the LSPE critic's 1 + L inner passes converge within a sample?  |eta step_j| / |w| per pass j over a run.

    python research/perf/lspe_convergence.py [--arm "paper arm"] [--L 10] [--steps 2000] [--seed 0]
        [--preset stable] [--tol 1e-10]

Runs ``--preset`` on ``--arm`` (the bench's arm setup, runs/bench.arm_setup; the paper arm runs the
preset as it is) over one task of ``--steps`` samples on the callback route, then replays the record's
transitions into a fresh controller of the same seed (the same learning path) through a compiled copy
of core/step.lspe_critic's passes that records, for every sample k and pass j, the relative change
|eta step_j| / |w_j| (w_j the weights before pass j) and whether the pass was taken.  Prints, per pass,
quantiles of that ratio over the samples after the first ``--skip`` (default 200), and the fraction of
samples whose pass j would be skipped by a relative tolerance ``--tol`` on the previous pass
(|eta step_{j-1}| <= tol |w_{j-1}|): what an early stop on that tolerance would save.
"""
from __future__ import annotations

import argparse
import os
import tempfile

import numpy as np
from numba import njit

from lhl_mujoco.backends import numba_step  # noqa: F401 - registers the kernels with numba
from lhl_mujoco.core import step as S
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.laws import lspe_direction, lspe_preconditioner, utility
from lhl_mujoco.core.presets import get_preset
from lhl_mujoco.core.problem import paper_arm_input_matrix
from lhl_mujoco.core.replay import sums_add
from lhl_mujoco.runs import bench as B
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task


@njit(cache=False)
def replay(c, X, xd, xdn, U, g, ut, rel):
    """learn_step's LSPE path (no pinned block, no hold) over the record; rel[k, j] = |eta step_j| / |w_j|
    (NaN where pass j was not taken)."""
    n = U.shape[0]
    for k in range(n):
        x, x1 = X[k], X[k + 1]
        Xa = S.augment(x, xd[k], c.Xa)
        Xa1 = S.augment(x1, xdn[k], c.Xa1)
        L = utility(Xa[: c.n], U[k], c.Q, c.R)
        if c.g_dt > 0.0:
            paper_arm_input_matrix(x, c.g_dt, g)
        if c.critic_only_noise and not S.noise_active(c, k, k):
            S.critic_td(c, Xa, Xa1, L)
        else:
            p = c.p
            S.critic_td(c, Xa, Xa1, L)
            phi = c.H_c0[0, :p]
            sums_add(c.Sff, c.Sfd, c.SfL, c.n_eff, c.rho, phi, c.dphi, L)
            n_eff = c.n_eff[0]
            rs = c.rscale[0] * c.rho
            refresh = not n_eff <= c.tol_scale * rs
            if refresh:
                rs = c.tol_scale * n_eff
            if not lspe_preconditioner(c.Sff, n_eff, c.delta, c.diag_ridge, c.F_w, 0.0, refresh, c.tol_scale, c.rho, phi,
                                       c.chol, c.M, c.tmp_p, c.free):
                return -1
            c.rscale[0] = rs
            w = c.w_c
            c.g_w[:] = 0.0
            prev = np.inf
            for j in range(1 + c.L):
                size = lspe_direction(w, c.chol, c.SfL, c.Sfd, c.g_w, c.r, c.step)
                if size > prev:
                    break
                prev = size
                nw = np.sqrt(w @ w)
                rel[k, j] = c.eta * np.sqrt(size) / nw if nw > 0 else np.inf
                w += c.eta * c.step
        S.actor_step(c, Xa, Xa1, U[k], g, k, ut)
    return 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arm", default="paper arm", choices=B.ARMS)
    ap.add_argument("--preset", default="stable")
    ap.add_argument("--L", type=int, default=10)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip", type=int, default=200)
    ap.add_argument("--tol", type=float, default=1e-10)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = B._arm_paths(tmp)[a.arm] if a.arm != "paper arm" else None
        plant, cfg, ref, x0 = B.arm_setup(a.arm, path, a.L)
    if a.preset != "stable":
        base = get_preset(a.preset)
        cfg = base.replace(**{"critic.inner_iterations": a.L}) if a.arm == "paper arm" else cfg
    assert cfg.critic.law == "lspe" and cfg.critic.ee_block == "learned" and cfg.actor.pi_block == 0 and not cfg.critic.ewc
    sched = ReferenceSchedule((Task(ref, a.steps),))
    xd, xdn = sched.xd_array(), sched.xd_next_array()
    rec = rollout(plant, LHLController(cfg, plant, a.seed, backend="numba"), sched, x0, seed=a.seed, callback_route=True)
    n = rec.valid_steps
    X, U = np.ascontiguousarray(rec.x[: n + 1]), np.ascontiguousarray(rec.u[:n])
    c = LHLController(cfg, plant, a.seed, backend="numba")
    c._bind()
    g = c._g_scratch if c._g_dt > 0.0 else np.zeros((plant.n, plant.m))
    rel = np.full((n, 1 + a.L), np.nan)
    assert replay(c._ctx, X, xd, xdn, U, g, np.zeros(plant.m), rel) == 0
    print(f"{a.arm}, {a.preset} L={a.L}, p={c.cfeat.dim}, seed {a.seed}, {n} samples (samples {a.skip}.. summarised); "
          f"load {os.getloadavg()[0]:.2f}")
    R = rel[a.skip:]
    print("  pass   taken   median |eta step|/|w|     p90        max      skipped at tol (previous pass <= tol)")
    for j in range(1 + a.L):
        col = R[:, j]
        ok = np.isfinite(col)
        q = np.quantile(col[ok], [0.5, 0.9, 1.0]) if ok.any() else [np.nan] * 3
        skip = np.mean(R[:, j - 1] <= a.tol) if j > 0 else 0.0
        print(f"  {j:>4} {ok.mean():7.3f}   {q[0]:18.3e} {q[1]:10.3e} {q[2]:10.3e}   {skip:8.3f}")
    with np.errstate(invalid="ignore"):
        ratio = R[:, 1:] / R[:, :-1]
    r = ratio[np.isfinite(ratio)]
    print(f"  contraction |step_j+1| / |step_j|: median {np.median(r):.3f}, p10 {np.quantile(r, 0.1):.3f}, "
          f"p90 {np.quantile(r, 0.9):.3f}")


if __name__ == "__main__":
    main()
