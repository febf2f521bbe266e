"""`DensityView`: the 1-D curve's fill follows the scale; the legend stays off the data and
matches what is drawn; the holes alone, as a 2-D map and a 1-D curve, with outlines coloured by
depth."""

from __future__ import annotations

import time

import numpy as np
import pytest

from robota_gui.gui.density_view import LOG_LEVELS, DensityView, ViewTrials
from robota_gui.learning import DensityGrid, MultiDonut, table1_fitness

pytestmark = pytest.mark.gui


def test_the_fill_reaches_down_to_the_floor_of_the_scale(qtbot):
    view = DensityView()
    qtbot.addWidget(view)
    fg = table1_fitness(1)
    view.configure(("delay_ms",), [(0.0, 2000.0)], fg)
    md = MultiDonut([(0.0, 2000.0)], fitness=fg, seed=1)
    md.tell([300.0], True)
    no_trials = ViewTrials(points=np.empty((0, 1)), outcomes=np.empty(0, bool))

    def fill_floor(grid: DensityGrid) -> float:
        view.show_state(grid, md.holes, no_trials, None, None)
        xs, _ = view.curve.getData()
        np.testing.assert_array_equal(xs, grid.x_centres)  # the fill spans the curve
        assert view.curve.opts["fillBrush"] is not None
        return view.curve.opts["fillLevel"]

    grid = DensityGrid(md, (0.0, 2000.0), shape=100)
    assert fill_floor(grid) == 0.0
    view.set_log_scale(True)
    assert fill_floor(grid) == LOG_LEVELS[0]
    view.set_log_scale(False)
    assert fill_floor(grid) == 0.0
    narrow = DensityGrid(md, (200.0, 800.0), shape=50)
    assert fill_floor(narrow) == 0.0


def test_the_legend_and_the_axes_keep_their_place_when_a_run_starts(qtbot):
    view = DensityView()
    qtbot.addWidget(view)
    view.resize(950, 540)
    view.show()
    qtbot.waitExposed(view)

    def place() -> tuple[float, ...]:
        legend, plot = view.legend.sceneBoundingRect(), view.plot.sceneBoundingRect()
        box = view.plot.vb.sceneBoundingRect()  # the data area: the axes keep their size
        return legend.bottom(), plot.top(), plot.height(), box.left(), box.top(), box.bottom()

    def settled() -> tuple[float, ...]:
        # Painted (axes size their text when they paint) and laid out until nothing moves.
        def still() -> bool:
            view.grab()
            now = place()
            qtbot.wait(1)
            return place() == now

        qtbot.waitUntil(still, timeout=5000)
        assert view.legend.isVisible()  # the one legend shown is the one for this dimension
        return place()

    before = settled()
    view.configure(("delay_ms",), [(0.0, 2000.0)], table1_fitness(1))
    one_d = settled()
    labels_1d = [label.text for _, label in view.legend.items]
    view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], table1_fitness(2))
    two_d = settled()
    labels_2d = [label.text for _, label in view.legend.items]
    # Never over the data: the legend ends above the plot, and a new run does not move it.
    assert all(state[0] <= state[1] for state in (before, one_d, two_d))
    assert before[1:] == one_d[1:] == two_d[1:]
    assert "MultiDonut density" in labels_1d and "MultiDonut density" not in labels_2d
    assert "deep hole" in labels_1d and "success" in labels_2d
    # The holes for wear have their entry from the start: added with the first such hole,
    # it rearranged the legend mid-run (issue 25).
    assert all(any("wear" in text for text in labels) for labels in (labels_1d, labels_2d))


def test_a_narrow_view_wraps_its_legend_instead_of_cutting_it(qtbot):
    view = DensityView()
    qtbot.addWidget(view)
    view.show()
    qtbot.waitExposed(view)
    for width in (950, 580, 430):
        view.resize(width, 420)
        qtbot.waitUntil(lambda w=width: view.width() == w, timeout=2000)
        for dim in (1, 2):
            bounds = [(0.0, 2000.0), (0.0, 1.0)][:dim]
            view.configure(("delay_ms", "speed")[:dim], bounds, table1_fitness(dim))

            def fits(w=width) -> bool:
                view.grab()  # painted and laid out
                legend = view.legend.sceneBoundingRect()
                return (
                    legend.right() <= w and legend.bottom() <= view.plot.sceneBoundingRect().top()
                )

            qtbot.waitUntil(fits, timeout=3000)


