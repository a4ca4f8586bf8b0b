"""The Dask client every parallel study runs on: a LocalCluster of single-threaded worker processes on this machine, or
an existing cluster's scheduler (a `dask scheduler` with workers, a dask-jobqueue cluster). Workers import the package
and rebuild their models from plain values; no pydrake object crosses a process."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager

from tsdtm_drake.errors import InputError


@contextmanager
def dask_client(workers: int, scheduler: str | None = None, processes: bool = True, param: str = "scheduler") -> Iterator[object]:
    """A connected dask.distributed Client, closed (with its LocalCluster) on exit: `scheduler`'s cluster if given, else
    a LocalCluster of `workers` single-threaded workers (processes, or threads with processes False). An unreachable
    scheduler is bad input naming `param`."""
    from dask.distributed import Client, LocalCluster

    local = None
    if scheduler is None:
        # silence_logs: the nannies' shutdown warnings are not a study's output
        local = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes, dashboard_address=":0",
                             silence_logs=logging.ERROR)
        client = Client(local)
    else:
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as e:
            raise InputError(param, f"cannot reach the Dask scheduler at '{scheduler}': {e}") from None
    try:
        yield client
    finally:
        client.close()
        if local is not None:
            local.close()
