"""`DensityView` in 1-D: the filled density curve's baseline follows the scale."""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.gui.density_view import LOG_LEVELS, DensityView, ViewTrials
from robota_gui.learning import DensityGrid, MultiDonut, table1_fitness

pytestmark = pytest.mark.gui


def test_the_fill_baseline_follows_the_scale_and_the_range(qtbot):
    view = DensityView()
    qtbot.addWidget(view)
    fg = table1_fitness(1)
    view.configure(("delay_ms",), [(0.0, 2000.0)], fg)
    md = MultiDonut([(0.0, 2000.0)], fitness=fg, seed=1)
    md.tell([300.0], True)
    no_trials = ViewTrials(points=np.empty((0, 1)), outcomes=np.empty(0, bool))

    def baseline(grid: DensityGrid) -> tuple[list[float], list[float]]:
        view.show_state(grid, md.holes, no_trials, None, None)
        xs, ys = view.fill.curves[1].getData()
        return list(xs), list(ys)

    grid = DensityGrid(md, (0.0, 2000.0), shape=100)
    xs, ys = baseline(grid)
    assert ys == [0.0, 0.0] and xs == [grid.x_centres[0], grid.x_centres[-1]]
    view.set_log_scale(True)
    assert baseline(grid)[1] == [LOG_LEVELS[0]] * 2
    view.set_log_scale(False)
    assert baseline(grid)[1] == [0.0, 0.0]
    narrow = DensityGrid(md, (200.0, 800.0), shape=50)
    assert baseline(narrow)[0] == [narrow.x_centres[0], narrow.x_centres[-1]]
