"""Figures of the experiments and the Data tab drawn with pyqtgraph, shown in a widget or
rendered offscreen to PNG / SVG (`render_figure`, `export_plot`)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtGui import QPainter
from PySide6.QtWidgets import QApplication, QWidget

from robota_gui.experiments.runs_summary import STRATEGY_LEGEND, FigureSpec

HIT_COLOUR = (30, 150, 60)
MISS_COLOUR = (200, 50, 40)
NONE_COLOUR = (150, 150, 150)
POINT_COLOUR = (40, 90, 200, 150)


#: A scatter draws at most this many points; beyond, an even subset (pyqtgraph builds every
#: spot on the GUI thread: about 7 µs each, so 400 000 trials froze the Data tab for 3 s).
MAX_SCATTER_POINTS = 20_000


def thin(mask: np.ndarray, limit: int = MAX_SCATTER_POINTS) -> np.ndarray:
    """Indices of the True entries of `mask`, evenly thinned to at most `limit` (in order,
    deterministic: the same data always draws the same points)."""
    idx = np.flatnonzero(mask)
    if idx.size <= limit:
        return idx
    return idx[np.linspace(0, idx.size - 1, limit).round().astype(np.int64)]


def ensure_app() -> QApplication:
    """The running QApplication, or a new offscreen one (headless figure rendering)."""
    app = QApplication.instance()
    if app is None:
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
        app = QApplication([])
    return app  # type: ignore[return-value]


def _white(plot: pg.PlotWidget) -> None:
    plot.setBackground("w")
    for name in ("left", "bottom"):
        axis = plot.getAxis(name)
        axis.setPen(pg.mkPen(60, 60, 60))
        axis.setTextPen(pg.mkPen(30, 30, 30))
    plot.showGrid(x=False, y=True, alpha=0.2)
    # Room above for the title (the exporter clips items that touch the edge).
    plot.getPlotItem().setContentsMargins(10, 14, 16, 10)


def draw_groups(plot: pg.PlotWidget, spec: FigureSpec) -> None:
    """Each group's values as jittered points with the mean ± SD as a bar."""
    plot.clear()
    rng = np.random.default_rng(0)  # fixed jitter: the same figure every time
    ticks = []
    for i, (label, values) in enumerate(spec.groups):
        # Two lines ("H" over "MD-adapt") so a dozen groups' labels do not run together.
        ticks.append((i, label.replace(" ", "\n", 1)))
        vals = np.asarray(values, dtype=float)
        vals = vals[np.isfinite(vals)]
        if vals.size == 0:
            continue
        x = i + rng.uniform(-0.18, 0.18, vals.size)
        plot.addItem(pg.ScatterPlotItem(x, vals, size=6, brush=pg.mkBrush(*POINT_COLOUR), pen=None))
        mean = float(vals.mean())
        sd = float(vals.std(ddof=1)) if vals.size > 1 else 0.0
        plot.addItem(
            pg.ErrorBarItem(
                x=np.array([i]), y=np.array([mean]), height=np.array([2 * sd]), beam=0.3,
                pen=pg.mkPen(0, 0, 0, width=2),
            )
        )  # fmt: skip
        plot.addItem(
            pg.ScatterPlotItem([i], [mean], size=11, symbol="d", brush=pg.mkBrush(0, 0, 0))
        )
    bottom = plot.getAxis("bottom")
    bottom.setTicks([ticks])
    # Room for the two-line tick labels and the two-line legend under them.
    bottom.setHeight(88)
    plot.setLabel("left", spec.y_label)
    parts = STRATEGY_LEGEND.split(" · ")
    half = (len(parts) + 1) // 2
    plot.setLabel("bottom", " · ".join(parts[:half]) + "<br>" + " · ".join(parts[half:]))
    plot.setTitle(spec.title, color="k")
    plot.setXRange(-0.6, max(len(spec.groups) - 0.4, 0.6), padding=0)


