"""Where the compiled sample's time goes: `stable` (L = 10 by default) on one arm of the bench, component by component.

    python research/perf/profile_sample.py [--steps 2000] [--L 10] [--arm "paper arm"] [--reps 3] [--preset stable]
        [--tau 0]

1. A rollout on the callback route (the compiled closed loop of backends/numba_loop.py, every trace), as
   ``lhl-mujoco bench --loop`` runs it: its wall time per sample, and a bare Python mj_step + PD loop's.
2. The same samples replayed into a fresh controller (same seed, so the same learning path) in one
   compiled loop: ``numba_step.act_entry`` and ``learn_entry`` as the closed loop calls them (their sum is
   the controller's share of the rollout; the rest is the loop's MuJoCo calls, traces and Python).
3. The replay once more through an instrumented copy of ``core/step.learn_step`` on the path ``--preset``
   takes (LSPE critic, no critic consolidation, no pi_block: asserted; the pinned e-e block of D33 with its
   gather onto the p_free fitted features, or not), with the CPU's cycle counter read between
   components: the checks / augment / utility / g(x), the critic's features + TD error (14) (with D33's pin and
   the gather), the sums' rank-one updates (replay.sums_add), the preconditioner's factor (the scaled rank-one
   update linalg.chol_update_scaled, or a refresh), the 1 + L LSPE passes (gemv + cho_solve each, and the
   scatter), the actor step, the weight norms.  ``--tau`` sets critic.lspe_tolerance (D38: L 3, tau 16).  The cycle counter
   is converted to microseconds against ``time.perf_counter`` over the whole replay.

Every replay starts from a fresh controller of the same seed, so each is the same arithmetic.  The
instrumented copy must total what learn_entry costs (printed side by side).  Timings are medians over
``--reps`` runs; quote the load average printed with them.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from lhl_mujoco.backends import numba_step
from lhl_mujoco.core import step as S
from lhl_mujoco.core.controller import LHLController
from lhl_mujoco.core.laws import lspe_direction, lspe_preconditioner, utility
from lhl_mujoco.core.linalg import axpy, rank1, rank1_sym
from lhl_mujoco.core.problem import paper_arm_input_matrix
from lhl_mujoco.runs import bench as B
from lhl_mujoco.runs.rollout import rollout
from lhl_mujoco.runs.schedule import ReferenceSchedule, Task


@intrinsic
def _cycles(typingctx):
    """llvm.readcyclecounter (rdtsc on x86-64)."""
    sig = types.int64()

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=fnty)
        return builder.call(fn, [])

    return sig, codegen


NAMES = ("act", "checks+augment+utility+g", "critic features + TD", "sums: S_phiphi rank-one (upper)", "sums: S_phidphi rank-one",
         "sums: S_phiL, n_eff", "factor: scaled rank-one update", "factor: refresh (exact O(p^3))", "LSPE passes (1+L)",
         "actor step", "weight norms")
I_REFRESH = 7
I_PASSES = 8


@njit(cache=False)
def replay_entries(c, X, xd, xdn, U, noise, g, out, ut, u, uh):
    """act_entry + learn_entry over the record, as the closed loop calls them; returns cycles."""
    n = U.shape[0]
    t0 = _cycles()
    for k in range(n):
        numba_step.act_entry(c, X[k], xd[k], k, k, noise, k % noise.shape[0], True, u, uh)
        s = numba_step.learn_entry(c, X[k], xd[k], U[k], X[k + 1], xdn[k], g, k, k, 0, out, ut)
        if s != 0:
            return -s
    return _cycles() - t0


@njit(cache=False)
def replay_learn_only(c, X, xd, xdn, U, g, out, ut):
    n = U.shape[0]
    t0 = _cycles()
    for k in range(n):
        s = numba_step.learn_entry(c, X[k], xd[k], U[k], X[k + 1], xdn[k], g, k, k, 0, out, ut)
        if s != 0:
            return -s
    return _cycles() - t0


@njit(cache=False)
def replay_instrumented(c, X, xd, xdn, U, noise, g, out, ut, u, uh, cyc, passes, refreshes):
    """The same replay with learn_step's LSPE path inlined and the cycle counter read between parts
    (cyc[i] += cycles of NAMES[i]); passes[0] += the LSPE passes taken, refreshes[0] += the exact refactorisations."""
    n = U.shape[0]
    for k in range(n):
        t0 = _cycles()
        S.act_step(c, X[k], xd[k], k, k, noise, k % noise.shape[0], True, u, uh)
        t1 = _cycles()
        cyc[0] += t1 - t0
        x, x1 = X[k], X[k + 1]
        if S.check_input(x, c.n, 0) + S.check_input(xd[k], c.n, 1) + S.check_input(U[k], c.m, 2) \
                + S.check_input(x1, c.n, 3) + S.check_input(xdn[k], c.n, 4) != 0:
            return -1
        Xa = S.augment(x, xd[k], c.Xa)
        Xa1 = S.augment(x1, xdn[k], c.Xa1)
        L = utility(Xa[: c.n], U[k], c.Q, c.R)
        if c.g_dt > 0.0:
            paper_arm_input_matrix(x, c.g_dt, g)
        t2 = _cycles()
        cyc[1] += t2 - t1
        # lspe_critic (core/step.py), no hold
        if c.ee_u0 and not S.pin_ee_block(c, g):
            return -3
        p = c.p
        E0 = S.critic_td(c, Xa, Xa1, L)
        phi = c.H_c0[0, :p]
        if c.ee_u0:
            for j in range(c.ee_idx.shape[0]):
                f = c.ee_idx[j]
                L += c.w_c[f] * c.dphi[f]
                phi[f] = 0.0
                c.dphi[f] = 0.0
        fr = c.free
        pf = fr.shape[0]
        w = c.w_c
        for i in range(pf):
            f = fr[i]
            c.phi_f[i] = phi[f]
            c.dphi_f[i] = c.dphi[f]
            c.w_f[i] = w[f]
        phi = c.phi_f
        t3 = _cycles()
        cyc[2] += t3 - t2
        # replay.sums_add, one sum at a time
        rank1_sym(c.Sff, c.rho, phi)
        t3a = _cycles()
        rank1(c.Sfd, c.rho, phi, c.dphi_f)
        t3b = _cycles()
        c.SfL *= c.rho
        c.SfL += L * phi
        c.n_eff[0] = c.rho * c.n_eff[0] + 1.0
        t4 = _cycles()
        cyc[3] += t3a - t3
        cyc[4] += t3b - t3a
        cyc[5] += t4 - t3b
        n_eff = c.n_eff[0]
        rs = c.rscale[0] * c.rho
        refresh = not n_eff <= c.tol_scale * rs
        if refresh:
            rs = c.tol_scale * n_eff
        if not lspe_preconditioner(c.Sff, n_eff, c.delta, c.diag_ridge, c.F_w, 0.0, refresh, c.tol_scale, c.rho, phi,
                                   c.chol, c.M, c.tmp_p, fr):
            return -2
        c.rscale[0] = rs
        t5 = _cycles()
        if refresh:
            cyc[7] += t5 - t4
            refreshes[0] += 1
        else:
            cyc[6] += t5 - t4
        c.g_f[:] = 0.0
        prev = np.inf
        for _ in range(1 + c.L):
            size = lspe_direction(c.w_f, c.chol, c.SfL, c.Sfd, c.g_f, c.r, c.step)
            if size > prev:
                break
            prev = size
            axpy(c.eta, c.step, c.w_f)
            for i in range(pf):
                w[fr[i]] = c.w_f[i]
            passes[0] += 1
        t6 = _cycles()
        cyc[8] += t6 - t5
        S.actor_step(c, Xa, Xa1, U[k], g, k, ut)
        t7 = _cycles()
        cyc[9] += t7 - t6
        cn, an, ok = S.weight_norms(c)
        out[0] = E0
        out[2] = cn
        out[3] = an
        t8 = _cycles()
        cyc[10] += t8 - t7
    return 0


def _ghz() -> float:
    _cycles_py()  # compiled before the clock starts
    t0, c0 = time.perf_counter(), _cycles_py()
    time.sleep(0.2)
    return (_cycles_py() - c0) / (time.perf_counter() - t0) / 1e9


@njit(cache=False)
def _cycles_nb():
    return _cycles()


def _cycles_py():
    return _cycles_nb()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--L", type=int, default=10)
    ap.add_argument("--arm", default="paper arm", choices=B.ARMS)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--preset", default="stable")
    ap.add_argument("--tau", type=float, default=0.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = B._arm_paths(tmp)[a.arm] if a.arm != "paper arm" else None
        plant, cfg, ref, x0 = B.arm_setup(a.arm, path, a.L, a.preset)
        cfg = cfg.replace(**{"critic.lspe_tolerance": a.tau})
        sched = ReferenceSchedule((Task(ref, a.steps),))
        xd, xdn = sched.xd_array(), sched.xd_next_array()
        assert cfg.critic.law == "lspe" and cfg.actor.pi_block == 0 and not cfg.critic.ewc
        ghz = _ghz()
        roll, bare, rec = [], [], None
        pd = B.PDController(plant.n, plant.m, cfg.kp, cfg.kd, np.diag(cfg.Q), np.diag(cfg.R))
        for _ in range(a.reps + 1):
            ctrl = LHLController(cfg, plant, 0, backend="numba")
            t0 = time.perf_counter()
            rec = rollout(plant, ctrl, sched, x0, seed=0, callback_route=True)
            roll.append(1e6 * (time.perf_counter() - t0) / a.steps)
            t0 = time.perf_counter()
            B._bare_pd_loop(plant, xd, pd.K, x0)
            bare.append(1e6 * (time.perf_counter() - t0) / a.steps)
        assert rec.meta.get("native_loop") == "on", rec.meta.get("native_loop")
        n = rec.valid_steps
        X, U = np.ascontiguousarray(rec.x[: n + 1]), np.ascontiguousarray(rec.u[:n])
        m = plant.m
        noise = np.random.default_rng(0).standard_normal((256, m))

        def fresh():
            c = LHLController(cfg, plant, 0, backend="numba")
            c._bind()
            g = c._g_scratch if c._g_dt > 0.0 else np.zeros((plant.n, m))
            return c, g

        ent, lrn, ins, cyc_all = [], [], [], []
        for _ in range(a.reps + 1):
            c, g = fresh()
            cyc = replay_entries(c._ctx, X, xd, xdn, U, noise, g, np.zeros(4), np.zeros(m), np.zeros(m), np.zeros(m))
            assert cyc > 0, cyc
            ent.append(cyc / ghz / 1e3 / n)
            c, g = fresh()
            lrn.append(replay_learn_only(c._ctx, X, xd, xdn, U, g, np.zeros(4), np.zeros(m)) / ghz / 1e3 / n)
            c, g = fresh()
            cc, passes, refreshes = np.zeros(len(NAMES), np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64)
            t0 = time.perf_counter()
            s = replay_instrumented(c._ctx, X, xd, xdn, U, noise, g, np.zeros(4), np.zeros(m), np.zeros(m), np.zeros(m),
                                    cc, passes, refreshes)
            ins.append(1e6 * (time.perf_counter() - t0) / n)
            assert s == 0, s
            cyc_all.append(cc / ghz / 1e3 / n)
        med = lambda v: float(np.median(v[1:]))  # noqa: E731 - the first round compiles / warms up
        comp = np.median(np.array(cyc_all[1:]), axis=0)
        print(f"{a.arm}, {a.preset} L={a.L} tau={a.tau:g}, p={c.cfeat.dim}, p_free={c.state.sums.dim}, {n} samples; load average {os.getloadavg()[0]:.2f} / "
              f"{os.getloadavg()[1]:.2f}; cycle counter {ghz:.3f} GHz; median of {a.reps}")
        print(f"  bare Python mj_step + PD loop           {med(bare):8.2f} us/sample")
        print(f"  rollout, callback route (compiled loop) {med(roll):8.2f} us/sample  ({med(roll) / med(bare):.2f}x bare)")
        print(f"  act_entry + learn_entry replayed         {med(ent):8.2f} us/sample  (the loop's rest: "
              f"{med(roll) - med(ent):.2f} us: MuJoCo, g(x) from MuJoCo, traces, Python between windows)")
        print(f"  learn_entry alone                        {med(lrn):8.2f} us/sample")
        print(f"  instrumented copy (act + learn)          {med(ins):8.2f} us/sample, by part:")
        for name, v in zip(NAMES, comp):
            print(f"    {name:<38}{v:8.2f} us")
        print(f"    {'(sum)':<38}{comp.sum():8.2f} us; LSPE passes per sample {passes[0] / n:.2f}, "
              f"{comp[I_PASSES] / max(passes[0] / n, 1e-9):.2f} us each; refreshes {refreshes[0]} of {n} samples "
              f"(one every {n / max(refreshes[0], 1):.1f}), {comp[I_REFRESH] * n / max(refreshes[0], 1):.0f} us each; "
              f"tau = {c.tolerance:.3f}")


if __name__ == "__main__":
    main()
