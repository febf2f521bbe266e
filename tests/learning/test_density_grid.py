"""DensityGrid: equals the direct log-density on its cells, stays equal under incremental
updates, handles slices of higher-dimensional learners, 1-D learners and forgetting.

Its vectorised evaluation (issue 26) is also checked against the one it replaced (the
per-hole loop, kept in benchmarks/bench_density_legacy.py). Stated tolerance: every hole is
cut off beyond its cell window (where its log term is below `HOLE_TOLERANCE`), as a grid
updated hole by hole cuts it, so a grid built at once equals one updated trial by trial to
rounding (1e-10). The old one cut off the narrow holes alone when built at once (its wide
holes it did not), so old and new differ by at most one tolerance per hole."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from robota_gui.learning import (
    DensityGrid,
    FitnessGaussian,
    MultiDonut,
    MultiDonutOptions,
    table1_fitness,
)
from robota_gui.learning import density_grid as dg
from robota_gui.learning.density import HOLE_TOLERANCE
from robota_gui.learning.oracles import TABLE1_BOUNDS_1D, TABLE1_BOUNDS_2D


def direct(md: MultiDonut, grid: DensityGrid, fixed=None) -> np.ndarray:
    if grid.y_centres is None:
        return md.log_density(grid.x_centres[:, None])
    gx, gy = np.meshgrid(grid.x_centres, grid.y_centres, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    if fixed is not None:
        full = np.tile(np.asarray(fixed, float), (pts.shape[0], 1))
        full[:, :2] = pts
        pts = full
    return md.log_density(pts).reshape(gx.shape)


def assert_close(a: np.ndarray, b: np.ndarray) -> None:
    assert np.array_equal(np.isneginf(a), np.isneginf(b))
    fin = np.isfinite(b)
    np.testing.assert_allclose(a[fin], b[fin], atol=1e-6)


def make(seed: int = 0) -> tuple[MultiDonut, FitnessGaussian, np.random.Generator]:
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        md.tell(rng.uniform([0, 0], [2000, 1]), False)
    for _ in range(12):
        md.tell(fg.mean + 0.5 * fg.sd * rng.uniform(-1, 1, 2), True)
    return md, fg, rng


def test_grid_equals_direct_evaluation_on_any_rectangle():
    md, _, _ = make()
    grid = DensityGrid(md, (-100.0, 1200.0), (0.5, 1.1), shape=(64, 48))
    assert grid.values.shape == (64, 48)
    assert_close(grid.values, direct(md, grid))
    # Cells beyond the bounds (ΔT < 0, v > 1) are -inf.
    assert np.all(np.isneginf(grid.values[grid.x_centres < 0]))
    assert np.all(np.isneginf(grid.values[:, grid.y_centres > 1]))


def test_incremental_updates_match_a_fresh_grid():
    md, fg, rng = make()
    grid = DensityGrid(md, (0.0, 2000.0), (0.0, 1.0), shape=64)
    for i in range(25):
        x = rng.uniform([0, 0], [2000, 1])
        md.tell(x, bool(fg.is_success(x)[0]) if i % 5 else True)
        assert grid.update()
    assert not grid.update()  # nothing new: no work
    assert_close(grid.values, direct(md, grid))
    assert_close(grid.values, DensityGrid(md, (0.0, 2000.0), (0.0, 1.0), shape=64).values)


def test_a_hole_changes_only_cells_near_it():
    md, _, _ = make()
    grid = DensityGrid(md, (0.0, 2000.0), (0.0, 1.0), shape=128)
    before = grid.values.copy()
    # A near miss (narrow hole); in the FITTED stage the positive part does not change.
    md.tell([298.0, 0.814], False)
    assert md.holes[-1].covariance[0, 0] ** 0.5 < 100.0
    grid.update()
    changed = np.abs(grid.values - before) > 1e-12
    assert changed[np.abs(grid.x_centres - 298.0) < 50].any()
    assert not changed[grid.x_centres > 900].any()


def test_one_dimensional_grid():
    fg = table1_fitness(1)
    md = MultiDonut(bounds=TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    md.tell([1500.0], False)
    md.tell([300.0], True)
    grid = DensityGrid(md, (0.0, 2000.0), shape=200)
    assert grid.values.shape == (200,)
    md.tell([800.0], False)
    grid.update()
    np.testing.assert_allclose(grid.values, md.log_density(grid.x_centres[:, None]), atol=1e-6)


def test_slice_of_a_four_dimensional_learner():
    fg = FitnessGaussian.from_mean_sd([0.3, 0.9, 0.0, 0.0], [0.1, 0.05, 0.2, 0.2])
    md = MultiDonut(bounds=[(0, 1), (0, 1), (-1, 1), (-1, 1)], fitness=fg, seed=0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        md.tell(rng.uniform([0, 0, -1, -1], [1, 1, 1, 1]), False)
    md.tell([0.3, 0.9, 0.0, 0.1], True)
    fixed = [0.0, 0.0, 0.1, -0.2]
    grid = DensityGrid(md, (0, 1), (0, 1), shape=40, axes=(0, 1), fixed=fixed)
    md.tell([0.5, 0.5, 0.1, -0.2], False)
    grid.update()
    assert_close(grid.values, direct(md, grid, fixed))


def test_forgetting_recomputes_and_stays_exact():
    fg = table1_fitness(2)
    opts = MultiDonutOptions(forget_half_life_trials=5.0)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=0, options=opts)
    grid = DensityGrid(md, (0.0, 2000.0), (0.0, 1.0), shape=32)
    rng = np.random.default_rng(4)
    for _ in range(15):
        md.tell(rng.uniform([0, 0], [2000, 1]), False)
        grid.update()
    assert_close(grid.values, direct(md, grid))


def test_bad_grid_arguments_are_refused_in_words():
    md, _, _ = make()
    with pytest.raises(ValueError, match="y_range"):
        DensityGrid(md, (0.0, 1.0))
    with pytest.raises(ValueError, match="low < high"):
        DensityGrid(md, (1.0, 0.0), (0.0, 1.0))


_BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def _bench_module(name: str):
    """A module of benchmarks/ (the old code and the hole scenarios live there once)."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, _BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


