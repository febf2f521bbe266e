"""`DensityWorker` runs the grid with one BLAS thread (issue 26): checked in a fresh
interpreter, where numpy's OpenBLAS starts with a thread per core."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

_CHILD = textwrap.dedent(
    """
    import time

    import numpy as np
    from robota_gui.learning.blas import blas_thread_counts
    from robota_gui.gui.density_worker import DensityWorker
    from robota_gui.learning import DensityGrid, MultiDonut

    np.ones((64, 64)) @ np.ones((64, 64))
    before = blas_thread_counts()
    md = MultiDonut([(0.0, 1.0), (0.0, 1.0)], seed=0)
    md.tell([0.5, 0.5], True)
    worker = DensityWorker(md, lambda m: DensityGrid(m, (0, 1), (0, 1), shape=32))
    deadline = time.monotonic() + 30.0
    while worker.latest() is None and time.monotonic() < deadline:  # its first frame
        time.sleep(0.01)
    assert worker.latest() is not None
    worker.stop()
    print(max(before), max(blas_thread_counts()), len(blas_thread_counts()))
    """
)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.pop(name, None)  # BLAS's own default: a thread per core
    return env


def test_the_density_worker_limits_blas_to_one_thread():
    pytest.importorskip("threadpoolctl")
    if _cores() < 2:
        pytest.skip("one core: BLAS has one thread anyway")
    out = subprocess.run(
        [sys.executable, "-c", _CHILD], env=_child_env(), capture_output=True, text=True,
        timeout=60, check=True,
    ).stdout.split()  # fmt: skip
    before, after, n_libraries = (int(v) for v in out)
    if n_libraries == 0:
        pytest.skip("numpy is not using a BLAS that threadpoolctl knows")
    assert before > 1  # what the worker's grid would have had
    assert after == 1  # every library: numpy's and scipy's


def test_one_blas_thread_is_idempotent_and_reaches_scipys_library():
    pytest.importorskip("threadpoolctl")
    if _cores() < 2:
        pytest.skip("one core: BLAS has one thread anyway")
    code = (
        "from robota_gui.learning.blas import one_blas_thread, blas_thread_counts\n"
        "assert one_blas_thread() and one_blas_thread()\n"
        "import scipy.linalg\n"
        "print(*blas_thread_counts())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=_child_env(), capture_output=True, text=True,
        timeout=60, check=True,
    ).stdout.split()  # fmt: skip
    assert len(out) >= 2 and all(int(v) == 1 for v in out)  # numpy's and scipy's OpenBLAS


def _old_relative_density(values, log_scale):
    """relative_density at 462c87a (the reference)."""
    import math

    import numpy as np

    from robota_gui.gui.density_worker import LOG_LEVELS

    finite = np.isfinite(values)
    if not finite.any():
        return np.full(values.shape, LOG_LEVELS[0] if log_scale else 0.0)
    rel = values - values[finite].max()
    if log_scale:
        out = np.where(finite, rel / math.log(10.0), LOG_LEVELS[0])
        return np.clip(out, *LOG_LEVELS)
    return np.where(finite, np.exp(rel), 0.0)


def _old_colour(rel, levels, lut):
    """DensityWorker._colour at 462c87a."""
    import numpy as np

    lo, hi = levels
    idx = np.clip((rel.T - lo) * ((lut.shape[0] - 1) / (hi - lo)), 0, None)
    return lut[np.minimum(idx.astype(np.intp), lut.shape[0] - 1)].swapaxes(0, 1)


def test_frames_are_scaled_and_coloured_exactly_as_before():
    import numpy as np

    from robota_gui.gui.density_worker import (
        LINEAR_LEVELS,
        LOG_LEVELS,
        DensityWorker,
        relative_density,
    )

    rng = np.random.default_rng(0)
    values = rng.normal(-3.0, 8.0, (120, 90))
    values[:7] = -np.inf  # outside the bounds
    lut = rng.integers(0, 256, (256, 4)).astype(np.uint8)
    worker = DensityWorker.__new__(DensityWorker)  # _colour needs only the colour map
    worker._lut = lut
    for log_scale, levels in ((False, LINEAR_LEVELS), (True, LOG_LEVELS)):
        rel = relative_density(values, log_scale)
        np.testing.assert_array_equal(rel, _old_relative_density(values, log_scale))
        rgba = worker._colour(rel, levels)
        old = _old_colour(rel, levels, lut)
        np.testing.assert_array_equal(rgba, old)
        assert rgba.strides == old.strides  # (y, x) in memory: the image item blits rows
    nothing = np.full((4, 3), -np.inf)
    for log_scale in (False, True):
        np.testing.assert_array_equal(
            relative_density(nothing, log_scale), _old_relative_density(nothing, log_scale)
        )
    odd = values.copy()
    odd[50, 50] = np.nan  # never made by a grid: shown as outside, as before
    np.testing.assert_array_equal(relative_density(odd, True), _old_relative_density(odd, True))
