"""MultiDonut: the paper's formula, stages, holes from fitness, adaptation, forgetting,
bounds, determinism, replay and numerical robustness."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from robota_gui.learning import DensityGrid, MultiDonut, MultiDonutOptions, Stage, table1_fitness
from robota_gui.learning.oracles import TABLE1_BOUNDS_1D, TABLE1_BOUNDS_2D


def direct_log_density(md: MultiDonut, pts: np.ndarray) -> np.ndarray:
    """The paper's P(x) in user units, written out from the public positive part and holes."""
    pos = md.positive
    comps = [
        np.log(w) + multivariate_normal(m, pos.covariance).logpdf(pts)
        for w, m in zip(pos.weights, pos.means, strict=True)
    ]
    log_p = np.atleast_1d(logsumexp(np.array(comps).reshape(len(comps), -1), axis=0))
    for hole in md.holes:
        diff = pts - hole.centre
        q = np.einsum("ij,jk,ik->i", diff, np.linalg.inv(hole.covariance), diff)
        log_p += np.log(1.0 - hole.height * np.exp(-0.5 * q))
    return log_p


def learner_with_trials(n_success: int, n_fail: int, seed: int = 1) -> MultiDonut:
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(n_fail):
        while True:
            x = rng.uniform([0, 0], [2000, 1])
            if not fg.is_success(x)[0]:
                break
        md.tell(x, False)
    for _ in range(n_success):
        md.tell(fg.mean + 0.5 * fg.sd * rng.uniform(-1, 1, 2), True)
    return md


@pytest.mark.parametrize(("n_success", "n_fail"), [(0, 6), (3, 8), (12, 20)])
def test_log_density_equals_the_papers_formula(n_success, n_fail):
    md = learner_with_trials(n_success, n_fail)
    pts = np.random.default_rng(7).uniform([0, 0], [2000, 1], size=(300, 2))
    got = md.log_density(pts)
    want = direct_log_density(md, pts)
    # Unnormalised: equal up to one additive constant (the box's log volume).
    offset = got - want
    np.testing.assert_allclose(offset, offset[0], atol=1e-8)
    np.testing.assert_allclose(offset[0], np.log(2000.0 * 1.0), rtol=1e-9)


def test_holes_lower_density_at_failure_and_raise_it_nearby_after_normalising():
    fg = table1_fitness(1)
    xs = np.linspace(0, 2000, 4001)[:, None]
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    for x in (800.0, 1000.0, 1200.0):
        md.tell([x], False)
    before = np.exp(md.log_density(xs))
    before /= np.trapezoid(before, xs[:, 0])
    md.tell([1000.0], False)
    after = np.exp(md.log_density(xs))
    after /= np.trapezoid(after, xs[:, 0])
    at = int(np.argmin(np.abs(xs[:, 0] - 1000.0)))
    assert after[at] < 0.5 * before[at]
    far = int(np.argmin(np.abs(xs[:, 0] - 1450.0)))
    assert after[far] > before[far]


def test_stage_changes_at_0_1_and_10_successes():
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=0)
    assert md.stage is Stage.EMPTY
    md.tell([1500.0, 0.2], False)
    assert md.stage is Stage.NO_SUCCESS
    assert md.positive.weights.size == 1
    for i in range(9):
        md.tell([300.0 + 10 * i, 0.9], True)
        assert md.stage is Stage.FEW_SUCCESSES
        assert md.positive.weights.size == i + 1
    md.tell([400.0, 0.92], True)
    assert md.stage is Stage.FITTED
    assert (md.n_successes, md.n_trials) == (10, 11)


def test_positive_part_follows_algorithm_1():
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=0)
    fails = np.array([[1500.0, 0.2], [1000.0, 0.5], [1800.0, 0.4]])
    for f in fails:
        md.tell(f, False)
    np.testing.assert_allclose(md.positive.means[0], fails.mean(axis=0))
    succ = np.array([[300.0, 0.9], [500.0, 0.88]])
    for s in succ:
        md.tell(s, True)
    pos = md.positive
    # Weighted by fitness; Σ0 ∝ Σ_all (all five trials).
    w = fg.fitness(succ)
    np.testing.assert_allclose(pos.weights, w / w.sum())
    cov_all = np.cov(np.vstack([fails, succ]), rowvar=False)
    ratio = pos.covariance / cov_all
    np.testing.assert_allclose(ratio, md.options.few_successes_cov_scale, rtol=1e-3)


