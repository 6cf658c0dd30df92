"""The one executor of campaigns and studies: dask.distributed, a LocalCluster of worker
processes by default (one per core, one thread each) or an existing scheduler."""
from __future__ import annotations

import contextlib
import os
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


def completed(futures):
    """(future, result or None, error text or None) as they finish: a task that raised or
    whose worker died is reported, never raised."""
    from dask.distributed import as_completed
    for fut in as_completed(list(futures)):
        try:
            yield fut, fut.result(), None
        except Exception as e:  # KilledWorker, or the task broke
            yield fut, None, f"{type(e).__name__}: {e}"
