"""The AUC from scipy.stats (issue 27) gives the numbers the hand-made rank sum gave."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robota_gui.experiments.session_stats import auc


def _hand_made_auc(pos: np.ndarray, neg: np.ndarray) -> float:
    """session_stats.auc before scipy: average ranks for ties, then the rank sum."""
    allv = np.concatenate([pos, neg])
    order = np.argsort(allv, kind="mergesort")
    ranks = np.empty(allv.size, dtype=float)
    sorted_v = allv[order]
    i = 0
    while i < allv.size:
        j = i
        while j + 1 < allv.size and sorted_v[j + 1] == sorted_v[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    n1, n0 = pos.size, neg.size
    return float((ranks[:n1].sum() - n1 * (n1 + 1) / 2.0) / (n1 * n0))


@pytest.mark.parametrize("seed", range(20))
def test_scipy_gives_the_hand_made_numbers(seed):
    rng = np.random.default_rng(seed)
    n1, n0 = int(rng.integers(1, 60)), int(rng.integers(1, 60))
    pos = np.round(rng.normal(1.0, 1.0, n1), int(rng.integers(0, 3)))  # rounding makes ties
    neg = np.round(rng.normal(0.0, 1.0, n0), int(rng.integers(0, 3)))
    assert auc(pos, neg) == pytest.approx(_hand_made_auc(pos, neg), abs=1e-12)


def test_the_edges():
    one, two = np.array([0.9]), np.array([0.1, 0.9])
    assert auc(one, two) == _hand_made_auc(one, two) == 0.75  # a tie counts a half
    assert auc(np.ones(4), np.zeros(3)) == 1.0
    assert auc(np.zeros(4), np.ones(3)) == 0.0
    assert auc(np.full(5, 0.5), np.full(2, 0.5)) == 0.5  # all tied
    assert math.isnan(auc(np.array([]), two)) and math.isnan(auc(one, np.array([])))
