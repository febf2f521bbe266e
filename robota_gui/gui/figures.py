"""Figures of the experiments and the Data tab drawn with pyqtgraph, shown in a widget or
rendered offscreen to PNG / SVG (`render_figure`, `export_plot`)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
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


#: The narrowest slot a group gets (pixels): `groups_min_width` keeps the tick labels apart.
GROUP_SLOT_PX = 44


def _group_parts(label: str) -> tuple[str, str]:
    """("1D H", "MD-adapt") from "1D H MD-adapt": the run's prefix and the group's own name."""
    prefix, _, name = label.rpartition(" ")
    return prefix, name


def tick_text(name: str) -> str:
    """A group's tick label: split after each hyphen ("MD-" over "adapt"), so a dozen groups'
    labels stay apart in a narrow figure."""
    return name.replace("-", "-\n")


def groups_min_width(spec: FigureSpec) -> int:
    """The width at which no two of `spec`'s tick labels touch (plus the left axis)."""
    return 90 + GROUP_SLOT_PX * max(len(spec.groups), 1)


def draw_groups(plot: pg.PlotWidget, spec: FigureSpec) -> None:
    """Each group's values as jittered points with the mean ± SD as a bar. Groups that share
    a prefix ("1D H") are named once above their run, each tick only by its own name; the
    bars of counts (never negative) stop at 0."""
    plot.clear()
    rng = np.random.default_rng(0)  # fixed jitter: the same figure every time
    ticks = []
    finite = [np.asarray(v, dtype=float) for _, v in spec.groups]
    finite = [v[np.isfinite(v)] for v in finite]
    everything = np.concatenate(finite) if finite else np.zeros(0)
    floor = 0.0 if everything.size == 0 or everything.min() >= 0 else -np.inf
    # A rate (0..1) never passes 1 either.
    is_rate = "rate" in spec.y_label and (everything.size == 0 or everything.max() <= 1.0)
    ceiling = 1.0 if is_rate else np.inf
    high = 0.0
    for i, ((label, _), vals) in enumerate(zip(spec.groups, finite, strict=True)):
        ticks.append((i, tick_text(_group_parts(label)[1])))
        if vals.size == 0:
            continue
        x = i + rng.uniform(-0.18, 0.18, vals.size)
        plot.addItem(pg.ScatterPlotItem(x, vals, size=6, brush=pg.mkBrush(*POINT_COLOUR), pen=None))
        mean = float(vals.mean())
        sd = float(vals.std(ddof=1)) if vals.size > 1 else 0.0
        # Mean ± SD, cut at 0 for counts ("-0.4 trials" is no value a run can have) and at 1
        # for rates.
        below, above = min(sd, mean - floor), min(sd, ceiling - mean)
        plot.addItem(
            pg.ErrorBarItem(
                x=np.array([i]), y=np.array([mean]), top=np.array([above]),
                bottom=np.array([below]), beam=0.3, pen=pg.mkPen(0, 0, 0, width=2),
            )
        )  # fmt: skip
        plot.addItem(
            pg.ScatterPlotItem([i], [mean], size=11, symbol="d", brush=pg.mkBrush(0, 0, 0))
        )
        high = max(high, mean + above, float(vals.max()))
    low = 0.0 if np.isfinite(floor) else float(min(everything.min(), 0.0))
    span = max(high - low, 1.0 if not is_rate else 0.2)
    top = high + 0.16 * span  # room for the run names above the bars
    _draw_runs(plot, spec, top - 0.02 * span)
    bottom = plot.getAxis("bottom")
    bottom.setTicks([ticks])
    # A label may reach past the axis' end by this much (the last one was hidden as "cut").
    bottom.setStyle(hideOverlappingLabels=GROUP_SLOT_PX // 2)
    # Room for the two-line tick labels and the two-line legend under them.
    bottom.setHeight(88)
    plot.setLabel("left", spec.y_label)
    parts = STRATEGY_LEGEND.split(" · ")
    half = (len(parts) + 1) // 2
    plot.setLabel("bottom", " · ".join(parts[:half]) + "<br>" + " · ".join(parts[half:]))
    plot.setTitle(spec.title, color="k")
    plot.setXRange(-0.6, max(len(spec.groups) - 0.4, 0.6), padding=0)
    plot.setYRange(low - 0.04 * span, top, padding=0)


def _draw_runs(plot: pg.PlotWidget, spec: FigureSpec, y: float) -> None:
    """The shared prefix of each run of groups ("1D H") above the run, and a faint line
    between runs."""
    prefixes = [_group_parts(label)[0] for label, _ in spec.groups]
    start = 0
    for i in range(1, len(prefixes) + 1):
        if i < len(prefixes) and prefixes[i] == prefixes[start]:
            continue
        if prefixes[start]:
            text = pg.TextItem(prefixes[start], color=(40, 40, 40), anchor=(0.5, 0))
            text.setPos((start + i - 1) / 2, y)
            plot.addItem(text)
        if i < len(prefixes):
            dashed = pg.mkPen(180, 180, 180, style=Qt.PenStyle.DashLine)
            plot.addItem(pg.InfiniteLine(i - 0.5, angle=90, pen=dashed))
        start = i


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
    width = max(800, groups_min_width(spec)) if spec.kind == "groups" else 900
    height = max(320, 34 * len(spec.rows) + 120) if spec.kind == "outcomes" else 480
    plot = pg.PlotWidget()
    plot.resize(width, height)
    figure_widget(spec, plot)
    # Lay the widget out before exporting (axis widths and the title need a laid-out scene),
    # but never on the screen: shown bare, this parentless widget was a top-level window
    # painted over the desktop, outside the app's window, while the results were drawn.
    plot.setAttribute(Qt.WidgetAttribute.WA_DontShowOnScreen, True)
    plot.show()
    QApplication.processEvents()
    try:
        return export_plot(plot, path, width)
    finally:
        plot.hide()
        plot.deleteLater()


def render_all(specs, out_dir: str | Path) -> list[Path]:
    return [render_figure(s, Path(out_dir) / f"{s.name}.png") for s in specs]