def test_hole_height_and_width_grow_with_distance_from_fitness_mean():
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=0)
    near = fg.mean + np.array([0.0, 1.2 * fg.sd[1]])
    md.tell(near, False)
    md.tell([1800.0, 0.1], False)
    h_near, h_far = md.holes
    assert h_near.height < h_far.height < 1.0
    assert np.all(np.diag(h_near.covariance) < np.diag(h_far.covariance))
    assert not h_near.is_adaptation


def test_failure_at_previous_success_gets_a_small_hole():
    fg = table1_fitness(1)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    md.tell([1500.0], False)
    md.tell([300.0], True)
    md.tell([300.0], False)  # the robot wore: the same parameters now fail
    hole = md.holes[-1]
    assert hole.is_adaptation
    assert hole.height == md.options.adaptation_hole_height
    assert hole.height < md.holes[0].height
    # The hole moves density from the failed point towards its neighbourhood.
    before = MultiDonut.replay([[1500.0], [300.0]], [False, True], TABLE1_BOUNDS_1D, fg)
    pts = np.array([[300.0], [360.0]])
    drop_after = np.subtract(*md.log_density(pts))
    drop_before = np.subtract(*before.log_density(pts))
    assert drop_after < drop_before - 0.3


def test_forgetting_is_off_by_default_and_decays_old_holes():
    fg = table1_fitness(1)
    plain = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    forget = MultiDonut(
        bounds=TABLE1_BOUNDS_1D,
        fitness=fg,
        seed=0,
        options=MultiDonutOptions(forget_half_life_trials=2.0),
    )
    for md in (plain, forget):
        md.tell([1500.0], False)
        for x in (1700.0, 1800.0, 1900.0, 1950.0):
            md.tell([x], False)
    assert plain.holes[0].height == pytest.approx(plain.holes[1].height, rel=0.2)
    assert forget.holes[0].height == pytest.approx(plain.holes[0].height / 4.0)
    assert forget.holes[-1].height == pytest.approx(plain.holes[-1].height)


@pytest.mark.parametrize("dims", [1, 2])
def test_asks_stay_inside_bounds_and_never_pile_on_a_bound(dims):
    fg = table1_fitness(dims)
    bounds = TABLE1_BOUNDS_1D if dims == 1 else TABLE1_BOUNDS_2D
    md = MultiDonut(bounds=bounds, fitness=fg, seed=3)
    # Successes right at v = 1 put half the positive part outside the box.
    edge = [[300.0, 1.0], [250.0, 0.999], [350.0, 1.0]] if dims == 2 else [[0.0], [5.0]]
    for e in edge:
        md.tell(e, True)
    xs = np.array([md.ask() for _ in range(400)])
    lo, hi = np.array(bounds).T
    assert np.all(xs >= lo) and np.all(xs <= hi)
    assert not np.any(xs == hi) and not np.any(xs == lo)


def test_same_seed_same_run():
    def run(seed):
        fg = table1_fitness(2)
        md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=seed)
        md.tell([1500.0, 0.3], False)
        out = []
        for _ in range(40):
            x = md.ask()
            md.tell(x, bool(fg.is_success(x)[0]))
            out.append(x)
        return np.array(out)

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_replay_and_at_trial_reproduce_the_density():
    md = learner_with_trials(4, 10)
    pts = np.random.default_rng(2).uniform([0, 0], [2000, 1], size=(50, 2))
    again = MultiDonut.replay(
        md.told_points, md.told_successes, TABLE1_BOUNDS_2D, fitness=md.fitness
    )
    np.testing.assert_allclose(again.log_density(pts), md.log_density(pts))
    early = md.at_trial(5)
    assert early.n_trials == 5 and early.stage is Stage.NO_SUCCESS
    copy = md.copy()
    copy.tell([1000.0, 0.5], False)
    assert copy.n_holes == md.n_holes + 1


