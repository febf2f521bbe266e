"""`FitnessView`: the 2-D map leaves a margin, so the many hits at the fastest launch show
whole instead of half cut by the plot's edge."""

from __future__ import annotations

import numpy as np
import pytest

from robota_gui.experiments.session_stats import TrialArrays
from robota_gui.gui.fitness_view import FitnessView

pytestmark = pytest.mark.gui


def test_the_2d_map_keeps_hits_at_full_speed_inside_the_view(qtbot):
    rng = np.random.default_rng(5)
    n = 200
    speed = np.clip(rng.normal(0.9, 0.1, n), 0.0, 1.0)
    delay = rng.uniform(0.0, 1500.0, n)
    hit = (np.abs(delay - 400.0) < 250.0) & (speed > 0.75)
    view = FitnessView()
    qtbot.addWidget(view)
    view.set_trials(TrialArrays(speed, delay, np.zeros(n), np.zeros(n), hit))
    assert view.separations[2] is not None
    (x_lo, _), (y_lo, y_hi) = view.plot_2d.getPlotItem().vb.viewRange()
    assert x_lo < 0.0 and y_lo < -0.02 and y_hi > 1.02
