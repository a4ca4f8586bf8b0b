"""Evaluations of the structural model at many input vectors: in this process, or on Dask workers (the design surrogate's
setup: a LocalCluster of single-threaded worker processes, or an existing scheduler), each worker building its model once
from the recipe. Every sample's result depends on its input vector only, so the same samples give the same numbers
serially or in parallel, in any chunking."""

from __future__ import annotations

import hashlib
import pickle
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from tsdtm_drake import progress
from tsdtm_drake.distributed import dask_client
from tsdtm_drake.errors import InputError
from tsdtm_drake.uncertainty.structural import ModelRecipe, UncertainStructure

_MODELS: dict[bytes, UncertainStructure] = {}  # per process: the model of the last recipe seen (a worker's cache)


def model_of(recipe: ModelRecipe) -> UncertainStructure:
    """The model of `recipe`, built once per process (keyed by the recipe's pickled bytes: a worker gets a new copy per task)."""
    key = hashlib.sha256(pickle.dumps(recipe)).digest()
    if key not in _MODELS:
        _MODELS.clear()
        _MODELS[key] = recipe.build()
    return _MODELS[key]


@dataclass
class Evaluations:
    """Per sample: the lowest frequencies ascending (f[:, 0] = f1) and the reference modes' frequencies (tracked, `sample`)."""

    f_hz: np.ndarray  # samples x modes
    tracked_hz: np.ndarray  # samples x modes, reference order
    worker_cpu_s: float  # CPU time in the Dask workers: evaluations and each worker's one model build (0 in this process)
    wall_s: float
    workers: int
    scheduler: str

    @property
    def f1_hz(self) -> np.ndarray:
        return self.f_hz[:, 0]


def _chunk(recipe: ModelRecipe, p: np.ndarray, model: UncertainStructure | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    t0 = time.process_time()
    us = model_of(recipe) if model is None else model
    f, tr = np.zeros((len(p), us.n_modes)), np.full((len(p), us.n_modes), np.nan)
    for i, row in enumerate(p):
        s = us.sample(row)
        f[i, :len(s.lam)] = s.f_hz
        if s.branch is not None:
            tr[i, s.branch] = s.f_hz
    return f, tr, time.process_time() - t0


@contextmanager
def cluster(workers: int | None = None, scheduler: str | None = None) -> Iterator[object | None]:
    """A Dask client for `evaluate` (a LocalCluster of `workers` single-threaded processes, or `scheduler`'s), closed on
    exit; None (evaluate in this process) when neither is given."""
    if not workers and scheduler is None:
        yield None
        return
    with dask_client(workers, scheduler) as client:
        yield client


def evaluate(model: UncertainStructure, p: np.ndarray, workers: int | None = None, scheduler: str | None = None, chunk: int = 4,
             label: str = "structural samples", client=None) -> Evaluations:
    """f of every row of p: serially in this process (no client, workers None or 0, no scheduler), else on Dask (`client`, or
    a cluster opened for this call); a progress stage."""
    if client is None and (workers or scheduler is not None):
        with cluster(workers, scheduler) as c:
            return evaluate(model, p, chunk=chunk, label=label, client=c)
    p = np.atleast_2d(np.asarray(p, float))
    n = len(p)
    t0 = time.perf_counter()
    f, tr = np.zeros((n, model.n_modes)), np.full((n, model.n_modes), np.nan)
    if client is None:
        from threadpoolctl import threadpool_limits

        # one BLAS thread, as a Dask worker has: the small dense steps of ARPACK only contend on shared cores (4x slower here)
        with threadpool_limits(1), progress.current().stage(label, total=n, unit="samples") as st:
            for i0 in range(0, n, chunk):
                a, b, _ = _chunk(None, p[i0:i0 + chunk], model)
                f[i0:i0 + chunk], tr[i0:i0 + chunk] = a, b
                st.advance(len(a))
        return Evaluations(f, tr, 0.0, time.perf_counter() - t0, 1, "serial")
    recipe = getattr(model, "recipe", None)
    if recipe is None:
        raise InputError("workers", "this model has no recipe a worker can rebuild it from (build it with ModelRecipe.build)")
    from dask.distributed import as_completed

    cpu = 0.0  # the workers'
    starts = list(range(0, n, chunk))
    futures = [client.submit(_chunk, recipe, p[i0:i0 + chunk], pure=False) for i0 in starts]
    index = {fut.key: i0 for fut, i0 in zip(futures, starts, strict=True)}
    with progress.current().stage(label, total=n, unit="samples") as st:
        for fut in as_completed(futures):
            a, b, c = fut.result()
            i0 = index[fut.key]
            f[i0:i0 + len(a)], tr[i0:i0 + len(a)] = a, b
            cpu += c
            st.advance(len(a))
    n_workers = len(client.scheduler_info().get("workers", {}))
    # the workers' CPU covers their evaluations and each worker's one model build (in its first chunk)
    return Evaluations(f, tr, cpu, time.perf_counter() - t0, n_workers, str(client.scheduler.address))