def test_ten_thousand_holes_stay_finite_and_sampleable():
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=0)
    md.tell([300.0, 0.9], True)
    rng = np.random.default_rng(0)
    pts = rng.uniform([0, 0], [2000, 1], size=(10_000, 2))
    pts[:5000] = [300.0, 0.9] + rng.normal(0, 1, (5000, 2)) * [20, 0.01]
    pts = np.clip(pts, [0, 0], [2000, 1])
    for p in pts:
        md.tell(p, False)
    vals = md.log_density(rng.uniform([0, 0], [2000, 1], size=(2000, 2)))
    assert not np.any(np.isnan(vals))
    assert np.any(np.isfinite(vals))
    assert np.all(vals < np.inf)
    x = md.ask()
    assert md.last_sampler in {"grid", "rejection"}
    assert np.all((x >= [0, 0]) & (x <= [2000, 1]))
    assert 0.0 <= md.acceptance_rate <= 1.0


def test_log_density_is_minus_inf_outside_bounds():
    md = learner_with_trials(2, 3)
    vals = md.log_density([[-1.0, 0.5], [2001.0, 0.5], [1000.0, 1.01], [1000.0, 0.5]])
    assert np.all(np.isneginf(vals[:3])) and np.isfinite(vals[3])


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda md: md.tell([1.0], True), "2 values"),
        (lambda md: md.tell([np.nan, 0.5], True), "finite"),
        (lambda md: md.tell([1.0, 0.5], "yes"), "True or False"),
        (lambda md: md.log_density(np.zeros((2, 3))), "shape"),
        (lambda md: md.at_trial(99), "between"),
    ],
)
def test_bad_input_is_refused_in_words_and_loses_nothing(call, message):
    md = learner_with_trials(1, 2)
    n = md.n_trials
    with pytest.raises(ValueError, match=message):
        call(md)
    assert md.n_trials == n


def test_bad_construction_is_refused_in_words():
    with pytest.raises(ValueError, match="low < high"):
        MultiDonut(bounds=[(1.0, 0.0)])
    with pytest.raises(ValueError, match="2-D"):
        MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=table1_fitness(2))
    with pytest.raises(ValueError, match="hole_height_far"):
        MultiDonutOptions(hole_height_far=1.0)


def test_works_without_a_fitness_model():
    md = MultiDonut(bounds=[(0.0, 1.0), (0.0, 1.0)], seed=0)
    assert np.all((md.ask() >= 0) & (md.ask() <= 1))
    md.tell([0.5, 0.5], False)
    md.tell([0.2, 0.2], True)
    assert md.holes[0].height == md.options.plain_hole_height
    assert np.all((md.ask() >= 0) & (md.ask() <= 1))


# --- options for a wearing robot (section IV; off by default) ------------------------------


def test_success_half_life_makes_the_newest_success_dominate_and_keeps_holes():
    fg = table1_fitness(1)
    opts = MultiDonutOptions(success_half_life_trials=1.0)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0, options=opts)
    plain = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    for m in (md, plain):
        m.tell([1500.0], False)
        m.tell([298.0], True)  # fitness 1
        m.tell([400.0], True)  # lower fitness, but newer
    w, w_plain = md.positive.weights, plain.positive.weights
    f = fg.fitness(np.array([[298.0], [400.0]]))
    # Each success weighs fitness x 2^(-age): the older one halves once.
    assert w[1] / w[0] == pytest.approx(f[1] / (0.5 * f[0]), rel=1e-9)
    assert w_plain[1] / w_plain[0] == pytest.approx(f[1] / f[0], rel=1e-9)
    # Holes keep their height (unlike forget_half_life_trials).
    assert md.holes[0].height == plain.holes[0].height