def _learner_with_holes(dim: int) -> tuple[MultiDonut, list]:
    fg = table1_fitness(dim)
    bounds = [(0.0, 2000.0), (0.0, 1.0)][:dim]
    md = MultiDonut(bounds, fitness=fg, seed=3)
    md.tell([300.0, 0.9][:dim], True)
    for x in ([1500.0, 0.2], [1200.0, 0.5], [900.0, 0.3]):
        md.tell(x[:dim], False)
    return md, bounds


def test_the_hole_map_shows_the_product_of_the_hole_factors(qtbot):
    md, bounds = _learner_with_holes(2)
    grid = DensityGrid(md, bounds[0], bounds[1], shape=(80, 60))
    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms", "speed"), bounds, table1_fitness(2))
    no_trials = ViewTrials(points=np.empty((0, 2)), outcomes=np.empty(0, bool))
    view.show_state(grid, md.holes, no_trials, None, None)
    distribution = view.shown_values.copy()
    view.set_hole_map(True)
    view.show_state(grid, md.holes, no_trials, None, None)
    factor = view.shown_values
    # Π(1 − h·e) of every hole, evaluated here directly at the cell centres.
    gx, gy = np.meshgrid(grid.x_centres, grid.y_centres, indexing="ij")
    expected = np.ones(gx.shape)
    for h in md.holes:
        d = np.stack([gx - h.centre[0], gy - h.centre[1]], axis=-1)
        q = np.einsum("...i,ij,...j->...", d, np.linalg.inv(h.covariance), d)
        expected *= 1.0 - h.height * np.exp(-0.5 * q)
    np.testing.assert_allclose(factor, expected, atol=1e-9)
    assert factor.min() < 0.1 and factor.max() > 0.9  # carved deep somewhere, barely elsewhere
    assert not np.allclose(factor, distribution)
    assert "holes alone" in view.colour_bar.axis.labelText


def test_the_1d_view_draws_the_hole_factor_as_its_own_curve(qtbot):
    md, bounds = _learner_with_holes(1)
    grid = DensityGrid(md, bounds[0], shape=200)
    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms",), bounds, table1_fitness(1))
    no_trials = ViewTrials(points=np.empty((0, 1)), outcomes=np.empty(0, bool))
    view.show_state(grid, md.holes, no_trials, None, None)
    xs, ys = view.hole_curve.getData()
    np.testing.assert_array_equal(xs, grid.x_centres)
    np.testing.assert_allclose(ys, np.exp(grid.hole_log_factor))
    deepest = xs[np.argmin(ys)]
    assert min(abs(deepest - h.centre[0]) for h in md.holes) < 100.0  # dips at a hole
    view.set_log_scale(True)
    view.configure(("delay_ms",), bounds, table1_fitness(1))
    view.show_state(grid, md.holes, no_trials, None, None)
    _, log_ys = view.hole_curve.getData()
    np.testing.assert_allclose(log_ys, np.clip(grid.hole_log_factor / np.log(10), -6, 0))


def test_outlines_are_coloured_by_depth_and_the_legend_stays_when_a_hole_for_wear_comes(qtbot):
    from robota_gui.learning import Hole

    view = DensityView()
    qtbot.addWidget(view)
    bounds = [(0.0, 2000.0), (0.0, 1.0)]
    view.configure(("delay_ms", "speed"), bounds, table1_fitness(2))
    cov = np.diag([100.0**2, 0.05**2])
    shallow = Hole(np.array([500.0, 0.5]), cov, 0.1, 1, False)
    deep = Hole(np.array([1500.0, 0.5]), cov, 0.95, 2, False)
    no_trials = ViewTrials(points=np.empty((0, 2)), outcomes=np.empty(0, bool))
    view.show_state(None, [shallow, deep], no_trials, None, None)
    drawn = [not item.path().isEmpty() for item in view.hole_items]
    assert drawn == [True, False, False, True]  # the shallowest and the deepest class
    colours = [item.pen().color().name() for item in view.hole_items]
    assert len(set(colours)) == len(colours)  # depth reads as colour
    assert view.adapt_item.path().isEmpty()
    legend = view.legend

    def entries() -> list[tuple[str, float, float]]:
        return [(label.text, label.pos().x(), label.pos().y()) for _, label in legend.items]

    before = entries()
    assert any("wear" in text for text, _, _ in before)
    surprise = Hole(np.array([1000.0, 0.5]), cov, 0.5, 3, True)
    view.show_state(None, [shallow, deep, surprise], no_trials, None, None)
    assert not view.adapt_item.path().isEmpty()
    # The same legend, its entries where they were (issue 25: it rearranged mid-run).
    assert view.legend is legend and legend.isVisible()
    assert entries() == before