def draw_outcomes(plot: pg.PlotWidget, spec: FigureSpec) -> None:
    """Rows of squares, one per trial: green hit, red miss, grey aborted (Figs 3 and 10)."""
    plot.clear()
    xs, ys, brushes = [], [], []
    n_max = 1
    for row, (_, outcomes) in enumerate(spec.rows):
        n_max = max(n_max, len(outcomes))
        for j, o in enumerate(outcomes):
            xs.append(j + 1)
            ys.append(-row)
            colour = HIT_COLOUR if o else (MISS_COLOUR if o is False else NONE_COLOUR)
            brushes.append(pg.mkBrush(*colour))
    if xs:
        plot.addItem(
            pg.ScatterPlotItem(xs, ys, size=18, symbol="s", brush=brushes, pen=pg.mkPen("w"))
        )
    plot.getAxis("left").setTicks([[(-i, label) for i, (label, _) in enumerate(spec.rows)]])
    longest = max((len(label) for label, _ in spec.rows), default=4)
    plot.getAxis("left").setWidth(int(12 + 6.5 * longest))
    plot.getAxis("bottom").setTicks([[(j, str(j)) for j in range(1, n_max + 1)]])
    plot.setLabel("bottom", "trial")
    plot.setTitle(spec.title, color="k")
    plot.setXRange(0.3, n_max + 0.7, padding=0)
    plot.setYRange(-len(spec.rows) + 0.4, 0.6, padding=0)


def figure_widget(spec: FigureSpec, plot: pg.PlotWidget | None = None) -> pg.PlotWidget:
    """Draw `spec` into `plot` (a new PlotWidget if None)."""
    plot = plot or pg.PlotWidget()
    _white(plot)
    if spec.kind == "groups":
        draw_groups(plot, spec)
    elif spec.kind == "outcomes":
        draw_outcomes(plot, spec)
    else:
        raise ValueError(f"unknown figure kind {spec.kind!r}")
    return plot


def export_plot(plot: pg.PlotWidget | pg.PlotItem, path: str | Path, width_px: int = 0) -> Path:
    """Save a plot as PNG or SVG (by the file's suffix)."""
    import pyqtgraph.exporters as exporters

    path = Path(path)
    item = plot.getPlotItem() if isinstance(plot, pg.PlotWidget) else plot
    suffix = path.suffix.lower()
    if suffix == ".svg" and isinstance(plot, pg.PlotWidget):
        # pyqtgraph's SVGExporter fails on some paths (scatter symbols, legends); Qt's own SVG
        # painter draws the widget as it is shown.
        path.parent.mkdir(parents=True, exist_ok=True)
        return _render_svg(plot, path)
    if suffix == ".svg":
        exporter = exporters.SVGExporter(item)
    elif suffix == ".png":
        exporter = exporters.ImageExporter(item)
        if width_px:
            exporter.parameters()["width"] = int(width_px)
    else:
        raise ValueError(f"plots are saved as .png or .svg, not {suffix or 'no suffix'}")
    path.parent.mkdir(parents=True, exist_ok=True)
    exporter.export(str(path))
    return path


def _render_svg(widget: QWidget, path: Path) -> Path:
    from PySide6.QtSvg import QSvgGenerator

    generator = QSvgGenerator()
    generator.setFileName(str(path))
    generator.setSize(widget.size())
    generator.setViewBox(widget.rect())
    generator.setTitle(path.stem)
    painter = QPainter(generator)
    try:
        widget.render(painter)
    finally:
        painter.end()
    return path


def render_figure(spec: FigureSpec, path: str | Path) -> Path:
    """Render `spec` offscreen to `path` (PNG or SVG)."""
    ensure_app()
    width = max(800, 90 * len(spec.groups)) if spec.kind == "groups" else 900
    height = max(320, 34 * len(spec.rows) + 120) if spec.kind == "outcomes" else 480
    plot = pg.PlotWidget()
    plot.resize(width, height)
    figure_widget(spec, plot)
    # Lay the widget out before exporting: axis widths and the title need a laid-out scene.
    plot.show()
    QApplication.processEvents()
    try:
        return export_plot(plot, path, width)
    finally:
        plot.hide()
        plot.deleteLater()


def render_all(specs, out_dir: str | Path) -> list[Path]:
    return [render_figure(s, Path(out_dir) / f"{s.name}.png") for s in specs]