def test_adaptation_retract_drops_a_success_the_robot_no_longer_confirms():
    fg = table1_fitness(1)
    opts = MultiDonutOptions(adaptation_retract=0.01)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0, options=opts)
    md.tell([250.0], True)
    md.tell([500.0], True)
    before = md.positive.weights.copy()
    md.tell([251.0], False)  # the same strategy fails now: the robot changed
    after = md.positive.weights
    assert md.holes[-1].is_adaptation
    assert (after[0] / after[1]) == pytest.approx(0.01 * before[0] / before[1], rel=1e-9)
    # The density follows: the stale success's neighbourhood lost most of its mass.
    assert md.log_density(np.array([[240.0]]))[0] < md.log_density(np.array([[510.0]]))[0]
    # A failure far from every success retracts nothing.
    w = md.positive.weights.copy()
    md.tell([1800.0], False)
    assert np.allclose(md.positive.weights, w)


def test_drift_step_moves_a_success_that_fails_again_along_its_axis():
    fg = table1_fitness(1)
    opts = MultiDonutOptions(drift_step=0.1, adaptation_hole_sd=0.05)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0, options=opts)
    plain = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    for m in (md, plain):
        m.tell([300.0], True)
        m.tell([1500.0], False)  # far from the success: moves nothing
    assert md.positive.means[0, 0] == pytest.approx(300.0)
    for m in (md, plain):
        m.tell([310.0], False)  # the success fails again: the robot wore
    # 0.1 of the 0..2000 ms range later; the told data itself is unchanged.
    assert md.positive.means[0, 0] == pytest.approx(500.0)
    assert plain.positive.means[0, 0] == pytest.approx(300.0)
    assert md.told_points[0, 0] == 300.0
    # The shifted success is what a later failure is compared with: a failure at the new
    # place moves it again, one back at the old place (now 200 ms away) does not.
    md.tell([300.0], False)
    assert md.positive.means[0, 0] == pytest.approx(500.0)
    md.tell([505.0], False)
    assert md.positive.means[0, 0] == pytest.approx(700.0)
    # Samples follow: most now fall later than the stale success.
    draws = np.array([md.ask()[0] for _ in range(200)])
    assert np.mean(draws > 400.0) > 0.8
    # Replay (the scrubber, resume) reproduces the moved state exactly.
    again = md.at_trial(md.n_trials)
    assert np.allclose(again.positive.means, md.positive.means)


def test_drift_step_moves_only_its_axis_in_2d():
    opts = MultiDonutOptions(drift_step=-0.2, drift_axis=1.0, adaptation_hole_sd=0.05)
    md = MultiDonut(bounds=[(0.0, 2000.0), (0.0, 1.0)], seed=0, options=opts)
    assert md.options.drift_axis == 1  # a float from the command line is taken as an index
    md.tell([300.0, 0.9], True)
    md.tell([310.0, 0.9], False)
    assert md.positive.means[0] == pytest.approx([300.0, 0.7])
    with pytest.raises(ValueError, match="drift_axis 2"):
        MultiDonut(bounds=[(0.0, 1.0)] * 2, options=MultiDonutOptions(drift_step=0.1, drift_axis=2))


def test_success_fills_holes_shrinks_ordinary_holes_it_lands_in_and_grids_follow():

    fg = table1_fitness(1)
    opts = MultiDonutOptions(success_fills_holes=0.0, success_fills_holes_sd=2.0)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0, options=opts)
    md.tell([1000.0], False)  # outside the Fitness Gaussian: a deep, wide hole
    md.tell([300.0], True)
    md.tell([310.0], False)  # adaptation hole: never filled
    grid = DensityGrid(md, (0.0, 2000.0), shape=64)
    far, adapt = md.holes[0], md.holes[1]
    assert far.height > 0.8 and adapt.is_adaptation
    md.tell([1100.0], True)  # the robot hits where the model expected failure
    assert md.holes[0].height == 0.0
    assert md.holes[1].height == adapt.height
    assert grid.update()
    assert np.allclose(grid.values, md.log_density(grid.x_centres.reshape(-1, 1)))
    # Replay (the scrubber) reproduces the filled state exactly.
    again = md.at_trial(md.n_trials)
    assert [h.height for h in again.holes] == [h.height for h in md.holes]