def test_the_2d_map_leaves_a_margin_so_points_on_the_box_edge_show_whole(qtbot):
    view = DensityView()
    qtbot.addWidget(view)
    fg = table1_fitness(2)
    bounds = [(0.0, 2000.0), (0.0, 1.0)]
    view.configure(("delay_ms", "speed"), bounds, fg)
    (x_lo, x_hi), (y_lo, y_hi) = view.plot.vb.viewRange()
    assert x_lo < 0.0 and x_hi > 2000.0
    assert y_lo < -0.02 and y_hi > 1.02  # a marker's radius at the fastest launch


def _many_holes(n: int = 400) -> MultiDonut:
    fg = table1_fitness(2)
    md = MultiDonut([(0.0, 2000.0), (0.0, 1.0)], fitness=fg, seed=4)
    rng = np.random.default_rng(4)
    md.tell(fg.mean, True)
    for i in range(n):
        # Far failures (deep and wide) and surprise failures inside the success region.
        x = rng.uniform([0, 0], [2000, 1]) if i % 2 else fg.mean + fg.sd * rng.uniform(-1, 1, 2)
        md.tell(x, False)
    return md


def _sides(path) -> int:
    """Straight sides drawn (an outline is a polygon; the dashed ones leave every other out)."""
    return sum(1 for i in range(path.elementCount()) if path.elementAt(i).isLineTo())


def test_a_hole_table_is_drawn_as_its_holes_are_and_outlines_only_the_newest(qtbot):
    from robota_gui.gui.density_view import (
        _ELLIPSE_SEGMENTS,
        MAX_HOLE_OUTLINES,
        N_DEPTH_CLASSES,
    )

    md = _many_holes()
    table = md.hole_table
    holes = md.holes
    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], md.fitness)
    no_trials = ViewTrials(points=np.empty((0, 2)), outcomes=np.empty(0, bool))
    drawn = {}
    for name, given in (("table", table), ("objects", list(holes))):
        view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], md.fitness)
        view.show_state(None, given, no_trials, None, None)
        drawn[name] = (
            [item.path().boundingRect() for item in (*view.hole_items, view.adapt_item)],
            [_sides(item.path()) for item in (*view.hole_items, view.adapt_item)],
            np.column_stack(view.hole_centres.getData()),
        )
    assert drawn["table"][0] == drawn["objects"][0]
    assert drawn["table"][1] == drawn["objects"][1]
    np.testing.assert_array_equal(drawn["table"][2], drawn["objects"][2])
    # Every centre marked, in order; one outline per newest hole, in its depth class.
    np.testing.assert_array_equal(drawn["table"][2], [h.centre for h in holes])
    newest = holes[-MAX_HOLE_OUTLINES:]
    expected = [0] * (N_DEPTH_CLASSES + 1)
    for h in newest:
        k = N_DEPTH_CLASSES if h.is_adaptation else min(int(h.height * 4), N_DEPTH_CLASSES - 1)
        expected[k] += 1
    sides = [n * _ELLIPSE_SEGMENTS for n in expected]
    sides[N_DEPTH_CLASSES] //= 2  # the adaptation holes' outlines are dashed
    assert drawn["table"][1] == sides
    assert expected[N_DEPTH_CLASSES] > 0 and sum(expected[:N_DEPTH_CLASSES]) > 0
    # An outline spans ±1 SD around its hole.
    h = holes[-1]
    sd = np.sqrt(np.diag(h.covariance))
    k = N_DEPTH_CLASSES if h.is_adaptation else min(int(h.height * 4), N_DEPTH_CLASSES - 1)
    box = drawn["table"][0][k]
    assert box.left() <= h.centre[0] - 0.99 * sd[0] and box.right() >= h.centre[0] + 0.99 * sd[0]


