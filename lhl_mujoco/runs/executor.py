"""One executor for every process pool of the package: a study's rollouts, a sweep's units and a
run's figures.

:class:`Executor` runs ``fn(item)`` for each item in worker processes and owns what a pool must
get right on a shared machine and under a user's Ctrl-C:

* **start**: ``workers`` processes (never more than there are items), each with one BLAS /
  OpenMP thread (``threadpoolctl``, and the thread variables for libraries loaded later), so two
  workers on two cores do not run four BLAS threads; SIGINT ignored in the workers (the parent
  stops them itself);
* **progress**: a tqdm bar in the parent, one tick per finished item;
* **SIGINT**: Ctrl-C in the parent terminates every worker at once (SIGTERM, then SIGKILL after
  ``grace_s``) and raises ``KeyboardInterrupt``; what finished was already handed to ``on_result``;
* **parent death**: on Linux each worker asks the kernel for SIGTERM when its parent dies
  (``PR_SET_PDEATHSIG``), so a parent killed with SIGKILL leaves no worker running;
* **a dead worker loses only its own item**: each worker runs one item at a time, so when one
  dies (killed, out of memory, a segfault) the executor knows which item it held, reports it as
  lost (:class:`Lost`, with the signal), starts a fresh worker and goes on with the rest.
  ``concurrent.futures`` and loky cannot do this: a dead worker breaks their whole pool and every
  pending future fails with it;
* **a MuJoCo fatal error in compiled code**: it cannot be caught there and ends the worker
  (:func:`lhl_mujoco.plants.mjlog.fatal_errors`), which first sends the message to the parent;
  the parent then runs that item itself on the Python route
  (:func:`lhl_mujoco.plants.native.python_route`), where the bindings raise ``mujoco.FatalError``
  and the rollout ends as diverged with MuJoCo's message, so the run completes;
* **terminate**: :meth:`Executor.close` (or leaving the ``with`` block) ends every worker.

An exception raised by ``fn`` is a bug or bad input, not a lost worker: the rest is stopped and
the exception is raised in the parent (after ``on_result`` has seen every finished item).
With ``workers=1`` (or one item) everything runs in this process, in order (and a MuJoCo fatal
error in compiled code ends this process, with one line naming it).
"""
from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from multiprocessing.connection import wait

from tqdm import tqdm

from lhl_mujoco.errors import ConfigError
from lhl_mujoco.plants.mjlog import last_words
from lhl_mujoco.plants.native import python_route

__all__ = ["Executor", "Lost", "run_all", "die_with_parent", "limit_threads", "THREAD_VARIABLES"]

#: The variables that size the thread pools of OpenBLAS, MKL, OpenMP and numba.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


@dataclass(frozen=True)
class Lost:
    """An item whose worker died before it returned: ``index`` into the items and ``why``.

    Parameters
    ----------
    index : int
        The item's index in the list given to :meth:`Executor.run`.
    why : str
        The worker's fate (its exit code or signal).
    """

    index: int
    why: str


def die_with_parent() -> None:
    """On Linux, ask the kernel for SIGTERM when the parent process dies (elsewhere: nothing),
    and exit at once if it already has."""
    if sys.platform.startswith("linux"):
        parent = os.getppid()
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            return
        if os.getppid() != parent:  # the parent died before the request: nobody would send it
            os._exit(1)


def limit_threads(n: int = 1) -> None:
    """Give this process ``n`` BLAS / OpenMP threads: the pools already loaded (threadpoolctl)
    and those loaded later (the environment variables).

    Parameters
    ----------
    n : int
        Threads per pool (default 1).
    """
    for var in THREAD_VARIABLES:
        os.environ[var] = str(n)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a dependency; without it only later loads obey
        return
    threadpool_limits(n)


def _worker(conn, initializer, initargs, threads) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    if threads:
        limit_threads(threads)
    if initializer is not None:
        initializer(*initargs)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        index, fn, item = job

        def tell_parent(msg, index=index):
            conn.send(("fatal", index, msg))

        try:
            with last_words(tell_parent):
                out = ("ok", index, fn(item))
        except BaseException as exc:  # noqa: BLE001 - the parent decides; the worker must not die of it
            out = ("error", index, exc, traceback.format_exc())
        try:
            conn.send(out)
        except Exception as exc:  # noqa: BLE001 - an unpicklable result or exception
            conn.send(("error", index, RuntimeError(f"the result of item {index} cannot be sent back: {exc!r}"), ""))