def test_wear_options_are_off_by_default_and_checked():
    o = MultiDonutOptions()
    assert o.success_half_life_trials is None
    assert o.adaptation_retract == 1.0 and o.success_fills_holes == 1.0
    assert o.drift_step == 0.0
    for bad in (
        {"success_half_life_trials": 0.0},
        {"adaptation_retract": 0.0},
        {"success_fills_holes": 1.5},
        {"success_fills_holes_sd": -1.0},
        {"drift_step": 2.0},
        {"drift_axis": -1},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            MultiDonutOptions(**bad)


def test_track_wear_moves_successes_and_holes_with_the_tracked_region():
    fg = table1_fitness(1)
    opts = MultiDonutOptions(track_wear=0.25)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0, options=opts)
    plain = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    for m in (md, plain):
        m.tell([1500.0], False)  # a Fitness Gaussian judgement: not a robot outcome
        m.tell([300.0], True)
    # Nothing told from the robot yet: exactly the paper's learner.
    assert md.positive.means[0, 0] == pytest.approx(300.0)
    assert [m.ask()[0] for m in (md.copy(), plain.copy())] == [plain.copy().ask()[0]] * 2
    md.tell([300.0], True, wearing=True)
    md.tell([450.0], False, wearing=True)
    tr = md._tracker
    assert tr is not None and tr.n_told == 2
    # Every success and hole is seen where the region has moved since its trial (later);
    # the told data itself is unchanged.
    moved_by = [(tr.centre - tr.centre_at(i)) * 2000.0 for i in (0, 0, 0, 1)]
    assert min(moved_by) > 0.0
    assert md.positive.means[:, 0] == pytest.approx([300.0 + moved_by[1], 300.0 + moved_by[2]])
    assert [h.centre[0] for h in md.holes] == pytest.approx(
        [1500.0 + moved_by[0], 450.0 + moved_by[3]]
    )
    assert md.told_points[:, 0].tolist() == [1500.0, 300.0, 300.0, 450.0]
    # The density carries the tracker's factor: the grid, the formula and the draws agree.
    grid = DensityGrid(md, (0.0, 2000.0), shape=256)
    assert np.allclose(grid.values, md.log_density(grid.x_centres.reshape(-1, 1)))
    draws = np.array([md.ask()[0] for _ in range(300)])
    best = grid.x_centres[np.argmax(grid.values)]
    assert abs(np.median(draws) - best) < 200.0
    assert np.median(draws) > 450.0  # looking later than the stale success and the miss
    # Replay (the scrubber, resume) reproduces the moved state exactly, flags included.
    again = md.at_trial(md.n_trials)
    assert np.allclose(again.positive.means, md.positive.means)
    assert np.allclose(again.log_density(grid.x_centres.reshape(-1, 1)), grid.values)
    before = md.at_trial(2)
    assert before._tracker is None


