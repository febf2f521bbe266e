"""`one_blas_thread`: numpy's and scipy's BLAS limited to one thread for the rest of the
process (threadpoolctl), for every thread that does numeric work: the density thread, the
learner, `learn`, the benchmarks.

Why (measured for issue 26 on the 2-core machine, benchmarks/bench_density_heatmap.py): the
learner's and the grid's matrix products are small, yet OpenBLAS splits them over its own
threads, which then spin waiting for more work. With 2 BLAS threads the full 256 × 256 grid
took 11× the wall time and 12× the CPU of one thread, and the window's thread waited for a
CPU half the time.

Set once, never restored: changing OpenBLAS's thread count while another thread is inside a
BLAS call can deadlock the library, so a library is only ever lowered from above one, and the
first call should come before the numeric threads start (the app calls it at start-up).
"""

from __future__ import annotations

import logging
import threading

log = logging.getLogger(__name__)

_lock = threading.Lock()


def blas_thread_counts() -> list[int]:
    """Threads of each BLAS library loaded in this process (empty if none is, or without
    threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return []
    return [int(info["num_threads"]) for info in threadpool_info() if info["user_api"] == "blas"]


def one_blas_thread() -> bool:
    """Limit every BLAS library of numpy and scipy to one thread; True if all are at one.

    Idempotent and cheap once done. scipy's own OpenBLAS is loaded first (by importing
    scipy.linalg), so a library loaded later by the learner is not left at its default.
    """
    with _lock:
        try:
            import numpy  # noqa: F401  (loads numpy's BLAS)
            import scipy.linalg  # noqa: F401  (and scipy's)
            from threadpoolctl import ThreadpoolController
        except ImportError as exc:
            log.info("BLAS keeps its own thread count (%s)", exc)
            return False
        libraries = ThreadpoolController().select(user_api="blas").lib_controllers
        for lib in libraries:
            if lib.num_threads > 1:
                lib.set_num_threads(1)
                log.debug("%s (%s) limited to one thread", lib.prefix, lib.filepath)
        return all(lib.num_threads == 1 for lib in libraries)
