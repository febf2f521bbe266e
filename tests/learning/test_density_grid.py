"""DensityGrid: equals the direct log-density on its cells, stays equal under incremental
updates, handles slices of higher-dimensional learners, 1-D learners and forgetting."""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.learning import (
    DensityGrid,
    FitnessGaussian,
    MultiDonut,
    MultiDonutOptions,
    table1_fitness,
)
from robota_gui.learning.oracles import TABLE1_BOUNDS_1D, TABLE1_BOUNDS_2D


def direct(md: MultiDonut, grid: DensityGrid, fixed=None) -> np.ndarray:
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
