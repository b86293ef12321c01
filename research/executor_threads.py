"""How many BLAS threads a worker of the executor should run, and what the executor costs.

    python research/executor_threads.py [--items 4] [--steps 1500] [--workers 2] [--repeats 2]

Runs the same rollouts (the stable preset on the numpy backend, analytic plant: the controller's
small matrix products dominate) on ``workers`` worker processes twice, alternating: each worker
with one BLAS thread (what :class:`lhl_mujoco.runs.executor.Executor` sets), and each with as many
as the parent has (``threads=0``, OpenBLAS's default of one per core).  Prints the wall time of
each and their ratio, then the per-item cost of the executor against ``concurrent.futures`` on
trivial items.  Run it from a shell *without* OMP_NUM_THREADS / OPENBLAS_NUM_THREADS set (else
the inherited case is one thread too); give the load average with the numbers.
"""
from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

from lhl_mujoco.runs.executor import Executor
from lhl_mujoco.runs.spec import RunSpec, run_spec


def _noop(x):
    return x


def _blas_threads(_):
    from threadpoolctl import threadpool_info

    return max((i["num_threads"] for i in threadpool_info()), default=0)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=4)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    specs = [RunSpec(label="stable", controller="stable", seed=s, plant="analytic", steps=(args.steps,), backend="numpy")
             for s in range(args.items)]
    walls = {1: [], 0: []}
    seen = {}
    for _ in range(args.repeats):
        for threads in (1, 0):
            with Executor(args.workers, threads=threads) as ex:
                got: list = []
                ex.run(_blas_threads, range(args.workers), on_result=lambda i, v, got=got: got.append(v))
                seen[threads] = max(got)
            t0 = time.perf_counter()
            with Executor(args.workers, threads=threads) as ex:
                ex.run(run_spec, specs)
            walls[threads].append(time.perf_counter() - t0)
    one, inherited = min(walls[1]), min(walls[0])
    n = 200
    t0 = time.perf_counter()
    with Executor(args.workers) as ex:
        ex.run(_noop, range(n))
    ours = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as ex:
        list(ex.map(_noop, range(n)))
    cf = (time.perf_counter() - t0) / n
    out = {"load": os.getloadavg(), "workers": args.workers, "items": args.items, "steps": args.steps,
           "blas_threads": {"executor": seen[1], "inherited": seen[0]}, "wall_s": {"one_thread": walls[1], "inherited": walls[0]},
           "ratio_inherited_over_one": inherited / one, "per_item_ms": {"executor": 1e3 * ours, "concurrent.futures": 1e3 * cf}}
    print(f"load average {out['load'][0]:.1f} {out['load'][1]:.1f} {out['load'][2]:.1f}; {args.workers} workers, {args.items} rollouts "
          f"of {args.steps} steps (stable, numpy backend, analytic plant)")
    print(f"  BLAS threads per worker: {seen[1]} (executor)  vs  {seen[0]} (inherited)")
    print(f"  wall, best of {args.repeats}: {one:.2f} s (one thread)  vs  {inherited:.2f} s (inherited): ratio {inherited / one:.2f}")
    print(f"  per trivial item: executor {1e3 * ours:.2f} ms, concurrent.futures {1e3 * cf:.2f} ms (start and stop included)")
    return out


if __name__ == "__main__":
    main()
