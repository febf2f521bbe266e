"""`FitnessView`: the Fitness Gaussian fitted on the selected hits, in 1-D (ΔT) and 2-D (ΔT, v),
with its threshold and how well it separates hits from misses (Fig 6 of the paper)."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QHBoxLayout, QLabel, QVBoxLayout, QWidget

from robota_gui.experiments.session_stats import (
    Separation,
    StatsError,
    TrialArrays,
    fitness_separation,
)
from robota_gui.gui.figures import thin

HIT = "#1e63c6"
MISS = "#d32f2f"


def _plot(title: str, x_label: str, y_label: str) -> pg.PlotWidget:
    plot = pg.PlotWidget(background="w")
    item = plot.getPlotItem()
    item.setTitle(title, color="k")
    item.setLabel("bottom", x_label)
    item.setLabel("left", y_label)
    item.showGrid(x=True, y=True, alpha=0.2)
    plot.setMinimumSize(200, 200)
    return plot


def separation_text(sep: Separation) -> str:
    return (
        f"{sep.dims}-D: threshold {sep.fitness.threshold:.3f} ({sep.fitness.radius_sd:.2f} SD); "
        f"hits inside {sep.n_true_hit}/{sep.n_true_hit + sep.n_false_miss}, misses inside "
        f"{sep.n_false_hit}/{sep.n_false_hit + sep.n_true_miss}; accuracy {sep.accuracy:.0%}, "
        f"AUC {sep.auc:.2f}"
    )


class FitnessView(QWidget):
    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.plot_1d = _plot("Fitness Gaussian, 1-D (ΔT)", "ΔT (ms)", "fitness")
        self.plot_2d = _plot("Fitness Gaussian, 2-D (ΔT, v)", "ΔT (ms)", "launch speed v")
        self.label_1d = QLabel()
        self.label_2d = QLabel()
        for label in (self.label_1d, self.label_2d):
            label.setWordWrap(True)
        left, right = QVBoxLayout(), QVBoxLayout()
        left.addWidget(self.plot_1d, 1)
        left.addWidget(self.label_1d)
        right.addWidget(self.plot_2d, 1)
        right.addWidget(self.label_2d)
        row = QHBoxLayout(self)
        row.addLayout(left, 1)
        row.addLayout(right, 1)
        self.separations: dict[int, Separation | None] = {1: None, 2: None}

    def set_trials(self, trials: TrialArrays) -> None:
        for dims, plot, label in (
            (1, self.plot_1d, self.label_1d),
            (2, self.plot_2d, self.label_2d),
        ):
            plot.clear()
            try:
                sep = fitness_separation(trials, dims)
            except StatsError as exc:
                self.separations[dims] = None
                label.setText(str(exc))
                continue
            self.separations[dims] = sep
            label.setText(separation_text(sep))
            if dims == 1:
                self._draw_1d(plot, sep, trials)
            else:
                self._draw_2d(plot, sep, trials)

    @staticmethod
    def _draw_1d(plot: pg.PlotWidget, sep: Separation, t: TrialArrays) -> None:
        fg = sep.fitness
        top = max(2000.0, float(t.delay_ms.max()) * 1.05 if t.n else 2000.0)
        xs = np.linspace(0.0, top, 400)
        plot.plot(xs, fg.fitness(xs.reshape(-1, 1)), pen=pg.mkPen("k", width=2))
        plot.addItem(
            pg.InfiniteLine(
                pos=fg.threshold, angle=0, pen=pg.mkPen("#888", style=Qt.PenStyle.DashLine)
            )
        )
        hits, misses = thin(t.is_hit), thin(~t.is_hit)
        plot.addItem(
            pg.ScatterPlotItem(t.delay_ms[hits], np.full(hits.size, 0.04), size=8,
                               brush=pg.mkBrush(HIT), pen=None)
        )  # fmt: skip
        plot.addItem(
            pg.ScatterPlotItem(t.delay_ms[misses], np.full(misses.size, -0.04), size=7,
                               brush=pg.mkBrush(MISS), pen=None, symbol="x")
        )  # fmt: skip
        plot.setYRange(-0.1, 1.05, padding=0)

    @staticmethod
    def _draw_2d(plot: pg.PlotWidget, sep: Separation, t: TrialArrays) -> None:
        fg = sep.fitness
        x_top = max(2000.0, float(t.delay_ms.max()) * 1.05 if t.n else 2000.0)
        gx, gy = np.linspace(0.0, x_top, 160), np.linspace(0.0, 1.0, 120)
        xx, yy = np.meshgrid(gx, gy, indexing="ij")
        values = fg.fitness(np.column_stack([xx.ravel(), yy.ravel()])).reshape(xx.shape)
        image = pg.ImageItem(values)
        image.setColorMap(pg.colormap.get("CET-D1"))
        image.setLevels((0.0, 1.0))
        image.setRect(0.0, 0.0, x_top, 1.0)
        plot.addItem(image)
        # the threshold ellipse: points at radius_sd from the mean along each direction
        ang = np.linspace(0, 2 * np.pi, 200)
        w, v = np.linalg.eigh(fg.cov)
        circle = np.column_stack([np.cos(ang), np.sin(ang)]) * fg.radius_sd
        ellipse = fg.mean + circle @ (v * np.sqrt(w)).T
        plot.plot(ellipse[:, 0], ellipse[:, 1], pen=pg.mkPen("k", width=2))
        hits, misses = thin(t.is_hit), thin(~t.is_hit)
        plot.addItem(
            pg.ScatterPlotItem(t.delay_ms[hits], t.speed[hits], size=8,
                               brush=pg.mkBrush("#2e9d3a"), pen=pg.mkPen("k"))
        )  # fmt: skip
        plot.addItem(
            pg.ScatterPlotItem(t.delay_ms[misses], t.speed[misses], size=6,
                               brush=pg.mkBrush(MISS), pen=None, symbol="x")
        )  # fmt: skip
        # A margin around the map, so the volunteers' many hits at v = 1 show whole.
        plot.setXRange(0.0, x_top, padding=0.015)
        plot.setYRange(0.0, 1.0, padding=0.03)
