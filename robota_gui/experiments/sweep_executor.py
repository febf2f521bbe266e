"""Running a sweep's cells (wear model × learner × seed) through a `concurrent.futures` executor:
here (one worker), local processes (``workers`` > 1), or an existing Dask cluster (``dask`` =
its scheduler address; needs the optional ``dask`` extra). Results come back in cell order, so
every path gives the same results byte for byte.

Local cells run with BLAS on one thread: a cell's matrices are small (a few hundred rows), and
on a shared 2-core machine OpenBLAS's threads cost more in hand-offs than they give, more so
with one process per core (docs/experiments.md, "Sweep speed"). The results do not change.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any, TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")


class DaskUnavailable(RuntimeError):
    """``dask.distributed`` is not installed (pip install 'robota-gui[dask]')."""


def dask_client(address: str) -> Any:
    """A `dask.distributed.Client` on the cluster at ``address`` (DaskUnavailable if the
    optional extra is missing)."""
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise DaskUnavailable(
            f"--dask needs dask.distributed ({exc}); install it with pip install 'robota-gui[dask]'"
        ) from None
    return Client(address)


def single_thread_blas() -> contextlib.AbstractContextManager[Any]:
    """A context in which numpy's and scipy's BLAS/LAPACK run on one thread (threadpoolctl);
    without threadpoolctl, a context that changes nothing (and says so in the log)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        log.info("threadpoolctl is not installed: sweep cells keep BLAS's own thread count")
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _init_worker() -> None:
    # The limit lasts for the worker's life: the context is entered and never left.
    single_thread_blas().__enter__()


def map_cells(
    fn: Callable[[T], R],
    cells: Iterable[T],
    *,
    workers: int = 1,
    dask: str | None = None,
    stop: Callable[[], bool] | None = None,
) -> Iterator[R]:
    """``fn(cell)`` for every cell, yielded in the cells' order as each becomes available.

    ``fn`` and the cells must be picklable (a module-level function and plain values) for
    processes and Dask. One worker runs here, in this process, with no executor at all.
    ``stop()`` True ends the map after the cell in hand; cells not yet started are cancelled
    (closing the generator early does the same).
    """
    items = list(cells)
    if dask is not None:
        client = dask_client(dask)
        try:
            executor: Executor = client.get_executor()
            for result in executor.map(fn, items):
                yield result
                if stop is not None and stop():
                    return
        finally:
            client.close()
        return
    if workers < 1:
        raise ValueError("workers must be at least 1")
    if workers == 1:
        for item in items:
            if stop is not None and stop():
                return
            with single_thread_blas():
                result = fn(item)
            yield result
        return
    n = min(workers, max(len(items), 1))
    pool = ProcessPoolExecutor(max_workers=n, initializer=_init_worker)
    try:
        # Chunks of a few cells: a cell is milliseconds to seconds, pickling is microseconds.
        for result in pool.map(fn, items, chunksize=max(1, len(items) // (8 * workers))):
            yield result
            if stop is not None and stop():
                return
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