def test_markers_are_painted_where_the_trials_are(qtbot, tmp_path):
    from PySide6.QtCore import QPointF

    md = _many_holes(60)
    view = DensityView()
    qtbot.addWidget(view)
    view.resize(900, 600)
    view.show()
    qtbot.waitExposed(view)
    view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], md.fitness)
    trials = ViewTrials(points=md.told_points, outcomes=md.told_successes)
    # No map behind them: what is not black is a marker.
    view.show_state(None, md.hole_table, trials, None, None)
    xs, _ = view.failures.getData()
    assert len(xs) == md.n_trials - 1 and len(view.successes.getData()[0]) == 1
    qtbot.waitUntil(lambda: view.plot.vb.viewRange()[0][0] < 0.0, timeout=3000)
    image = view.grab().toImage()
    image.save(str(tmp_path / "markers.png"))

    def colour_at(x: float, y: float):
        scene = view.plot.vb.mapViewToScene(QPointF(x, y))
        pos = view.plot_widget.mapFromScene(scene)
        pos = view.plot_widget.mapTo(view, pos)
        return image.pixelColor(pos.x(), pos.y())

    # The success's ring is green; a failure's cross is red (drawn over its hole's marker).
    ok = md.told_successes
    success = md.told_points[ok][0]
    ring = colour_at(success[0] + 4.0 * view.plot.vb.viewPixelSize()[0], success[1])
    assert ring.green() > 120 and ring.red() < 120, ring.name()
    failure = md.told_points[~ok][-1]
    mark = colour_at(*failure)
    assert mark.red() > 150 and mark.green() < 120, mark.name()


def test_the_map_lies_on_its_cells_when_they_move_with_the_wear(qtbot):
    from robota_gui.learning import MultiDonutOptions

    fg = table1_fitness(2)
    md = MultiDonut([(0.0, 2000.0), (0.0, 1.0)], fitness=fg, seed=1,
                    options=MultiDonutOptions(track_wear=0.25))  # fmt: skip
    md.tell(fg.mean, True)
    for dx in (0.0, 60.0, 120.0, 40.0):
        md.tell(fg.mean + np.array([dx, 0.0]), dx == 0.0, wearing=True)
    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], fg)
    grid = DensityGrid(md, (0.0, 2000.0), (0.0, 1.0), shape=(50, 40))
    cell = 2000.0 / 50
    moved = grid.x_centres[0] - 0.5 * cell
    assert moved != 0.0  # the frame moved the cells
    no_trials = ViewTrials(points=np.empty((0, 2)), outcomes=np.empty(0, bool))
    view.show_state(grid, md.hole_table, no_trials, None, None)
    rect = view.image.mapRectToParent(view.image.boundingRect())
    assert rect.left() == pytest.approx(moved, abs=1e-6)
    assert rect.width() == pytest.approx(2000.0, rel=1e-9)
    assert rect.top() == pytest.approx(0.0, abs=1e-9) and rect.height() == pytest.approx(1.0)


def test_thousands_of_markers_are_added_to_their_drawing_not_drawn_again(qtbot):
    import pyqtgraph as pg

    from robota_gui.gui.density_view import MarkerLayer

    rng = np.random.default_rng(3)
    n = MarkerLayer.CACHE_MIN_POINTS + 1000
    x, y = rng.random((2, n))
    style = ("x", 7.0, pg.mkPen("r", width=1), pg.mkBrush("r"))

    def plot_with(layer: MarkerLayer) -> pg.PlotWidget:
        plot = pg.PlotWidget()
        qtbot.addWidget(plot)
        plot.resize(500, 400)
        plot.addItem(layer)
        plot.setXRange(0, 1, padding=0.05)
        plot.setYRange(0, 1, padding=0.05)
        return plot

    live = MarkerLayer([style])
    plot = plot_with(live)
    live.set_points(x[: n - 500], y[: n - 500])
    before = plot.grab().toImage()
    drawing = live._cache
    assert drawing is not None and live._cached == n - 500
    live.set_points(x, y)  # 500 more at the end: drawn into the same pixmap
    after = plot.grab().toImage()
    assert live._cache is drawing and live._cached == n
    fresh = MarkerLayer([style])
    reference = plot_with(fresh)
    fresh.set_points(x, y)
    assert after == reference.grab().toImage()
    assert after != before
    # Any other change draws them anew: the moved markers, none left where they were.
    live.set_points(x * 0.5, y)
    fresh.set_points(x * 0.5, y)
    assert live._cache is None
    assert plot.grab().toImage() == reference.grab().toImage()


