"""Run metrics of Fig 7: Measure 1, Measure 2, third block, block split."""

from __future__ import annotations

import math

import pytest

from robota_gui.learning import (
    fig7_blocks,
    measure1,
    measure2,
    success_rate_after,
    third_block_rate,
)

F, S = False, True


def run(first_fail: int, second: str, third: str = "") -> list[bool]:
    return [F] * first_fail + [c == "s" for c in second] + [c == "s" for c in third]


def test_measure1_counts_trials_to_tenth_success():
    outcomes = run(5, "sfsssfssssss")
    assert measure1(outcomes) == 5 + 12
    assert measure1([S] * 9 + [F] * 20) is None
    assert measure1([]) is None


def test_measure2_is_rate_from_first_to_tenth_success():
    outcomes = run(4, "sff" + "s" * 9 + "fs")  # 10th success at 12th trial of the block
    assert measure2(outcomes) == pytest.approx(10 / 12)
    assert math.isnan(measure2([F, F, F]))


def test_measure2_of_an_unfinished_run_uses_what_exists():
    assert measure2([F, S, F, S]) == pytest.approx(2 / 3)


def test_third_block_and_rate_after_tenth():
    second = "s" * 10
    third = "sfssf" + "s" * 7  # 10 successes in 12
    outcomes = run(3, second, third + "ffff")
    assert third_block_rate(outcomes) == pytest.approx(10 / 12)
    assert success_rate_after(outcomes, 10, 10) == pytest.approx(8 / 10)
    assert math.isnan(success_rate_after(run(0, "s" * 10 + "s"), 10, 10))


def test_fig7_blocks_split():
    outcomes = run(2, "s" * 10, "s" * 10 + "ff")
    b = fig7_blocks(outcomes)
    assert b.starts == (0, 2, 12, 22)
    assert b.first.tolist() == [F, F]
    assert b.second.all() and b.second.size == 10
    assert b.third.size == 10
    assert b.rest.tolist() == [F, F]


def test_metrics_reject_non_boolean_input():
    with pytest.raises(ValueError, match="boolean"):
        measure1([0, 2, 1])
