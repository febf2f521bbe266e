"""`WearTracker`: the filter that follows a drifting success region (track_wear option)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from robota_gui.learning.wear_tracker import WearTracker

HALF = 0.15
EDGE = 0.035


def p_hit(x: float, centre: float, rate: float = 0.85) -> float:
    """The same interval model the tracker assumes, as the ground truth of these tests."""
    return rate * float(ndtr((x - centre + HALF) / EDGE) - ndtr((x - centre - HALF) / EDGE))


def follow(tracker: WearTracker, centres: list[float], rng: np.random.Generator) -> list[float]:
    """Play at the tracker's best point each trial; returns its error on each trial."""
    grid = np.linspace(0.0, 1.0, 401)
    errors = []
    for c in centres:
        x = float(grid[np.argmax(tracker.hit_probability(grid))])
        errors.append(abs(tracker.centre - c))
        tracker.tell(x, bool(rng.random() < p_hit(x, c)))
    return errors


def drifting_centres(start: float, first_step: float, decay: float, n: int) -> list[float]:
    out, c, step = [], start, first_step
    for _ in range(n):
        out.append(c)
        c += step
        step *= decay
    return out


def test_it_follows_a_region_that_moves_later_and_levels_off() -> None:
    rng = np.random.default_rng(3)
    errors = []
    for _ in range(40):
        tr = WearTracker(0.15, 0.16, HALF, max_step=0.25, edge_sd=EDGE)
        errors.append(follow(tr, drifting_centres(0.15, 0.11, 0.72, 10), rng))
    e = np.array(errors)
    # The region moves 0.37 in all and the tracker only sees hits and misses; it stays
    # well inside the region's half-width (0.15) on average (measured 0.063), and late on,
    # where an estimate that never moved would be 0.33-0.37 off, within 0.1 (measured 0.079).
    assert e[:, 1:].mean() < 0.08
    assert e[:, 6:].mean() < 0.1
    moved = np.array(drifting_centres(0.15, 0.11, 0.72, 10)) - 0.15
    assert np.all(e[:, 6:].mean(axis=0) < moved[6:] / 3)


def test_a_negative_max_step_tracks_a_region_that_moves_earlier() -> None:
    rng = np.random.default_rng(4)
    later = WearTracker(0.3, 0.1, HALF, max_step=0.2, edge_sd=EDGE)
    earlier = WearTracker(0.7, 0.1, HALF, max_step=-0.2, edge_sd=EDGE)
    outcomes = [bool(v) for v in rng.random(8) < 0.7]
    for i, ok in enumerate(outcomes):
        later.tell(0.3 + 0.05 * i, ok)
        earlier.tell(0.7 - 0.05 * i, ok)
    # Mirror images: the same evidence, mirrored about 0.5, gives the mirrored estimate.
    assert later.centre > 0.3 and earlier.centre < 0.7
    assert earlier.centre == pytest.approx(1.0 - later.centre, abs=1e-6)
    for i in range(8):
        assert earlier.centre_at(i) == pytest.approx(1.0 - later.centre_at(i), abs=1e-6)


def test_hit_probability_is_a_probability_and_peaks_at_the_estimate() -> None:
    tr = WearTracker(0.4, 0.05, HALF, max_step=0.1, hit_rate=0.8, edge_sd=EDGE)
    tr.tell(0.4, True)
    x = np.linspace(0.0, 1.0, 501)
    p = tr.hit_probability(x)
    assert np.all(p >= 0.0) and np.all(p <= 0.8 + 1e-12)
    # After a hit the region is predicted to have moved on (later), never back.
    assert x[np.argmax(p)] > 0.4
    assert tr.centre > tr.centre_at(0)
    assert tr.n_told == 1


def test_a_still_prior_lets_it_keep_to_a_region_that_does_not_move() -> None:
    rng = np.random.default_rng(5)
    err_wear, err_still = [], []
    for _ in range(30):
        for still, errs in ((0.0, err_wear), (0.9, err_still)):
            tr = WearTracker(0.3, 0.1, HALF, max_step=0.25, edge_sd=EDGE, still_prior=still)
            errs.append(follow(tr, [0.3] * 10, rng))
    # A region that stays put is found again far better when standing still is likely a priori.
    assert np.mean(err_still) < np.mean(err_wear) - 0.03


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"max_step": 0.0}, "max_step"),
        ({"max_step": 2.0}, "max_step"),
        ({"max_step": 0.1, "hit_rate": 0.0}, "hit_rate"),
        ({"max_step": 0.1, "still_prior": 1.0}, "still_prior"),
        ({"max_step": 0.1, "edge_sd": 0.0}, "edge_sd"),
    ],
)
def test_bad_settings_are_refused_in_words(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        WearTracker(0.5, 0.1, HALF, **kwargs)