def test_a_marker_layer_paints_its_markers_where_its_transform_puts_them(qtbot):
    import pyqtgraph as pg
    from PySide6.QtGui import QImage, QPainter, QTransform

    from robota_gui.gui.density_view import MarkerLayer

    dot = MarkerLayer([("o", 8.0, pg.mkPen(None), pg.mkBrush("#ff0000"))])
    dot.set_points(np.array([0.25, 0.75]), np.array([0.5, 0.5]))
    image = QImage(100, 100, QImage.Format.Format_ARGB32_Premultiplied)
    image.fill(0)
    painter = QPainter(image)
    painter.setTransform(QTransform.fromScale(100.0, 100.0))  # data 0..1 to pixels 0..100
    dot.paint(painter, None, None)
    painter.end()
    assert image.pixelColor(25, 50).red() == 255 and image.pixelColor(75, 50).red() == 255
    assert image.pixelColor(50, 50).alpha() == 0  # nothing between the two markers


def _wearing_learner(dim: int) -> MultiDonut:
    """A learner that adapts to wear, told robot outcomes of a region moving to later ΔT."""
    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS
    from robota_gui.learning import MultiDonutOptions

    fg = table1_fitness(dim)
    bounds = [(0.0, 2000.0), (0.0, 1.0)][:dim]
    md = MultiDonut(bounds, fitness=fg, seed=5, options=MultiDonutOptions(**ADAPT_TO_WEAR_OPTIONS))
    x = np.array(fg.mean, dtype=float)
    for k in range(30):
        hit = k % 3 != 2
        md.tell(x, hit, wearing=True)
        x = x.copy()
        x[0] += 40.0 if hit else -10.0  # the hits go on later and later
    return md


def _frame(md: MultiDonut, shape: int = 64):
    """The density thread's frame of ``md`` (made by a real `DensityWorker`)."""
    from robota_gui.gui.density_worker import DensityWorker

    bounds = [(0.0, 2000.0), (0.0, 1.0)][: md.dim]
    worker = DensityWorker(md, lambda m: DensityGrid(m, *bounds, shape=shape))
    try:
        assert worker.wait_idle(30.0)
        deadline = time.monotonic() + 30.0
        while worker.latest() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        frame = worker.latest()
    finally:
        worker.stop()
    assert frame is not None
    return frame


def test_an_adapted_runs_2d_map_shows_structure_by_rank(qtbot):
    # After a run that adapts to wear nearly all the density is in a few cells: relative to
    # its peak the map was dark all over (issue 25). By rank it spans the whole colour bar.
    md = _wearing_learner(2)
    frame = _frame(md)
    inside = np.isfinite(frame.values)
    assert np.percentile(frame.relative_linear[inside], 99) < 0.05  # the old map: dark
    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], md.fitness)
    trials = ViewTrials(points=md.told_points, outcomes=md.told_successes)
    view.show_state(frame, frame.holes, trials, None, None)
    shown = view.shown_values[inside]
    assert view.map_scale == "rank" and "rank" in view.colour_bar.axis.labelText
    assert np.percentile(shown, 10) < 0.2 and np.percentile(shown, 90) > 0.8
    # Ordered as the density is: the densest cell has the top rank.
    assert shown[np.argmax(frame.values[inside])] == pytest.approx(1.0)
    view.set_rank_scale(False)  # the density over its peak, as before
    view.show_state(frame, frame.holes, trials, None, None)
    np.testing.assert_array_equal(view.shown_values, frame.relative_linear)


def test_density_rank_orders_cells_and_shares_ties():
    from robota_gui.gui.density_worker import density_rank

    values = np.array([[0.0, -np.inf, 5.0], [5.0, -2.0, 1.0]])
    rank = density_rank(values)
    finite = np.isfinite(values)
    assert rank[~finite].tolist() == [0.0]
    # Five cells in the box: -2 lowest, then 0, 1, and the two 5s sharing the top ranks.
    assert rank[1, 1] == 0.0 and rank[0, 0] == 0.25 and rank[1, 2] == 0.5
    assert rank[0, 2] == rank[1, 0] == 0.875


