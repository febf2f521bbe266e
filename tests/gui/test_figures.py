"""The experiments' group figures read well (issue 25, item 7): bars of counts stop at 0, the
tick labels stay apart and the last one is drawn, and a figure rendered to a file is never
shown on the screen as a window of its own."""

from __future__ import annotations

import itertools

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtWidgets import QApplication, QScrollArea

from robota_gui.experiments.runs_summary import FigureSpec
from robota_gui.gui.experiments_tab import figure_page
from robota_gui.gui.figures import figure_widget, groups_min_width, render_figure


def _spec() -> FigureSpec:
    rng = np.random.default_rng(3)
    groups = []
    for dims in ("1D", "2D"):
        for init in ("H", "R"):
            for strategy in ("MD", "MD-adapt", "rand", "rep-last"):
                values = np.clip(rng.normal(2.0, 2.5, 6), 0, None)
                groups.append((f"{dims} {init} {strategy}", tuple(float(v) for v in values)))
    groups[2] = ("1D H rand", (0.0, 0.0, 0.0, 1.0, 3.0))  # mean 0.8, SD 1.3: would dip below 0
    return FigureSpec(
        name="init_measure1", title="Fig 8", kind="groups", y_label="trials", groups=tuple(groups)
    )


def _bars(plot: pg.PlotWidget) -> list[pg.ErrorBarItem]:
    return [i for i in plot.getPlotItem().items if isinstance(i, pg.ErrorBarItem)]


def test_the_bars_of_counts_stop_at_zero(qtbot):
    plot = figure_widget(_spec())
    qtbot.addWidget(plot)
    for bar in _bars(plot):
        y = bar.opts["y"]
        bottom = bar.opts["bottom"] if bar.opts["bottom"] is not None else bar.opts["height"] / 2
        assert float(y[0] - bottom[0]) >= -1e-9
    assert plot.getPlotItem().viewRange()[1][0] > -0.6  # the axis barely shows below 0


def test_the_bars_of_rates_stop_at_one(qtbot):
    spec = FigureSpec(
        name="humans_measure2",
        title="Fig 9",
        kind="groups",
        y_label="success rate",
        groups=(("1D humans", (1.0, 1.0, 0.6)), ("1D MD", (0.2, 0.4, 0.3))),
    )
    plot = figure_widget(spec)
    qtbot.addWidget(plot)
    for bar in _bars(plot):
        assert float(bar.opts["y"][0] + bar.opts["top"][0]) <= 1.0 + 1e-9


def test_the_tick_labels_stay_apart_and_the_last_is_drawn(qtbot):
    spec = _spec()
    page = figure_page(spec)
    qtbot.addWidget(page)
    assert isinstance(page, QScrollArea)
    page.resize(640, 420)  # narrower than the figure needs: it scrolls, labels stay apart
    page.show()
    plot = page.widget()
    assert plot.width() >= groups_min_width(spec)
    qtbot.waitUntil(lambda: plot.getAxis("bottom").width() > 0)
    axis = plot.getAxis("bottom")
    from PySide6.QtGui import QImage, QPainter

    image = QImage(plot.size(), QImage.Format.Format_ARGB32)
    painter = QPainter(image)
    plot.render(painter)
    specs = axis.generateDrawSpecs(painter)
    painter.end()
    texts = specs[2]
    shown = [t for *_, t in texts]
    assert len(shown) == len(spec.groups), shown  # every label drawn, the last one too
    rects = sorted((r for r, *_ in texts), key=lambda r: r.left())
    for a, b in itertools.pairwise(rects):
        assert a.right() <= b.left(), (a, b)  # apart


def test_a_rendered_figure_is_never_shown_on_the_screen(qtbot, tmp_path):
    shown: list[QObject] = []

    class Watch(QObject):
        def eventFilter(self, watched, event) -> bool:
            if (
                event.type() == QEvent.Type.Show
                and getattr(watched, "isWindow", lambda: False)()
                and not watched.testAttribute(Qt.WidgetAttribute.WA_DontShowOnScreen)
            ):
                shown.append(watched)
            return False

    watch = Watch()
    app = QApplication.instance()
    app.installEventFilter(watch)
    try:
        path = render_figure(_spec(), tmp_path / "fig.png")
    finally:
        app.removeEventFilter(watch)
    assert path.exists() and path.stat().st_size > 1000
    assert shown == []