def _python_route(fn, item):
    """``fn(item)`` here, with every rollout on the Python route: the rerun of an item whose worker
    a MuJoCo fatal error in compiled code ended (the bindings raise it as ``mujoco.FatalError``)."""
    with python_route():
        return fn(item)


def _signal_name(code) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with status {code}"


class Executor:
    """A pool of worker processes, one item at a time per worker (see the module docstring).

    Parameters
    ----------
    workers : int
        Worker processes (at most one per item); 1 runs in this process.
    initializer : callable, optional
        Called in each worker (after the thread limit) with ``initargs``.
    initargs : tuple
        The initializer's arguments (default none).
    threads : int
        BLAS / OpenMP threads per worker (0 leaves them as inherited).
    start_method : str, optional
        ``multiprocessing`` start method; default ``fork`` where there is one (compiled numba
        kernels and imported modules come along for free), else ``spawn``.
    grace_s : float
        Seconds a terminated worker gets before SIGKILL.

    Examples
    --------
    >>> with Executor(2) as ex:   # doctest: +SKIP
    ...     lost = ex.run(abs, [-1, -2, -3], on_result=print)
    """

    def __init__(self, workers: int = 1, *, initializer=None, initargs=(), threads: int = 1, start_method: str | None = None,
                 grace_s: float = 2.0):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"workers must be a positive integer, got {workers!r}")
        self.workers = workers
        self.initializer, self.initargs = initializer, tuple(initargs)
        self.threads = int(threads)
        if start_method is None:
            start_method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        self._ctx = mp.get_context(start_method)
        self.grace_s = float(grace_s)
        self._procs: dict = {}  # conn -> [process, index of the item it runs, or None]

    # ----------------------------------------------------------------------------- the pool
    def _start_worker(self):
        parent, child = self._ctx.Pipe(duplex=True)
        p = self._ctx.Process(target=_worker, args=(child, self.initializer, self.initargs, self.threads), daemon=True)
        p.start()
        child.close()
        self._procs[parent] = [p, None]
        return parent

    def close(self, kill: bool = True) -> None:
        """End every worker: a polite stop when idle, else SIGTERM, then SIGKILL after ``grace_s``.

        Parameters
        ----------
        kill : bool
            Terminate busy and idle workers alike (default True); False asks the idle ones to stop.
        """
        procs = list(self._procs.items())
        self._procs.clear()
        for conn, (p, busy) in procs:
            if busy is None and not kill:
                with contextlib.suppress(OSError, ValueError):
                    conn.send(None)
            else:
                with contextlib.suppress(OSError, ValueError, AttributeError):
                    p.terminate()
        deadline = time.monotonic() + self.grace_s
        for conn, (p, _) in procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                with contextlib.suppress(OSError, ValueError, AttributeError):
                    p.kill()
                p.join(1.0)
            with contextlib.suppress(OSError):
                conn.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(kill=exc_type is not None)
        return False

    # ----------------------------------------------------------------------------- running
    def run(self, fn, items, *, on_result=None, on_lost=None, progress: str | None = None) -> list[Lost]:
        """Run ``fn(item)`` for every item; return the items lost with their worker.

        Parameters
        ----------
        fn : callable
            A picklable (top-level) function of one argument.
        items : sequence
            Its arguments.
        on_result : callable, optional
            ``on_result(index, value)``, called in this process as each item finishes (in
            completion order): write it down there, and nothing finished is lost.
        on_lost : callable, optional
            ``on_lost(Lost)``, called as a worker is found dead.
        progress : str, optional
            Show a tqdm bar with this description.

        Returns
        -------
        list of Lost
            The items whose worker died (empty when every item finished).

        Raises
        ------
        KeyboardInterrupt
            Ctrl-C: the workers are terminated first.
        BaseException
            The first exception ``fn`` raised, after the other workers were terminated.
        """
        items = list(items)
        bar = None
        if progress:
            bar = tqdm(total=len(items), desc=progress, unit="run", dynamic_ncols=True)
        lost: list[Lost] = []

        def done(i, value):
            if on_result is not None:
                on_result(i, value)
            if bar is not None:
                bar.update(1)

        try:
            if self.workers <= 1 or len(items) <= 1:
                for i, item in enumerate(items):
                    done(i, fn(item))
            else:
                self._run_pool(fn, items, done, lost, on_lost)
        finally:
            if bar is not None:
                bar.close()
        return lost

    def _run_pool(self, fn, items, done, lost, on_lost) -> None:
        todo = list(range(len(items)))[::-1]  # pop() from the end: the items start in order
        n = min(self.workers, len(items))
        fatal: dict = {}  # item -> the MuJoCo fatal error its worker reported before it ended
        try:
            while len(self._procs) < n:
                self._start_worker()
            idle = list(self._procs)
            running = 0
            while todo or running:
                while idle and todo:
                    conn = idle.pop()
                    i = todo.pop()
                    self._procs[conn][1] = i
                    try:
                        conn.send((i, fn, items[i]))
                    except (OSError, ValueError):  # died while idle: the item goes back, the worker is replaced below
                        self._procs[conn][1] = None
                        todo.append(i)
                        continue
                    running += 1
                sentinels = {p.sentinel: conn for conn, (p, _) in self._procs.items()}
                ready = wait(list(self._procs) + list(sentinels))
                for r in ready:
                    conn = sentinels.get(r, r)
                    if conn not in self._procs:
                        continue
                    p, busy = self._procs[conn]
                    msg = None
                    if r is conn or conn.poll():
                        try:
                            msg = conn.recv()
                        except (EOFError, OSError):
                            msg = None
                    if msg is not None and msg[0] == "fatal":
                        fatal[msg[1]] = msg[2]  # the worker ends itself next; its death is handled below
                        continue
                    if msg is not None:
                        self._procs[conn][1] = None
                        running -= 1
                        idle.append(conn)
                        if msg[0] == "error":
                            exc, tb = msg[2], msg[3]
                            if tb and not getattr(exc, "__notes__", None):
                                with contextlib.suppress(AttributeError):
                                    exc.add_note(f"in a worker process:\n{tb}")
                            raise exc
                        done(msg[1], msg[2])
                        continue
                    if p.is_alive() and r is conn:
                        continue  # a spurious wake-up
                    p.join(1.0)
                    del self._procs[conn]
                    with contextlib.suppress(OSError):
                        conn.close()
                    if conn in idle:
                        idle.remove(conn)
                    if busy is not None and busy in fatal:
                        running -= 1
                        done(busy, _python_route(fn, items[busy]))
                    elif busy is not None:
                        running -= 1
                        item = Lost(busy, f"its worker (pid {p.pid}) {_signal_name(p.exitcode)}")
                        lost.append(item)
                        if on_lost is not None:
                            on_lost(item)
                    if todo and len(self._procs) < n:
                        idle.append(self._start_worker())
        except BaseException:
            self.close(kill=True)
            raise
        self.close(kill=False)


def run_all(fn, items, workers: int = 1, *, on_result=None, on_lost=None, progress: str | None = None, **kw) -> tuple[list, list[Lost]]:
    """Run ``fn`` over ``items`` on an :class:`Executor` and collect the results.

    Parameters
    ----------
    fn : callable
        A picklable (top-level) function of one argument.
    items : iterable
        Its arguments.
    workers : int
        Worker processes (1: in this process).
    on_result, on_lost, progress
        As in :meth:`Executor.run`.
    **kw
        :class:`Executor`'s options (``threads``, ``start_method``, ...).

    Returns
    -------
    (list, list of Lost)
        The results in the order of ``items`` (None where an item was lost), and the lost items.
    """
    items = list(items)
    out: list = [None] * len(items)

    def keep(i, value):
        out[i] = value
        if on_result is not None:
            on_result(i, value)

    with Executor(workers, **kw) as ex:
        lost = ex.run(fn, items, on_result=keep, on_lost=on_lost, progress=progress)
    return out, lost
