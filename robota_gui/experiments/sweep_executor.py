"""Running a sweep's cells (wear model × learner × seed) through a `concurrent.futures` executor:
here (one worker), local processes (``workers`` > 1), or an existing Dask cluster (``dask`` =
its scheduler address; needs the optional ``dask`` extra). Results come back in cell order, so
every path gives the same results byte for byte.
"""

from __future__ import annotations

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


def map_cells(
    fn: Callable[[T], R],
    cells: Iterable[T],
    *,
    workers: int = 1,
    dask: str | None = None,
) -> Iterator[R]:
    """``fn(cell)`` for every cell, yielded in the cells' order as each becomes available.

    ``fn`` and the cells must be picklable (a module-level function and plain values) for
    processes and Dask. One worker runs here, in this process, with no executor at all.
    """
    items = list(cells)
    if dask is not None:
        client = dask_client(dask)
        try:
            executor: Executor = client.get_executor()
            yield from executor.map(fn, items)
        finally:
            client.close()
        return
    if workers < 1:
        raise ValueError("workers must be at least 1")
    if workers == 1:
        for item in items:
            yield fn(item)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        # Chunks of a few cells: a cell is milliseconds to seconds, pickling is microseconds.
        yield from pool.map(fn, items, chunksize=max(1, len(items) // (8 * workers)))