def test_hole_outlines_are_clipped_to_the_box(qtbot):
    view = DensityView()
    qtbot.addWidget(view)
    bounds = [(0.0, 2000.0), (0.0, 1.0)]
    view.configure(("delay_ms", "speed"), bounds, table1_fitness(2))
    from robota_gui.learning import Hole

    wide = Hole(np.array([1950.0, 0.1]), np.diag([400.0**2, 0.3**2]), 0.9, 1, False)
    no_trials = ViewTrials(points=np.empty((0, 2)), outcomes=np.empty(0, bool))
    view.show_state(None, [wide], no_trials, None, None)
    drawn = view.hole_items[-1]
    assert drawn.path().boundingRect().right() > 2000.0  # the outline runs past the box...
    clip = drawn.parentItem()
    flag = clip.flags() & clip.GraphicsItemFlag.ItemClipsChildrenToShape
    assert clip is view.box_clip and flag  # ...and is painted only inside it (issue 25)
    assert clip.rect() == view._rect == clip.shape().boundingRect()
    assert view.adapt_item.parentItem() is clip and view.fg_outline.parentItem() is clip
    assert clip.scene() is view.plot.scene()


def test_successes_have_a_dark_ring_under_them_on_any_map(qtbot):
    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], table1_fitness(2))
    view.set_hole_map(True)
    pts = np.array([[1200.0, 0.9], [1300.0, 0.9], [400.0, 0.2]])
    trials = ViewTrials(points=pts, outcomes=np.array([True, True, False]))
    view.show_state(None, [], trials, None, None)
    hx, hy = view.success_halo.getData()
    sx, sy = view.successes.getData()
    np.testing.assert_array_equal(hx, sx)
    np.testing.assert_array_equal(hy, sy)
    items = view.plot.vb.addedItems
    # Under the green rings, over every hole's outline and centre marker.
    assert items.index(view.box_clip) < items.index(view.hole_centres)
    assert items.index(view.hole_centres) < items.index(view.success_halo)
    assert items.index(view.success_halo) < items.index(view.successes)


def test_the_1d_axis_says_why_holes_sit_right_of_their_failures(qtbot):
    # With adapt to wear the holes move with the wear tracker's estimate, so in 1-D they sat
    # right of their failures with no word of why (issue 25).
    md = _wearing_learner(1)
    frame = _frame(md, shape=200)
    assert frame.wear_moved is not None and frame.wear_moved > 50.0
    holes = md.hole_table
    failures = md.told_points[~md.told_successes, 0]
    assert np.all(holes.centres[:, 0] > failures)  # moved on from where they failed
    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms",), [(0.0, 2000.0)], md.fitness)
    trials = ViewTrials(points=md.told_points, outcomes=md.told_successes)
    view.show_state(frame, frame.holes, trials, None, None)
    words = f"holes moved with the wear (up to {frame.wear_moved:+.0f} ms)"
    assert words in view.wear_words
    assert words in view.plot.getAxis("bottom").labelText
    assert "wear tracker" in view.plot_widget.toolTip()
    still = _frame(MultiDonut([(0.0, 2000.0)], fitness=md.fitness, seed=5), shape=200)
    view.show_state(still, still.holes, trials, None, None)
    assert view.wear_words == "" and view.plot.getAxis("bottom").labelText == "ΔT (ms)"


def test_a_new_hole_rebuilds_only_the_outlines_of_its_own_classes(qtbot, monkeypatch):
    import robota_gui.gui.density_view as density_view
    from robota_gui.learning import Hole

    view = DensityView()
    qtbot.addWidget(view)
    view.configure(("delay_ms", "speed"), [(0.0, 2000.0), (0.0, 1.0)], table1_fitness(2))
    cov = np.diag([100.0**2, 0.05**2])
    holes = [Hole(np.array([100.0 * k, 0.5]), cov, (k % 4) / 4 + 0.1, k, False) for k in range(8)]
    no_trials = ViewTrials(points=np.empty((0, 2)), outcomes=np.empty(0, bool))
    view.show_state(None, holes, no_trials, None, None)
    before = [item.path() for item in view.hole_items]
    built = []
    real = density_view._ellipses_path
    monkeypatch.setattr(
        density_view, "_ellipses_path", lambda *a, **k: built.append(1) or real(*a, **k)
    )
    deep = Hole(np.array([1700.0, 0.5]), cov, 0.95, 8, False)
    view.show_state(None, [*holes, deep], no_trials, None, None)
    assert len(built) == 1  # the deepest class only
    after = [item.path() for item in view.hole_items]
    assert after[:3] == before[:3] and after[3] != before[3]
    assert after[3].elementCount() > before[3].elementCount()
