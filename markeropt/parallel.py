"""Running independent pieces of work on an executor: the one place that knows about them.

Every function that splits cleanly — the visibility kernel over pose chunks, the M sweep of a
coverage curve, the restarts of simulated annealing, the flights of a Monte-Carlo study — takes an
``executor=`` argument: ``None`` (run here, in order) or any :class:`concurrent.futures.Executor`,
including Dask's ``distributed.Client(...).get_executor()``. Tasks are pure functions of what they
are sent, and results are collected in submission order, so a run on an executor returns exactly
what the serial run returns.

What is sent must pickle cheaply: a :class:`~markeropt.model.scenario.Scenario` is the file's content
only (its derived arrays belong to its :class:`~markeropt.site.Site`, which stays here), so tasks are
sent scenarios or plain arrays; a worker maps equal copies to one (:func:`markeropt.site.resident`).
"""
from __future__ import annotations

import contextlib
import multiprocessing
import signal
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Callable, Iterable, Iterator, Sequence

from markeropt.errors import MarkeroptError

__all__ = ["map_ordered", "imap_ordered", "check_executor", "executor_workers", "dask_executor", "process_executor"]


def check_executor(executor) -> Executor | None:
    """``executor`` itself when it is None or a :class:`concurrent.futures.Executor`; else a clear error."""
    if executor is not None and not isinstance(executor, Executor):
        raise MarkeroptError(
            f"`executor` must be a concurrent.futures.Executor (e.g. distributed.Client(...).get_executor()), "
            f"not {type(executor).__name__}",
            key="executor",
        )
    return executor


def imap_ordered(fn: Callable, tasks: Iterable[Sequence], executor: Executor | None = None) -> Iterator:
    """``fn(*t)`` for each task, yielded in task order, on ``executor`` when given.

    All tasks are submitted before the first result is awaited, so workers stay busy; an exception in
    a task is raised here, as in the serial run, and the tasks not yet started are cancelled.
    """
    tasks = list(tasks)
    if check_executor(executor) is None or len(tasks) <= 1:
        for t in tasks:
            yield fn(*t)
        return
    futures = [executor.submit(fn, *t) for t in tasks]
    try:
        for f in futures:
            yield f.result()
    finally:
        for f in futures:
            f.cancel()


def map_ordered(fn: Callable, tasks: Iterable[Sequence], executor: Executor | None = None) -> list:
    """``[fn(*t) for t in tasks]``, on ``executor`` when given (see :func:`imap_ordered`)."""
    return list(imap_ordered(fn, tasks, executor))


def executor_workers(executor: Executor | None) -> int:
    """How many tasks ``executor`` runs at once (1 for None); used to size chunks, never results."""
    if executor is None:
        return 1
    client = getattr(executor, "_client", None)  # distributed's ClientExecutor
    if client is not None:
        try:
            return max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
        except Exception:  # noqa: BLE001 - a scheduler that cannot say: assume one
            return 1
    return max(1, int(getattr(executor, "_max_workers", 1) or 1))


@contextlib.contextmanager
def dask_executor(address: str | None) -> Iterator[Executor | None]:
    """Connect to the Dask scheduler at ``address`` and yield its executor (None when no address).

    The client is closed on exit. A missing ``distributed`` package or an unreachable scheduler is one
    clear :class:`~markeropt.errors.MarkeroptError` naming ``--dask``.
    """
    if not address:
        yield None
        return
    try:
        from distributed import Client
    except ImportError:
        raise MarkeroptError("needs the `distributed` package (pip install 'dask[distributed]')", key="--dask") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise MarkeroptError(f"cannot connect to the Dask scheduler at {address!r} ({exc})", key="--dask") from None
    try:
        yield client.get_executor()
    finally:
        client.close()


def _ignore_sigint() -> None:
    # a terminal's Ctrl-C reaches the whole process group: only the caller decides what stops
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def process_executor(workers: int | None) -> Iterator[Executor | None]:
    """A pool of ``workers`` local processes (None for ``workers`` None or 1): the cores a sweep is given.

    Workers are started fresh (``spawn``: no copy of a parent's solver threads) and ignore SIGINT.
    On a normal exit the pool is waited for; when the block raises (Ctrl-C or SIGTERM in the caller,
    an error) the workers are terminated at once — the tasks in flight are dropped, not waited for.
    """
    if workers is None or workers <= 1:
        yield None
        return
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint)
    try:
        yield pool
    except BaseException:
        # the pool offers no public way to stop tasks already running: its worker processes are stopped
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(timeout=10)
        raise
    pool.shutdown(wait=True)
