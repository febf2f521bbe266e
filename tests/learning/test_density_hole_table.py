"""`MultiDonut.hole_table`: the holes as arrays, equal to the `Hole` objects made one by one
(as `holes` made them before the table), for a plain learner and one that tracks wear."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from robota_gui.learning import Hole, MultiDonut, MultiDonutOptions, table1_fitness
from robota_gui.learning.multi_donut import HoleTable
from robota_gui.learning.oracles import TABLE1_BOUNDS_2D


def holes_one_by_one(md: MultiDonut) -> tuple[Hole, ...]:
    """The loop `MultiDonut.holes` ran before the table (kept in the heatmap benchmark)."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_density_legacy.py"
    spec = importlib.util.spec_from_file_location("bench_density_legacy", path)
    assert spec is not None and spec.loader is not None
    module = sys.modules.setdefault("bench_density_legacy", importlib.util.module_from_spec(spec))
    if not hasattr(module, "legacy_holes"):
        spec.loader.exec_module(module)
    return module.legacy_holes(md)


def assert_same(a: Hole, b: Hole) -> None:
    np.testing.assert_array_equal(a.centre, b.centre)
    np.testing.assert_array_equal(a.covariance, b.covariance)
    assert a.height == b.height
    assert a.trial_index == b.trial_index and type(a.trial_index) is type(b.trial_index)
    assert a.is_adaptation is b.is_adaptation


def learner(options: MultiDonutOptions | None = None, n: int = 120) -> MultiDonut:
    fg = table1_fitness(2)
    md = MultiDonut(TABLE1_BOUNDS_2D, fitness=fg, seed=5, options=options)
    rng = np.random.default_rng(5)
    for i in range(n):
        x = md.ask() if i % 3 else rng.uniform([0, 0], [2000, 1])
        md.tell(x, bool(fg.is_success(x)[0]) and i % 4 != 0, wearing=i > 40)
    return md


@pytest.mark.parametrize(
    "options",
    [
        None,
        MultiDonutOptions(forget_half_life_trials=30.0),
        MultiDonutOptions(track_wear=0.25, track_unknown_direction=0.15, track_every_axis=1.0),
    ],
    ids=["paper", "forgetting", "tracking wear"],
)
def test_the_table_gives_the_holes_made_one_by_one(options):
    md = learner(options)
    if options is not None and options.track_wear:
        assert md._tracker is not None and md.wear_moved  # the frame has moved the holes
    reference = holes_one_by_one(md)
    table = md.hole_table
    assert len(table) == md.n_holes == len(reference) > 20
    assert any(h.is_adaptation for h in reference) and not all(h.is_adaptation for h in reference)
    for a, b in zip(table, reference, strict=True):
        assert_same(a, b)
    for a, b in zip(md.holes, reference, strict=True):
        assert_same(a, b)
    assert_same(table[-1], reference[-1])
    np.testing.assert_array_equal(table.centres, [h.centre for h in reference])
    np.testing.assert_array_equal(table.heights, [h.height for h in reference])
    np.testing.assert_array_equal(table.is_adaptation, [h.is_adaptation for h in reference])
    np.testing.assert_array_equal(table.sds**2, [np.diag(h.covariance) for h in reference])


def test_the_table_is_read_only_and_slices_and_round_trips():
    md = learner()
    table = md.hole_table
    with pytest.raises(ValueError):
        table.centres[0, 0] = 1.0
    tail = table[-5:]
    assert isinstance(tail, HoleTable) and len(tail) == 5
    assert_same(tail[0], table[len(table) - 5])
    again = HoleTable.from_holes(list(table), dim=2)
    np.testing.assert_array_equal(again.centres, table.centres)
    np.testing.assert_allclose(again.sds, table.sds, rtol=1e-15)
    np.testing.assert_array_equal(again.trial_indices, table.trial_indices)
    assert HoleTable.from_holes(table, dim=2) is table
    empty = HoleTable.from_holes([], dim=2)
    assert len(empty) == 0 and empty.centres.shape == (0, 2)
    assert len(MultiDonut(TABLE1_BOUNDS_2D, seed=1).hole_table) == 0
