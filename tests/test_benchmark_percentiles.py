"""The benchmarks report percentiles with `np.percentile`; each method they pass picks the
observed value their hand-made index rules picked before (so figures in the docs still match).
"""

from __future__ import annotations

import math

import numpy as np


def _nearest_rank(values: list[float], q: float) -> float:
    """The old bench_busy_window rule: the ceil(q n)-th smallest (q a fraction)."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))]


def _rounded_index(values: list[float], q: float) -> float:
    """The old bench_{firmware,robot_link,link_robustness,gui_session,inputs_latency} rule."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q / 100.0 * (len(ordered) - 1)))]


def _floor_p99(values: list[float]) -> float:
    """The old bench_teleop_loop rule."""
    ordered = sorted(values)
    return ordered[min(int(0.99 * len(ordered)), len(ordered) - 1)]


def test_each_method_picks_what_the_old_rule_picked() -> None:
    for n in [*range(1, 400), 1000, 2000, 4001]:  # every small size: the rules differ by one
        values = list(np.random.default_rng(n).exponential(2.0, n))  # latency-like, no ties
        for q in (50.0, 90.0, 99.0):
            want = _nearest_rank(values, q / 100)
            assert np.percentile(values, q, method="inverted_cdf") == want, (n, q)
            assert np.percentile(values, q, method="nearest") == _rounded_index(values, q), (n, q)
        assert np.percentile(values, 99, method="higher") == _floor_p99(values), n


def test_the_default_method_would_not_do() -> None:
    """Why the methods are passed: numpy's default interpolates between two observations."""
    values = [1.0, 2.0, 3.0, 4.0]
    assert np.percentile(values, 50) == 2.5
    assert np.percentile(values, 50, method="nearest") == _rounded_index(values, 50.0) == 3.0
