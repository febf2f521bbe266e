"""`DensityView`: the 1-D curve's fill follows the scale; the legend stays off the data."""

from __future__ import annotations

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
    assert "adaptation hole (section IV)" in labels_1d and "success" in labels_2d
