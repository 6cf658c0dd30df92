"""The executors of campaigns and studies: dask.distributed, a LocalCluster of worker
processes (one per core, one thread each) or an existing scheduler; and, for a campaign on
this machine alone, a pool of worker processes forked from this one (``local_pool``: they
start with its imports, where a dask worker spends seconds of CPU on its own)."""
from __future__ import annotations

import concurrent.futures
import contextlib
import heapq
import itertools
import multiprocessing
import os
import sys
import threading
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


class LocalPool:
    """Worker processes as a client of the campaign's kind: ``submit(fn, *args, priority=,
    pure=)`` gives a concurrent.futures Future; of the tasks waiting, the highest priority
    (then the first submitted) starts when a worker is free, as on dask. Forked on Linux, so
    a worker has this process's imports from the start; spawned elsewhere. ``initializer``
    runs first in each worker: what a forked one inherited and must not use (this process's
    FMU instances) is dropped there."""

    def __init__(self, workers: int, initializer=None):
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        self._pool = concurrent.futures.ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context(method), initializer=initializer)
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
                proxy.set_exception(e)
                with self._lock:
                    self._slots += 1
                continue
            inner.add_done_callback(lambda f, proxy=proxy: self._finished(f, proxy))

    def _finished(self, inner, proxy):
        with self._lock:
            self._slots += 1
        if inner.exception() is not None:
            proxy.set_exception(inner.exception())
        else:
            proxy.set_result(inner.result())
        self._start_waiting()

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def local_pool(workers: Optional[int] = None, initializer=None) -> Iterator[LocalPool]:
    """A LocalPool of ``workers`` processes (default: the cores), shut down afterwards."""
    pool = LocalPool(workers or os.cpu_count() or 1, initializer)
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