def test_track_wear_in_2d_moves_only_its_axis_and_is_checked():
    opts = MultiDonutOptions(track_wear=0.2, drift_axis=0)
    md = MultiDonut(bounds=[(0.0, 2000.0), (0.0, 1.0)], seed=0, options=opts)
    md.tell([300.0, 0.9], True, wearing=True)
    md.tell([320.0, 0.9], False, wearing=True)
    means = md.positive.means
    assert means[0, 1] == pytest.approx(0.9)
    assert means[0, 0] > 300.0
    with pytest.raises(ValueError, match="wearing flags"):
        MultiDonut.replay([[1.0, 0.5]], [True], bounds=[(0, 2), (0, 1)], wearing=[True, False])
    with pytest.raises(ValueError, match="drift_axis 2"):
        MultiDonut(bounds=[(0.0, 1.0)] * 2, options=MultiDonutOptions(track_wear=0.1, drift_axis=2))
    for bad in (
        {"track_wear": 1.5},
        {"track_hit_rate": 0.0},
        {"track_edge_sd": 0.0},
        {"track_sharpness": -1.0},
        {"track_still_prior": 1.0},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            MultiDonutOptions(**bad)


@pytest.mark.parametrize("dims", [1, 2])
def test_the_moving_frame_sampler_draws_the_tracked_density(dims):
    """With track_wear the collapsed sampler works on a grid in the moving frame; its draws
    must follow the density the learner reports in the world (holes, box and tilt included)."""
    rng = np.random.default_rng(11)
    bounds = [(0.0, 2000.0)] if dims == 1 else [(0.0, 2000.0), (0.0, 1.0)]
    fg = table1_fitness(dims)
    md = MultiDonut(bounds=bounds, fitness=fg, seed=3, options=MultiDonutOptions(track_wear=0.25))
    for i in range(12):
        x = [300.0 + 60.0 * i] + ([0.9] if dims == 2 else [])
        md.tell(x, bool(rng.random() < 0.6), wearing=True)
    assert md.wear_moved is not None and md.wear_moved > 0.0
    draws = np.array([md._sample_frame_grid() for _ in range(4000)])
    assert np.all((draws >= 0.0) & (draws <= 1.0))
    n_bins = 40
    edges = np.linspace(0.0, 2000.0, n_bins + 1)
    seen = np.histogram(draws[:, 0] * 2000.0, bins=edges)[0] / len(draws)
    # The world density integrated over each bin (marginal over speed in 2-D).
    xs = np.linspace(0.0, 2000.0, 801)[:-1] + 1.25
    if dims == 1:
        logp = md.log_density(xs.reshape(-1, 1))
        p = np.exp(logp - logp.max())
    else:
        vs = np.linspace(0.0, 1.0, 51)[:-1] + 0.01
        pts = np.array([[x, v] for x in xs for v in vs])
        logp = md.log_density(pts).reshape(xs.size, vs.size)
        p = np.exp(logp - logp.max()).sum(axis=1)
    expected = np.histogram(xs, bins=edges, weights=p)[0]
    expected /= expected.sum()
    # Total variation distance: measured 0.017 (1-D) and 0.012 (2-D); a sampler that left
    # out the tracker's factor gives 0.04-0.05, one that forgot the frame's move 1.0.
    assert 0.5 * np.abs(seen - expected).sum() < 0.03
    # And the draws sit where the tracked window went, later than the Fitness Gaussian.
    assert np.median(draws[:, 0]) * 2000.0 > fg.mean[0] + 0.5 * md.wear_moved


def test_fitness_prior_samples_the_fitness_gaussian_until_the_first_success() -> None:
    fg = table1_fitness(2)
    far = [[1800.0, 0.1], [1500.0, 0.3], [1900.0, 0.05]]  # failures far from the region

    def learner(scale: float) -> MultiDonut:
        md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=4,
                        options=MultiDonutOptions(fitness_prior_cov_scale=scale))  # fmt: skip
        for x in far:
            md.tell(x, False)
        return md

    seeded, paper = learner(1.0), learner(0.0)
    asks = np.array([seeded.ask() for _ in range(200)])
    hit_rate = float(np.mean(fg.is_success(asks)))
    # Inside the 1 SD radius of a 2-D Gaussian: 39 % of its draws, more once the box cuts
    # off the speeds above 1 (the mean is 0.91, 1.1 SD from the edge).
    assert 0.3 < hit_rate < 0.7
    assert np.mean(fg.is_success(np.array([paper.ask() for _ in range(200)]))) < 0.1
    pos = seeded.positive
    assert pos is not None and np.allclose(pos.means[0], fg.mean)
    assert np.allclose(pos.covariance, fg.cov, rtol=1e-3)
    seeded.tell(fg.mean, True)  # from the first success on, the paper's mixture
    assert seeded.stage is Stage.FEW_SUCCESSES
    assert np.allclose(seeded.positive.means[0], fg.mean)
    assert not np.allclose(seeded.positive.covariance, fg.cov, rtol=0.5)
    with pytest.raises(ValueError, match="fitness_prior_cov_scale"):
        MultiDonutOptions(fitness_prior_cov_scale=-1.0)
