"""Run metrics of the paper (section III, Fig 7) on a sequence of outcomes in trial order.

Trial numbers are 1-based and count every outcome given, demonstrations or initial random
points included.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def _outcomes(outcomes: Sequence[bool] | ArrayLike) -> np.ndarray:
    arr = np.asarray(outcomes)
    if arr.ndim != 1:
        raise ValueError(f"outcomes must be a 1-D sequence of booleans, got shape {arr.shape}")
    if arr.size and arr.dtype != bool:
        if not np.all((arr == 0) | (arr == 1)):
            raise ValueError("outcomes must be booleans (or 0/1)")
        arr = arr.astype(bool)
    return arr.astype(bool)


def trials_to_successes(outcomes: Sequence[bool] | ArrayLike, n: int) -> int | None:
    """1-based trial number of the ``n``-th success, or None if it never happens."""
    if n < 1:
        raise ValueError("n must be >= 1")
    hits = np.flatnonzero(_outcomes(outcomes))
    return int(hits[n - 1]) + 1 if hits.size >= n else None


def measure1(outcomes: Sequence[bool] | ArrayLike, n_successes: int = 10) -> int | None:
    """Measure 1: number of trials needed to reach 10 successes (None if never)."""
    return trials_to_successes(outcomes, n_successes)


def measure2(outcomes: Sequence[bool] | ArrayLike, n_successes: int = 10) -> float:
    """Measure 2: success rate after the first success — Fig 7's second block.

    The block runs from the first success up to and including the ``n_successes``-th (or to
    the end of the run if that never comes). NaN when there is no success at all.
    """
    return _rate(fig7_blocks(outcomes, n_successes).second)


def third_block_rate(
    outcomes: Sequence[bool] | ArrayLike, n_successes: int = 10, n_more: int = 10
) -> float:
    """Success rate of Fig 7's third block: after the 10th success up to the 20th (or the
    end of the run). NaN when the block is empty."""
    return _rate(fig7_blocks(outcomes, n_successes, n_more).third)


def success_rate_after(
    outcomes: Sequence[bool] | ArrayLike, n_successes: int = 10, n_trials: int = 10
) -> float:
    """Success rate of the ``n_trials`` trials right after the ``n_successes``-th success
    (NaN if fewer remain than asked for: the rate would be over a shorter window)."""
    arr = _outcomes(outcomes)
    at = trials_to_successes(arr, n_successes)
    if at is None or arr.size - at < n_trials:
        return math.nan
    return float(arr[at : at + n_trials].mean())


@dataclass(frozen=True)
class Fig7Blocks:
    """Fig 7's blocks of a run: outcome arrays, and where each starts (0-based index)."""

    first: np.ndarray  # only failures, before the first success
    second: np.ndarray  # from the first success to the 10th, inclusive
    third: np.ndarray  # after the 10th success up to the 20th, inclusive
    rest: np.ndarray  # after the 20th
    starts: tuple[int, int, int, int]


def fig7_blocks(
    outcomes: Sequence[bool] | ArrayLike, n_successes: int = 10, n_more: int = 10
) -> Fig7Blocks:
    """Split a run into Fig 7's blocks (a block is cut short where the run ends)."""
    arr = _outcomes(outcomes)
    n = arr.size
    hits = np.flatnonzero(arr)

    def end_after(k: int) -> int:
        return int(hits[k - 1]) + 1 if hits.size >= k else n

    a = int(hits[0]) if hits.size else n
    b = end_after(n_successes)
    c = end_after(n_successes + n_more)
    return Fig7Blocks(
        first=arr[:a], second=arr[a:b], third=arr[b:c], rest=arr[c:], starts=(0, a, b, c)
    )


def _rate(block: np.ndarray) -> float:
    return float(block.mean()) if block.size else math.nan
