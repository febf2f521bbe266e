"""`WearHypotheses` (the `track_plan` option of the robust adaptive mode): a posterior over
whole stories of the wear, and each robot trial at its best predicted hit probability."""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.learning import MultiDonut, MultiDonutOptions, table1_fitness
from robota_gui.learning.wear_hypotheses import WearHypotheses

# The Table I region along ΔT, standardised over 0-2000 ms: centre 298 ms, SD 325 ms.
CENTRE, SD = 298.04 / 2000, 325.43 / 2000


def _one_d(seed: int = 3) -> WearHypotheses:
    return WearHypotheses([CENTRE], [SD], [SD], [0.035], seed=seed)


def test_same_seed_same_story_and_choice() -> None:
    a, b = _one_d(5), _one_d(5)
    for u, hit in [(0.15, True), (0.16, False), (0.4, True)]:
        a.tell([u], hit)
        b.tell([u], hit)
    assert np.array_equal(a.weights, b.weights)
    assert np.array_equal(a.best(), b.best())
    assert not np.array_equal(_one_d(6)._c0, _one_d(5)._c0)  # the stories are drawn


def test_a_robot_that_keeps_hitting_is_believed_still_and_kept() -> None:
    h = _one_d()
    first = float(h.best()[0])
    assert abs(first - CENTRE) < 0.05  # starts where the Fitness Gaussian puts the region
    prior_still = h.still_weight
    for _ in range(6):
        h.tell([first], True)
    assert h.still_weight > prior_still + 0.2
    assert abs(float(h.best()[0]) - first) < 0.05  # it stays where the hits are


def test_follows_a_region_that_moved_later() -> None:
    """Misses where it hit, then hits 600 ms later: the next trial goes there, not back."""
    h = _one_d()
    h.tell([0.15], True)
    h.tell([0.15], False)
    h.tell([0.15], False)
    probe = float(h.best()[0])
    assert probe > 0.3  # it no longer believes the old place
    for _ in range(3):
        h.tell([0.45], True)
    assert abs(float(h.best()[0]) - 0.45) < 0.08
    assert h.hit_probability([[0.45]])[0] > 0.6 > 0.2 > h.hit_probability([[0.15]])[0]


def test_every_story_keeps_its_region_in_the_box() -> None:
    h = WearHypotheses([0.05, 0.9], [0.2, 0.1], [0.1, 0.05], [0.02, 0.01], seed=1)
    worn, _ = h._state(10_000)  # long after every move is made
    assert np.all((worn >= 0.0) & (worn <= 1.0))
    assert np.all((h.best() >= 0.0) & (h.best() <= 1.0))


def test_rejects_bad_settings() -> None:
    with pytest.raises(ValueError, match="> 0"):
        WearHypotheses([0.1], [0.0], [0.1], [0.01])
    with pytest.raises(ValueError, match="still_prior"):
        WearHypotheses([0.1], [0.1], [0.1], [0.01], still_prior=1.0)
    with pytest.raises(ValueError, match="values"):
        _one_d().tell([0.1, 0.2], True)
    with pytest.raises(ValueError, match="track_plan"):
        MultiDonutOptions(track_plan=0.5)


def _learner(**options: float) -> MultiDonut:
    from robota_gui.experiments.wear_sweep import ROBUST_ADAPT_OPTIONS

    opts = MultiDonutOptions(**{**ROBUST_ADAPT_OPTIONS, "track_plan": 1.0, **options})
    return MultiDonut([(0.0, 2000.0), (0.0, 1.0)], fitness=table1_fitness(2), seed=4, options=opts)


def test_the_robust_mode_plans_robot_trials_and_replays_exactly() -> None:
    md = _learner()
    md.tell([300.0, 0.91], True)  # a training success: not a robot outcome
    md.ask()
    assert md.planner is None and md.last_sampler != "wear-plan"
    trials = [([300.0, 0.91], True), ([320.0, 0.91], False), ([330.0, 0.92], False)]
    for x, hit in trials:
        md.tell(x, hit, wearing=True)
    x = md.ask()
    assert md.last_sampler == "wear-plan"
    assert np.allclose(x, md._lo + md.planner.best() * md._width)
    assert x[0] > 500.0  # two misses at the old place: it looks later
    again = md.at_trial(md.n_trials)
    assert np.array_equal(again.ask(), x)  # the posterior is a function of what was told
    off = _learner(track_plan=0.0)
    off.tell([300.0, 0.91], True)
    for x, hit in trials:
        off.tell(x, hit, wearing=True)
    off.ask()
    assert off.planner is None and off.last_sampler != "wear-plan"


def test_the_heatmap_shows_where_the_planner_expects_hits() -> None:
    """The density's tilt (what `DensityGrid` draws) is the planner's prediction: highest at
    the next trial, far lower where the robot stopped hitting."""
    from robota_gui.learning import DensityGrid

    md = _learner()
    md.tell([300.0, 0.91], True)
    for x, hit in [([300.0, 0.91], True), ([320.0, 0.91], False), ([310.0, 0.91], False)]:
        md.tell(x, hit, wearing=True)
    grid = DensityGrid(md, x_range=(0, 2000), y_range=(0, 1), shape=64)
    nxt = md.ask()
    u_next = (nxt - md._lo) / md._width
    u_old = (np.array([310.0, 0.91]) - md._lo) / md._width
    tilt = md._tilt_log(np.array([u_next, u_old]))
    assert tilt[0] == pytest.approx(0.0, abs=1e-9)
    assert tilt[1] < tilt[0] - 5.0
    before = grid.values.copy()
    md.tell(nxt, True, wearing=True)
    assert grid.update()  # a robot outcome redraws the map
    assert not np.array_equal(before, grid.values)


def test_a_region_centred_past_the_box_edge_still_gets_its_stories() -> None:
    """A Fitness Gaussian centred on or beyond the box's edge (a joint at its limit) must not
    leave the draw looping: every story still keeps its region in the box."""
    h = WearHypotheses([1.4, 0.5], [0.01, 0.1], [0.01, 0.1], [0.002, 0.02], seed=2)
    assert np.all((h._c0 >= 0.0) & (h._c0 <= 1.0))
    worn, _ = h._state(10_000)
    assert np.all((worn >= 0.0) & (worn <= 1.0))
    assert 0.9 <= h.best()[0] <= 1.0
