"""The executors of campaigns and studies: dask.distributed, a LocalCluster of worker
processes (one per core, one thread each) or an existing scheduler; and, for a campaign on
this machine alone, a pool of worker processes forked from this one (``local_pool``: they
start with its imports, where a dask worker spends seconds of CPU on its own)."""
from __future__ import annotations

import concurrent.futures
import contextlib
import faulthandler
import heapq
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Iterator, Optional


def make_client(scheduler: Optional[str] = None, workers: Optional[int] = None):
    """(client, cluster): to ``scheduler`` if given (cluster None), else a new LocalCluster."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                           processes=True, dashboard_address=":0", silence_logs=40)
    return Client(cluster), cluster


@contextlib.contextmanager
def dask_client(scheduler: Optional[str] = None, workers: Optional[int] = None,
                client=None) -> Iterator[object]:
    """The given client as it is, or one made (and closed afterwards) by make_client."""
    if client is not None:
        yield client
        return
    client, cluster = make_client(scheduler, workers)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class WorkerDied(BrokenProcessPool):
    """A LocalPool's worker ended abruptly: the message says how (its signal or exit code)
    and where its stack is, if it crashed."""


_STACK_FILE = None  # a LocalPool worker's open file for faulthandler (kept open till it ends)


def _start_worker(stacks: Optional[str], initializer):
    """A LocalPool worker's start: a crash (SIGSEGV, SIGABRT, ...) dumps the stack into
    ``stacks``/worker-PID.txt, then the caller's initializer runs; if it raises, its
    traceback goes there too (the executor only logs it, and the worker ends with code 0)."""
    global _STACK_FILE
    if stacks:
        _STACK_FILE = open(Path(stacks) / f"worker-{os.getpid()}.txt", "w")
        faulthandler.enable(_STACK_FILE)
    if initializer is not None:
        try:
            initializer()
        except BaseException:
            if _STACK_FILE is not None:
                traceback.print_exc(file=_STACK_FILE)
                _STACK_FILE.flush()
            raise


class LocalPool:
    """Worker processes as a client of the campaign's kind: ``submit(fn, *args, priority=,
    pure=)`` gives a concurrent.futures Future; of the tasks waiting, the highest priority
    (then the first submitted) starts when a worker is free, as on dask. Forked on Linux, so
    a worker has this process's imports from the start; spawned elsewhere. ``initializer``
    runs first in each worker: what a forked one inherited and must not use (this process's
    FMU instances) is dropped there. A worker that dies fails its tasks with WorkerDied,
    naming its signal or exit code and the file in ``stacks`` (a folder) with its stack."""

    def __init__(self, workers: int, initializer=None, stacks: Optional[Path] = None):
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        self._stacks = Path(stacks) if stacks else None
        if self._stacks:
            self._stacks.mkdir(parents=True, exist_ok=True)
        self._pool = concurrent.futures.ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context(method), initializer=_start_worker,
            initargs=(str(self._stacks) if self._stacks else None, initializer))
        # the executor's worker processes by pid (not public; its one place in CPython 3.8+):
        # a dead one's exit code says how it ended
        self._workers = getattr(self._pool, "_processes", {})
        self._death: Optional[str] = None
        self._slots = workers
        self._waiting: list = []  # (-priority, order, proxy future, fn, args)
        self._order = itertools.count()
        self._lock = threading.Lock()

    def submit(self, fn, *args, priority: int = 0, pure: bool = False):
        del pure  # every task here runs once: there is no result cache to bypass
        proxy: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            heapq.heappush(self._waiting, (-priority, next(self._order), proxy, fn, args))
        self._start_waiting()
        return proxy

    def _start_waiting(self):
        while True:
            with self._lock:
                if not self._slots or not self._waiting:
                    return
                self._slots -= 1
                _, _, proxy, fn, args = heapq.heappop(self._waiting)
            try:
                inner = self._pool.submit(fn, *args)
            except Exception as e:  # the pool is broken (a worker died)
                proxy.set_exception(self._why(e))
                with self._lock:
                    self._slots += 1
                continue
            inner.add_done_callback(lambda f, proxy=proxy: self._finished(f, proxy))

    def _finished(self, inner, proxy):
        with self._lock:
            self._slots += 1
        if inner.exception() is not None:
            proxy.set_exception(self._why(inner.exception()))
        else:
            proxy.set_result(inner.result())
        self._start_waiting()

    def _why(self, error: BaseException) -> BaseException:
        """A broken pool's error as WorkerDied, saying which worker ended how; else as is."""
        if not isinstance(error, BrokenProcessPool):
            return error
        with self._lock:
            if self._death is None:
                self._death = self._dead_workers()
        return WorkerDied(f"{self._death} ({error})")

    def _dead_workers(self) -> str:
        """How the dead workers ended, read when the pool finds one dead: before it stops the
        others (SIGTERM). Its exit may take a moment to be seen after its pipe closed."""
        deadline = time.monotonic() + 2.0
        while True:
            ended = {pid: p.exitcode for pid, p in list(self._workers.items())
                     if p.exitcode is not None}
            if ended or time.monotonic() > deadline:
                break
            time.sleep(0.01)
        if not ended:
            return "a worker process ended (how is unknown)"
        return "; ".join(self._describe(pid, code) for pid, code in sorted(ended.items()))

    def _describe(self, pid: int, code: int) -> str:
        if code < 0:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
        else:
            how = f"exited with code {code}"
        stack = self._stacks / f"worker-{pid}.txt" if self._stacks else None
        if stack and stack.exists() and stack.stat().st_size:
            how += f", its stack in {stack}"
        return f"worker process {pid} {how}"

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)
        if self._stacks:  # the stacks of workers that did not crash: empty files
            for f in self._stacks.glob("worker-*.txt"):
                if not f.stat().st_size:
                    f.unlink()
            with contextlib.suppress(OSError):
                self._stacks.rmdir()  # if empty


@contextlib.contextmanager
def local_pool(workers: Optional[int] = None, initializer=None,
               stacks: Optional[Path] = None) -> Iterator[LocalPool]:
    """A LocalPool of ``workers`` processes (default: the cores), shut down afterwards."""
    pool = LocalPool(workers or os.cpu_count() or 1, initializer, stacks)
    try:
        yield pool
    finally:
        pool.close()


def completed(futures):
    """(future, result or None, error text or None) as they finish: a task that raised or
    whose worker died is reported, never raised. dask's futures or a LocalPool's."""
    futures = list(futures)
    if futures and isinstance(futures[0], concurrent.futures.Future):
        as_completed = concurrent.futures.as_completed
    else:
        from dask.distributed import as_completed
    for fut in as_completed(futures):
        try:
            yield fut, fut.result(), None
        except Exception as e:  # KilledWorker, or the task broke
            yield fut, None, f"{type(e).__name__}: {e}"