LegacyDensityGrid = _bench_module("bench_density_legacy").LegacyDensityGrid


def like_a_run(n_holes: int, seed: int = 0, options: MultiDonutOptions | None = None):
    """Failures as a learner's run leaves them (bench_density_heatmap's scenario), told as
    robot outcomes (a wear tracker follows them)."""
    make = _bench_module("bench_density_heatmap").like_a_run
    return make(n_holes, seed=seed, options=options, wearing=True)[0]


def one_by_one(md: MultiDonut, *ranges, **kwargs) -> DensityGrid:
    """The grid of ``md`` as a live view gets it: updated after each told trial."""
    replica = MultiDonut(md.bounds, fitness=md.fitness, seed=md.seed, options=md.options)
    grid = DensityGrid(replica, *ranges, **kwargs)
    for x, success, wearing in zip(
        md._told.x.view, md._told.success, md._told.wearing, strict=True
    ):
        replica.tell(x, success, wearing=wearing)
        grid.update()
    return grid


def check(md: MultiDonut, new: DensityGrid, old, fixed=None, live=None) -> None:
    assert np.array_equal(np.isneginf(new.values), np.isneginf(old.values))
    fin = np.isfinite(old.values)
    assert fin.any()
    per_hole = md.n_holes * HOLE_TOLERANCE + 1e-10
    assert np.abs(new.values[fin] - old.values[fin]).max() <= per_hole
    assert np.abs(new.values[fin] - direct(md, new, fixed)[fin]).max() <= per_hole
    np.testing.assert_allclose(new.hole_log_factor, old.hole_log_factor, rtol=0, atol=per_hole)
    if live is not None:  # built hole by hole: the same to rounding
        np.testing.assert_allclose(live.values[fin], new.values[fin], rtol=1e-13, atol=1e-10)
        np.testing.assert_allclose(live.hole_log_factor, new.hole_log_factor, atol=1e-10)


@pytest.mark.parametrize("n_holes", [40, 400, 1500])
def test_a_runs_holes_give_the_old_grid_within_a_tolerance_per_hole(n_holes):
    md = like_a_run(n_holes)
    for shape, ranges in (
        (64, ((0.0, 2000.0), (0.0, 1.0))),
        ((200, 120), ((-100.0, 1200.0), (0.5, 1.1))),  # partly outside the box
    ):
        new = DensityGrid(md, *ranges, shape=shape)
        old = LegacyDensityGrid(md, *ranges, shape=shape)
        check(md, new, old, live=one_by_one(md, *ranges, shape=shape))


def test_random_failures_far_and_wide_give_the_old_grid():
    fg = table1_fitness(2)
    md = MultiDonut(TABLE1_BOUNDS_2D, fitness=fg, seed=2)
    rng = np.random.default_rng(2)
    for _ in range(3):
        md.tell(fg.mean, True)
    for _ in range(301):  # not a multiple of the group of three: the last group is padded
        md.tell(rng.uniform([0, 0], [2000, 1]), False)
    ranges = ((0, 2000), (0, 1))
    check(
        md,
        DensityGrid(md, *ranges, shape=96),
        LegacyDensityGrid(md, *ranges, shape=96),
        live=one_by_one(md, *ranges, shape=96),
    )


