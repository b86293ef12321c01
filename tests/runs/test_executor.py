"""The one executor: results in order, a dead worker loses only its item, errors and threads."""
from __future__ import annotations

import os
import signal
import sys

import pytest

from lhl_mujoco.runs.executor import Executor, Lost, run_all


def _square(x):
    return x * x


def _dies_on_3(x):
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def _fails_on_2(x):
    if x == 2:
        raise ValueError(f"bad item {x}")
    return x


def _blas_threads(_):
    from threadpoolctl import threadpool_info

    return sorted({i["num_threads"] for i in threadpool_info()}), os.environ.get("OMP_NUM_THREADS")


@pytest.mark.parametrize("workers", [1, 3])
def test_results_come_back_in_order(workers):
    seen = []
    out, lost = run_all(_square, range(7), workers, on_result=lambda i, v: seen.append(i))
    assert out == [i * i for i in range(7)] and lost == [] and sorted(seen) == list(range(7))


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_a_killed_worker_loses_only_its_item():
    lost_seen = []
    out, lost = run_all(_dies_on_3, range(8), 2, on_lost=lost_seen.append)
    assert out == [0, 1, 2, None, 4, 5, 6, 7]
    assert lost == lost_seen and len(lost) == 1 and isinstance(lost[0], Lost) and lost[0].index == 3
    assert "killed by SIGKILL" in lost[0].why


def test_an_exception_stops_the_rest_and_is_raised_with_the_worker_traceback():
    done = []
    with pytest.raises(ValueError, match="bad item 2") as e:
        run_all(_fails_on_2, range(6), 2, on_result=lambda i, v: done.append(i))
    assert any("in a worker process" in n for n in getattr(e.value, "__notes__", []))
    assert 2 not in done


def test_workers_run_one_blas_thread(monkeypatch):
    """Two BLAS threads per worker on two shared cores slow numpy by up to 10x: whatever the
    parent runs with, each worker gets one."""
    from threadpoolctl import threadpool_limits

    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    with threadpool_limits(2):
        assert _blas_threads(0) == ([2], "2")
        (threads, omp), = {tuple(map(str, r)) for r in run_all(_blas_threads, range(2), 2)[0]}
    assert threads == "[1]" and omp == "1"


def test_close_ends_every_worker():
    ex = Executor(2)
    ex.run(_square, range(4))
    assert ex._procs == {}  # a finished run stops its workers
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        Executor(0)


@pytest.mark.slow
def test_the_thread_study_runs():
    """research/executor_threads.py (the one-thread-per-worker measurement) runs on today's code."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "research" / "executor_threads.py"
    spec = importlib.util.spec_from_file_location("executor_threads", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["executor_threads"] = mod  # its functions are pickled by reference to the (forked) workers
    spec.loader.exec_module(mod)
    out = mod.main(["--items", "2", "--steps", "20", "--repeats", "1"])
    assert out["blas_threads"]["executor"] == 1 and out["ratio_inherited_over_one"] > 0
