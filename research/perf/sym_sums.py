"""S_phiphi's rank-one update on its upper triangle alone (linalg.rank1_sym) against the full update (linalg.rank1), compiled,
in one process.

    python research/perf/sym_sums.py [--repeats 9] [--samples 200]

Per p of the bench's arms (45, 91, 325, 435): ``--samples`` updates of a p x p matrix by rho = 0.98 and a fresh phi each
(the sample's S_phiphi update as replay.sums_add makes it), timed as one compiled loop, median of ``--repeats`` interleaved
runs; and whether the two leave the same upper triangle, to the bit.  Quote the load average printed with it.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import njit

from lhl_mujoco.backends import numba_step  # noqa: F401 - the compiled forms of the primitives
from lhl_mujoco.core import linalg


@njit(cache=False)
def full(S, rho, Phi):
    for k in range(Phi.shape[0]):
        linalg.rank1(S, rho, Phi[k], Phi[k])
    return S


@njit(cache=False)
def upper(S, rho, Phi):
    for k in range(Phi.shape[0]):
        linalg.rank1_sym(S, rho, Phi[k])
    return S


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--samples", type=int, default=200)
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} / {os.getloadavg()[1]:.2f} / {os.getloadavg()[2]:.2f} (1 / 5 / 15 min)")
    print(f"  {'p':>4} {'full us':>9} {'upper us':>9} {'ratio':>6}  upper triangles equal to the bit")
    for p in (45, 91, 325, 435):
        rng = np.random.default_rng(p)
        Phi = rng.standard_normal((a.samples, p))
        S0 = rng.standard_normal((p, p))
        S0 = S0 @ S0.T
        full(S0.copy(), 0.98, Phi[:2])
        upper(S0.copy(), 0.98, Phi[:2])
        tf, tu = [], []
        for _ in range(a.repeats):
            for f, t in ((full, tf), (upper, tu)):
                S = S0.copy()
                t0 = time.perf_counter()
                f(S, 0.98, Phi)
                t.append(1e6 * (time.perf_counter() - t0) / a.samples)
        same = np.array_equal(np.triu(full(S0.copy(), 0.98, Phi)), np.triu(upper(S0.copy(), 0.98, Phi)))
        mf, mu = float(np.median(tf)), float(np.median(tu))
        print(f"  {p:4d} {mf:9.2f} {mu:9.2f} {mu / mf:6.2f}  {same}")


if __name__ == "__main__":
    main()