def test_one_dimensional_grid_and_a_slice_of_four_dimensions():
    fg = table1_fitness(1)
    md = MultiDonut(TABLE1_BOUNDS_1D, fitness=fg, seed=0)
    rng = np.random.default_rng(1)
    md.tell([300.0], True)
    for _ in range(300):
        md.tell([float(rng.uniform(0, 2000))], False)
    check(
        md,
        DensityGrid(md, (0.0, 2000.0), shape=600),
        LegacyDensityGrid(md, (0.0, 2000.0), shape=600),
        live=one_by_one(md, (0.0, 2000.0), shape=600),
    )
    fg4 = FitnessGaussian.from_mean_sd([0.3, 0.9, 0.0, 0.0], [0.1, 0.05, 0.2, 0.2])
    md4 = MultiDonut([(0, 1), (0, 1), (-1, 1), (-1, 1)], fitness=fg4, seed=0)
    for _ in range(200):
        md4.tell(rng.uniform([0, 0, -1, -1], [1, 1, 1, 1]), False)
    md4.tell([0.3, 0.9, 0.0, 0.1], True)
    fixed = [0.0, 0.0, 0.1, -0.2]
    new = DensityGrid(md4, (0, 1), (0, 1), shape=50, fixed=fixed)
    old = LegacyDensityGrid(md4, (0, 1), (0, 1), shape=50, fixed=fixed)
    check(md4, new, old, fixed, live=one_by_one(md4, (0, 1), (0, 1), shape=50, fixed=fixed))


def test_a_learner_that_forgets_or_tracks_wear_is_evaluated_alike():
    forgets = like_a_run(300, options=MultiDonutOptions(forget_half_life_trials=50.0))
    check(
        forgets,
        DensityGrid(forgets, (0, 2000), (0, 1), shape=80),
        LegacyDensityGrid(forgets, (0, 2000), (0, 1), shape=80),
    )
    tracks = like_a_run(300, options=MultiDonutOptions(track_wear=0.25))
    assert tracks._tracker is not None and tracks.wear_moved
    frame_grid = DensityGrid(tracks, (0, 2000), (0, 1), shape=80, frame=True)
    old_frame = LegacyDensityGrid(tracks, (0, 2000), (0, 1), shape=80, frame=True)
    # The frame's grid has no box and no tilt: compare the holes alone.
    np.testing.assert_allclose(
        frame_grid.hole_log_factor, old_frame.hole_log_factor,
        atol=tracks.n_holes * HOLE_TOLERANCE,
    )  # fmt: skip
    # In the world the cells move with the frame, by less than half a cell: the old grid
    # on the same cells gives the same values.
    new = DensityGrid(tracks, (0, 2000), (0, 1), shape=80)
    cell = 2000.0 / 80
    moved = new.x_centres[0] - 0.5 * cell
    assert 0.0 < abs(moved) <= 0.5 * cell + 1e-9
    np.testing.assert_allclose(np.diff(new.x_centres), cell)
    old = LegacyDensityGrid(tracks, (moved, 2000 + moved), (0, 1), shape=80)
    live = one_by_one(tracks, (0, 2000), (0, 1), shape=80)
    check(tracks, new, old, live=live)
    np.testing.assert_allclose(live.x_centres, new.x_centres, rtol=0, atol=1e-9)


def test_a_robot_trial_of_a_tracking_learner_adds_its_hole_alone(monkeypatch):
    """With track_wear every robot outcome moves every hole in the world; the grid's cells
    move with them, so an update evaluates the new hole, not all of them again."""
    md = like_a_run(400, options=MultiDonutOptions(track_wear=0.25))
    grid = DensityGrid(md, (0, 2000), (0, 1), shape=64)
    evaluated = []
    for name in ("_add_holes", "_add_hole"):
        method = getattr(DensityGrid, name)

        def counting(self, centres, *args, _method=method, _name=name):
            evaluated.append(1 if _name == "_add_hole" else len(centres))
            return _method(self, centres, *args)

        monkeypatch.setattr(DensityGrid, name, counting)
    rng = np.random.default_rng(9)
    shifts = set()
    for _ in range(20):
        md.tell(md.fitness.mean + md.fitness.sd * rng.uniform(-1, 1, 2), False, wearing=True)
        assert grid.update()
        shifts.add(float(grid.x_centres[0]))
    assert len(shifts) > 1  # the frame moved, and the cells with it
    assert sum(evaluated) <= 20 + 2 * md.n_holes  # a hole per trial (and one rebuild at most)
    fin = np.isfinite(grid.values)
    np.testing.assert_allclose(grid.values[fin], direct(md, grid)[fin], atol=1e-6)


def test_thousands_of_deep_holes_in_one_place_do_not_underflow(monkeypatch):
    # 0.05 ** 2000 is far below the smallest float: the product must be taken in pieces.
    fg = table1_fitness(2)
    md = MultiDonut(TABLE1_BOUNDS_2D, fitness=fg, seed=0)
    md.tell(fg.mean, True)
    for _ in range(2000):
        md.tell([1900.0, 0.05], False)
    for chunk in (dg._CHUNK_ELEMENTS, 1 << 10):  # and in chunks of any size
        monkeypatch.setattr(dg, "_CHUNK_ELEMENTS", chunk)
        grid = DensityGrid(md, (0, 2000), (0, 1), shape=48)
        assert np.all(np.isfinite(grid.hole_log_factor))
        fin = np.isfinite(grid.values)
        np.testing.assert_allclose(grid.values[fin], direct(md, grid)[fin], rtol=1e-10, atol=1e-6)
        assert grid.hole_log_factor.min() < -2000 * 2.9  # log(1 - 0.95) per hole at the centre
