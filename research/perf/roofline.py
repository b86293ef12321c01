"""The LSPE pass against this machine's memory roofline: bytes moved, GB/s and GFLOP/s achieved.

    python research/perf/roofline.py [--sizes 45,91,325,435] [--repeats 7]

One LSPE pass (core/laws.lspe_direction, then w += eta step, as core/step.lspe_critic runs it) reads
S_phidphi (p x p, 8 p^2 bytes) once for the gemv and the factor's upper triangle (8 p (p + 1) / 2 bytes)
twice, forward and backward sweep of cho_solve: about 16 p^2 bytes and 4 p^2 flops.  Timed here on the
compiled primitives, the passes chained as in a sample (each pass needs the previous pass's w).  The
roofline: the same bytes (S_phidphi flat, the triangle packed and read twice) streamed by a vectorised compiled sum from
contiguous memory (the best this core reads them from wherever they live: L1 / L2 at small p, L3 at p >= ~250 on this
machine's 512 KB L2), and the same for the sums' rank-one updates (replay.sums_add: S_phiphi and
S_phidphi read and written) and the factor's update (linalg.chol_update_scaled: scale by sqrt(rho) and the rank-one update in one sweep).  Timings are the
best of ``--repeats``; quote the load average printed with them.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import njit

from lhl_mujoco.backends import numba_step  # noqa: F401 - registers the kernels with numba
from lhl_mujoco.core.laws import lspe_direction, lspe_preconditioner
from lhl_mujoco.core.replay import sums_add


@njit(cache=False)
def passes(w, R, b, C, g, r, step, eta, n):
    for _ in range(n):
        lspe_direction(w, R, b, C, g, r, step)
        for i in range(w.shape[0]):
            w[i] += eta * step[i]


@njit(cache=False, fastmath=True)  # the sum in any order: vectorised, so it is limited by the loads alone
def _stream(a):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i]
    return s


@njit(cache=False)
def stream_pass(C, T, n):
    """Reads C (flat, p^2) once and T (the packed upper triangle, p (p + 1) / 2) twice per repeat: the
    pass's bytes, streamed from contiguous memory."""
    s = 0.0
    for _ in range(n):
        s += _stream(C) + _stream(T) + _stream(T)
    return s


@njit(cache=False)
def sums(Sff, Sfd, SfL, n_eff, rho, phi, dphi, n):
    for _ in range(n):
        sums_add(Sff, Sfd, SfL, n_eff, rho, phi, dphi, 1.0)


@njit(cache=False)
def stream_rw(A, B, n):
    """Reads and writes A and B (the sums' bytes) per repeat."""
    p = A.shape[0]
    for _ in range(n):
        for i in range(p):
            for j in range(p):
                A[i, j] = A[i, j] * 0.999 + 1e-3
                B[i, j] = B[i, j] * 0.999 + 1e-3


@njit(cache=False)
def factor_update(Sff, R, M, x, phi, rho, idx, n):
    for _ in range(n):
        lspe_preconditioner(Sff, 1.0, 1e-5, False, M, 0.0, False, 1.0, rho, phi, R, M, x, idx)


def best(f, args, n, repeats):
    f(*args, 1)
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f(*args, n)
        t.append((time.perf_counter() - t0) / n)
    return min(t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="45,91,325,435")
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} / {os.getloadavg()[1]:.2f}; one core, compiled (numba)")
    print(f"  {'p':>4} {'pass us':>9} {'MB':>6} {'GB/s':>6} {'GFLOP/s':>8} {'stream us':>10} {'GB/s':>6} | "
          f"{'sums us':>8} {'GB/s':>6} {'stream':>7} | {'factor us':>9}")
    for p in (int(s) for s in a.sizes.split(",")):
        rng = np.random.default_rng(0)
        A = rng.standard_normal((p, p)) / np.sqrt(p)
        Sff = A @ A.T + np.eye(p)
        R = np.linalg.cholesky(Sff).T.copy()
        C = -0.5 * Sff + 0.01 * rng.standard_normal((p, p))
        w, b = rng.standard_normal(p), rng.standard_normal(p)
        r, step, g = np.empty(p), np.empty(p), np.zeros(p)
        n = max(20, int(3e7 // (p * p)))
        # a contracting pass (M^-1 C ~ -I/2): w stays finite over many repeats
        t_pass = best(passes, (w, R, b, C, g, r, step, 0.5), n, a.repeats)
        t_stream = best(stream_pass, (C.ravel().copy(), R[np.triu_indices(p)].copy()), n, a.repeats)
        mb = (8 * p * p + 2 * 8 * p * (p + 1) / 2) / 1e6
        S1, S2 = Sff.copy(), C.copy()
        t_sums = best(sums, (S1, S2, np.zeros(p), np.ones(1), 0.98, b / np.sqrt(p), w / np.sqrt(p)), n, a.repeats)
        t_srw = best(stream_rw, (S1.copy(), S2.copy()), n, a.repeats)
        mb_sums = 4 * 8 * p * p / 1e6
        R2 = R.copy()
        t_fac = best(factor_update, (Sff, R2, np.empty((p, p)), np.empty(p), 0.1 * b / np.sqrt(p), 0.98, np.arange(p)),
                     max(10, n // 4), a.repeats)
        print(f"  {p:>4} {1e6 * t_pass:>9.2f} {mb:>6.2f} {mb / t_pass / 1e3:>6.1f} {4 * p * p / t_pass / 1e9:>8.2f} "
              f"{1e6 * t_stream:>10.2f} {mb / t_stream / 1e3:>6.1f} | {1e6 * t_sums:>8.2f} {mb_sums / t_sums / 1e3:>6.1f} "
              f"{1e6 * t_srw:>7.2f} | {1e6 * t_fac:>9.2f}")


if __name__ == "__main__":
    main()
