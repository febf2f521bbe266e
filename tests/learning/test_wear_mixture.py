"""`WearMixture`: the wear tracker for a robot whose direction of wear nobody knows, and the
robust adaptive mode built on it (seeded; bare physics for the section IV checks)."""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.learning import MultiDonutOptions
from robota_gui.learning.wear_tracker import WearMixture

HALF = 0.16  # the Table I region's half-width along ΔT, standardised


def _mixture(still: float = 0.15) -> WearMixture:
    return WearMixture(0.15, 0.16, HALF, max_step=0.25, still_weight=still)


def _play(tr: WearMixture, centre_of_trial, n: int, rng: np.random.Generator) -> None:
    """Probe where the mixture predicts the most hits; outcomes from a true region."""
    grid = np.linspace(0.0, 1.0, 201)
    for i in range(n):
        x = float(grid[np.argmax(tr.hit_probability(grid))])
        c = centre_of_trial(i)
        tr.tell(x, bool(abs(x - c) <= HALF and rng.random() < 0.85))


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_it_learns_the_direction_from_outcomes_alone(direction: float) -> None:
    rng = np.random.default_rng(3)
    start = 0.5  # mid-box, so either way is possible
    tr = WearMixture(start, 0.05, HALF, max_step=0.25, still_weight=0.15)
    _play(tr, lambda i: start + direction * min(0.05 * i, 0.3), 12, rng)
    up, down, _still = tr.weights
    assert (up if direction > 0 else down) > 0.8
    assert np.sign(tr.centre - start) == direction and abs(tr.centre - start) > 0.15


def test_a_robot_that_does_not_wear_keeps_its_region() -> None:
    """Its probes stay inside the region that does not move (the estimate of where the region
    is may wander within it: hits only say the probe was inside)."""
    for seed in range(5):
        rng = np.random.default_rng(seed)
        tr = _mixture()
        probes: list[float] = []
        grid = np.linspace(0.0, 1.0, 201)
        for _ in range(12):
            x = float(grid[np.argmax(tr.hit_probability(grid))])
            probes.append(x)
            tr.tell(x, bool(abs(x - 0.15) <= HALF and rng.random() < 0.85))
        inside = np.abs(np.array(probes[2:]) - 0.15) <= HALF
        assert inside.mean() >= 0.8, (seed, probes)


def test_bad_still_weight_is_refused() -> None:
    with pytest.raises(ValueError, match="still_weight"):
        WearMixture(0.1, 0.1, 0.1, max_step=0.2, still_weight=1.0)
    with pytest.raises(ValueError, match="track_unknown_direction"):
        MultiDonutOptions(track_wear=0.2, track_unknown_direction=1.0)


def _section_iv(model: str, learner: str, seeds) -> np.ndarray:
    from robota_gui.experiments.wear_sweep import Cell, run_cell

    return np.array([run_cell(Cell(model, learner, s)).n_successes for s in seeds])


#: Seeds of the section IV checks: ten keep each test to seconds (a robust-mode cell costs
#: about 0.3 s idle, far more on a busy machine). The claims over 200 seeds, with their
#: standard errors, are benchmarks/bench_learning_quality.py's (docs/experiments.md). Over
#: 60 seeds the paired per-seed SDs are 1.9 (robust - repeat, slower-launches), 1.1 (robust -
#: defaults, none) and 2.6 (robust - one-way preset, none): each bound below sits at least 2.5
#: standard errors of 10 seeds from the 200-seed figure, and a robust mode that stopped
#: adapting (it would score as the defaults, 1.92 of 10) misses the first by over 8.
SEEDS = range(10)


def test_the_robust_mode_adapts_without_being_told() -> None:
    """The tab's and --adapt's mode, far above repetition on the default wear (200 seeds:
    +4.07, paired SE 0.13; these 10: +4.0)."""
    robust = _section_iv("slower-launches", "multidonut-robust", SEEDS)
    repeat = _section_iv("slower-launches", "repeat-first-success", SEEDS)
    assert robust.mean() >= repeat.mean() + 2.5


def test_the_robust_mode_costs_little_when_nothing_wears() -> None:
    """Within noise of the paper's defaults on a robot that does not wear (200 seeds: 8.39 vs
    8.06; these 10: +0.4), where the one-way preset is not (these 10: 6.0 below the robust)."""
    still = _section_iv("none", "multidonut-robust", SEEDS)
    defaults = _section_iv("none", "multidonut", SEEDS)
    one_way = _section_iv("none", "multidonut-wear-preset", SEEDS)
    assert still.mean() >= defaults.mean() - 1.0
    assert still.mean() >= one_way.mean() + 3.0


def _two_d_learner(**extra: float):
    from robota_gui.experiments.wear_sweep import ROBUST_ADAPT_OPTIONS
    from robota_gui.learning import MultiDonut, table1_fitness

    options = MultiDonutOptions(**{**ROBUST_ADAPT_OPTIONS, **extra})
    return MultiDonut(
        [(0.0, 2000.0), (0.0, 1.0)], fitness=table1_fitness(2), seed=4, options=options
    )


def test_every_axis_follows_a_region_that_needs_more_speed() -> None:
    """`track_every_axis`: misses at the old speed and hits higher up move the speed tracker,
    and the density (what the tab draws and the sampler draws from) moves with it. Without the
    wear planner, whose prediction would replace the filters' tilt."""
    md = _two_d_learner(track_every_axis=1.0, track_plan=0.0)
    plain = _two_d_learner(track_every_axis=0.0, track_plan=0.0)
    for learner in (md, plain):
        learner.tell([300.0, 0.91], True)
        for v, hit in [(0.91, False), (0.91, False), (0.97, True), (0.97, True), (0.98, True)]:
            learner.tell([300.0, v], hit, wearing=True)
    ((axis, tracker),) = md._axis_trackers
    assert axis == 1 and tracker.centre > 0.93
    assert plain._axis_trackers == []
    speeds = np.array([[300.0, 0.86], [300.0, 0.98]])
    low, high = md.log_density(speeds)
    plain_low, plain_high = plain.log_density(speeds)
    # The holes and successes alone already favour the higher speed; the speed tracker's tilt
    # adds its own, far larger, factor.
    assert (high - low) - (plain_high - plain_low) > 10.0
    # Exact replay, as the tab's scrubber needs: the told data alone gives the same density.
    again = md.at_trial(md.n_trials)
    assert np.allclose(again.log_density(speeds), md.log_density(speeds))
    draws = np.array([md.ask() for _ in range(50)])
    assert np.median(draws[:, 1]) > 0.93


def test_every_axis_is_off_or_on() -> None:
    with pytest.raises(ValueError, match="track_every_axis"):
        MultiDonutOptions(track_wear=0.25, track_unknown_direction=0.15, track_every_axis=0.5)
