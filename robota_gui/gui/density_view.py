"""`DensityView`: the MultiDonut distribution drawn live. 2-D: a heatmap with a colour bar (of
the distribution, or of the holes alone), holes as ellipses (their width) coloured by depth,
trials, the next sample and the Fitness Gaussian's success region; 1-D: the density curve, the
holes' factor as a curve of its own, and the holes on the axis (the paper's Fig 5).

Over 800 lines on purpose: the 1-D and 2-D drawings share their layers, legend and colour
scale; the grid it draws is computed in robota_gui.learning.density_grid.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pyqtgraph as pg
from pyqtgraph import functions as fn
from pyqtgraph.graphicsItems.ScatterPlotItem import Symbols, renderSymbol
from pyqtgraph.Qt.internals import PrimitiveArray
from PySide6.QtCore import QRectF, Qt
from PySide6.QtGui import (
    QBrush,
    QColor,
    QFontMetrics,
    QPainter,
    QPainterPath,
    QPen,
    QPixmap,
    QTransform,
)
from PySide6.QtWidgets import (
    QGraphicsItem,
    QGraphicsPathItem,
    QGraphicsRectItem,
    QGraphicsWidget,
    QVBoxLayout,
    QWidget,
)

from robota_gui.gui.density_worker import (
    HOLE_LEVELS,
    LINEAR_LEVELS,
    LOG_LEVELS,
    RANK_LEVELS,
    DensityFrame,
    density_rank,
    relative_density,
)
from robota_gui.learning import DensityGrid, FitnessGaussian, Hole
from robota_gui.learning.multi_donut import HoleTable

#: Holes are drawn in this many depth classes (one path item each: thousands stay cheap).
N_DEPTH_CLASSES = 4
#: Outlines (ellipses, width bars) for at most this many of the newest holes; every hole's
#: centre is always marked. Hundreds of overlapping full-size ellipses cost more to stroke
#: than the 30 frames per second budget allows and show nothing more.
MAX_HOLE_OUTLINES = 100
#: Segments per drawn ellipse: at the plot's size a 32-gon cannot be told from an ellipse.
_ELLIPSE_SEGMENTS = 32
_FG_NAME = "Fitness Gaussian success"
#: Entries per row of the legend above the plot (7 to 10 entries: two rows whatever is shown).
LEGEND_COLUMNS = 5
#: Hole outlines from shallow (light yellow) to deep (crimson): depth reads as colour, and no
#: class is the orange of the adaptation holes.
_DEPTH_COLOURS = (
    QColor(255, 236, 140),
    QColor(255, 180, 90),
    QColor(240, 90, 80),
    QColor(200, 20, 110),
)
#: The words under the 2-D colour bar, and above the 1-D hole curve.
HOLE_MAP_LABEL = "holes alone: Π(1 − h·e)"

_SUCCESS = QColor(40, 200, 80)
_FAILURE = QColor(230, 60, 50)
_ADAPT = QColor(190, 130, 255)
_NEXT = QColor(255, 255, 255)
_LAST = QColor(0, 220, 255)


@dataclass(frozen=True)
class ViewTrials:
    """Points to mark: (n, d) arrays in user units and outcomes (True hit, False miss)."""

    points: np.ndarray
    outcomes: np.ndarray


class _PlotWidget(pg.GraphicsLayoutWidget):
    """The plot canvas; tells its `DensityView` when a frame is painted."""

    def __init__(self, view: DensityView) -> None:
        super().__init__()
        self._view = view

    def paintEvent(self, event) -> None:  # Qt override
        try:
            super().paintEvent(event)
        finally:
            callback = self._view.on_painted
            if callback is not None:
                # An exception escaping paintEvent crashes PySide6.
                with contextlib.suppress(Exception):
                    callback()


class DensityView(QWidget):
    """Draws a `DensityGrid` and the learner's holes; call `show_state` on the GUI thread."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.log_scale = False
        #: 2-D: the map coloured by `density_rank` (the default: it shows structure however
        #: concentrated the distribution is); off, by the density relative to its peak.
        self.is_rank_scale = True
        #: 2-D: the map shows the holes alone (their factor) instead of the distribution.
        self.is_hole_map = False
        self._dim = 0
        self._names: tuple[str, ...] = ()
        self._bounds: tuple[tuple[float, float], ...] = ()
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        #: Called (no arguments) each time the plot has been painted.
        self.on_painted: Callable[[], None] | None = None
        self.plot_widget = _PlotWidget(self)
        self.plot_widget.setBackground("k")
        layout.addWidget(self.plot_widget)
        # The legend has a row of its own above the plot: laid over it, it hid the very corner
        # the learner moves to when the robot wears (later strikes, to the right).
        # One legend per dimension, both in that row: a new run shows one and hides the other
        # (filling a legend anew, with the learner running, took 15 ms of a frame).
        self._legend_row = QGraphicsWidget()
        self.plot_widget.addItem(self._legend_row, row=0, col=0, colspan=2)
        # The entry for the holes for wear is there from the start: added when the first such
        # hole appeared, it rearranged the legend mid-run (issue 25).
        self._legends = {
            dim: pg.LegendItem(labelTextSize="8pt", colCount=LEGEND_COLUMNS) for dim in (1, 2)
        }
        for legend in self._legends.values():
            legend.setParentItem(self._legend_row)
        self.legend = self._legends[1]
        self.plot: pg.PlotItem = self.plot_widget.addPlot(row=1, col=0)
        self.plot.setMenuEnabled(False)
        # The axes (with the 1-D grid lines across the plot) change only when the range or a
        # label does: cached, each frame blits them instead of replaying every tick and line.
        for name in ("left", "bottom", "top", "right"):
            self.plot.getAxis(name).setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)
        # Axes of one size whatever the run: sized to their tick text, an axis grew when a run
        # started (a "-0.2" tick, a label) and the whole plot was laid out again in that frame.
        tick_width = QFontMetrics(self.font()).horizontalAdvance("-0.25") + 4
        self.plot.getAxis("left").setStyle(autoExpandTextSpace=False, tickTextWidth=tick_width)
        self.plot.getAxis("bottom").setStyle(autoExpandTextSpace=False)
        self.plot.setLabel("left", " ")  # the labels' room is kept from the start
        self.plot.setLabel("bottom", " ")
        self.cmap = pg.colormap.get("viridis")
        #: The colour map as a table, for frames coloured on the density thread.
        self.lut = self.cmap.getLookupTable(nPts=256, alpha=True)
        self.image = pg.ImageItem(axisOrder="col-major")
        self.image.setColorMap(self.cmap)
        # The holes alone get a map of their own (dark = carved out), so the two maps are never
        # taken for one another.
        self.hole_cmap = pg.colormap.get("inferno")
        self.hole_lut = self.hole_cmap.getLookupTable(nPts=256, alpha=True)
        self.colour_bar = pg.ColorBarItem(
            values=LINEAR_LEVELS, colorMap=self.cmap, interactive=False
        )
        self._bar_cmap = self.cmap
        # Filled down to the scale's floor by the curve itself: its fill path comes with the
        # curve's, where a separate fill item rebuilt a path from two curves in every frame.
        self.curve = pg.PlotDataItem(
            pen=pg.mkPen(QColor(120, 200, 255), width=2),
            fillLevel=LINEAR_LEVELS[0],
            brush=QColor(120, 200, 255, 50),
        )
        self._curve_proxy = pg.PlotDataItem(pen=pg.mkPen(QColor(120, 200, 255), width=2))
        self.hole_curve = pg.PlotDataItem(
            pen=pg.mkPen(_DEPTH_COLOURS[2], width=1.5, style=Qt.PenStyle.DashLine)
        )
        self.region = pg.LinearRegionItem(
            movable=False, brush=QColor(255, 255, 255, 28), pen=pg.mkPen(None)
        )
        self._region_proxy = pg.PlotDataItem(pen=pg.mkPen(QColor(255, 255, 255, 90), width=8))
        self._next_proxy = pg.PlotDataItem(pen=pg.mkPen(_NEXT, width=1.5))
        self._last_proxy = pg.PlotDataItem(
            pen=pg.mkPen(_LAST, width=1.5, style=Qt.PenStyle.DotLine)
        )
        self._adapt_proxy = pg.PlotDataItem(pen=pg.mkPen(_ADAPT, width=1.5))
        self._fg_proxy = pg.PlotDataItem(
            pen=_cosmetic(QColor(255, 255, 255, 200), 1.5, Qt.PenStyle.DashLine)
        )
        self.fg_outline = QGraphicsPathItem()
        self.fg_outline.setPen(_cosmetic(QColor(255, 255, 255, 200), 1.5, Qt.PenStyle.DashLine))
        # It does not change during a run: cached, a paint blits it (a dashed stroke is slow).
        self.fg_outline.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)
        self.hole_items = [QGraphicsPathItem() for _ in range(N_DEPTH_CLASSES)]
        self.adapt_item = QGraphicsPathItem()
        # Outlines are clipped to the learner's box: a wide hole near an edge was drawn out
        # over the margin and the axes (issue 25). A clip of a rectangle costs nothing per paint.
        self.box_clip = QGraphicsRectItem()
        self.box_clip.setPen(QPen(Qt.PenStyle.NoPen))
        self.box_clip.setFlag(QGraphicsItem.GraphicsItemFlag.ItemClipsChildrenToShape)
        for item in (self.fg_outline, *self.hole_items, self.adapt_item):
            item.setParentItem(self.box_clip)
        # Dashed by its path (every other side of each polygon), drawn with a solid pen: Qt's
        # dashed strokes of a hundred ellipses took 4 ms of every paint.
        self.adapt_item.setPen(_cosmetic(_ADAPT, 1.5))
        for item, colour in zip(self.hole_items, _DEPTH_COLOURS, strict=True):
            # One-pixel pens: wide strokes of big ellipses are slow.
            item.setPen(_cosmetic(colour, 1.0))
        # Legend stand-ins for the shallowest and deepest outlines.
        self._shallow_proxy = pg.PlotDataItem(pen=pg.mkPen(_DEPTH_COLOURS[0], width=2))
        self._deep_proxy = pg.PlotDataItem(pen=pg.mkPen(_DEPTH_COLOURS[-1], width=2))
        self._depth_brushes = [pg.mkBrush(c) for c in _DEPTH_COLOURS]
        self._adapt_brush = pg.mkBrush(_ADAPT)
        # Markers at every hole and trial: thousands of them, set in every frame that adds one,
        # so they are `MarkerLayer`s (numpy arrays, one draw call per style); the legend
        # shows scatter items of the same style.
        no_pen = pg.mkPen(None)
        self.hole_centres = MarkerLayer(
            [("o", 6.0, no_pen, brush) for brush in (*self._depth_brushes, self._adapt_brush)]
        )
        success_style = ("o", 9.0, pg.mkPen(_SUCCESS, width=1.5), pg.mkBrush(None))
        failure_style = ("x", 7.0, pg.mkPen(_FAILURE, width=1), pg.mkBrush(_FAILURE))
        self.successes = MarkerLayer([success_style])
        # A dark ring under each success: on the holes' map the successes sit where the holes
        # for wear carve deepest (dark), and their green ring alone was lost there (issue 25).
        self.success_halo = MarkerLayer(
            [("o", 9.0, pg.mkPen(QColor(0, 0, 0, 210), width=4.5), pg.mkBrush(None))]
        )
        self.failures = MarkerLayer([failure_style])
        self._success_proxy, self._failure_proxy = (
            pg.ScatterPlotItem(symbol=symbol, size=size, pen=pen, brush=brush)
            for symbol, size, pen, brush in (success_style, failure_style)
        )
        # The next and last points are single markers: plain Qt path items (drawn without a
        # call into Python, unlike a scatter item), kept at their pixel size. The scatter items
        # only stand for them in the legend.
        self._next_sample = pg.ScatterPlotItem(
            size=18, symbol="star", pen=pg.mkPen("k", width=1), brush=pg.mkBrush(_NEXT)
        )
        self._last_sample = pg.ScatterPlotItem(
            size=16, symbol="o", pen=pg.mkPen(_LAST, width=2.5), brush=pg.mkBrush(None)
        )
        self.next_marker = _pixel_marker("star", 18, _cosmetic(QColor("black"), 1.0), _NEXT)
        self.last_marker = _pixel_marker("o", 16, _cosmetic(_LAST, 2.5), None)
        self.next_line = pg.InfiniteLine(angle=90, pen=pg.mkPen(_NEXT, width=1.5))
        self.last_line = pg.InfiniteLine(
            angle=90, pen=pg.mkPen(_LAST, width=1.5, style=Qt.PenStyle.DotLine)
        )
        for dim in self._legends:
            self._fill_legend(dim)
        self._legend_columns = 0
        self._fit_legend(LEGEND_COLUMNS)
        self._show_legend(1)  # the tab opens on 1-D
        self.n_redraws = 0
        self.shown_values: np.ndarray | None = None
        self._generation = 0  # bumped by configure(): cached keys below go stale
        self._hole_key: tuple | None = None
        self._hole_curve_data: np.ndarray | None = None
        self._marker_key: tuple | None = None
        #: Per outline class, what its path was built from (see `_draw_holes`).
        self._class_shapes: list[tuple | None] = [None] * (N_DEPTH_CLASSES + 1)
        self._wear_words = ""

    # ------------------------------------------------------------------ set-up
    def configure(
        self,
        names: Sequence[str],
        bounds: Sequence[tuple[float, float]],
        fitness: FitnessGaussian | None,
        view_axes: tuple[int, ...] = (0, 1),
    ) -> None:
        """Lay out for a learner over ``names`` (1-D curve, or a 2-D map of ``view_axes``)."""
        self._generation += 1
        self._hole_curve_data = None
        self.plot.clear()
        two_d = len(names) > 1
        # The colour bar stays in its place from one 2-D run to the next: taken out and put
        # back (and its map set anew), it cost about 20 of the 32 ms a configure took on the
        # GUI thread, in the same event as the press of "run".
        if self.colour_bar.scene() is not None and not two_d:
            self.plot_widget.removeItem(self.colour_bar)
        self._names = tuple(names)
        self._bounds = tuple((float(a), float(b)) for a, b in bounds)
        self._axes = view_axes if len(names) > 1 else (0,)
        self._dim = 1 if len(names) == 1 else 2
        # Grid lines only over the curve: over the heatmap they add little, and the axes that
        # draw them would be repainted with every new image.
        self.plot.showGrid(x=self._dim == 1, y=self._dim == 1, alpha=0.15)
        ax = self._axes
        self.plot.setLabel("bottom", _label(self._names[ax[0]]))
        x_lo, x_hi = self._bounds[ax[0]]
        if self._dim == 1:
            self.plot.setLabel(
                "left", "density (log10, relative)" if self.log_scale else "P / peak"
            )
            self.plot.addItem(self.region)
            self.plot.addItem(self.curve)
            self.plot.addItem(self.hole_curve)
            self.plot.addItem(self.hole_centres)
            self.box_clip.setRect(QRectF(x_lo, -1e6, x_hi - x_lo, 2e6))
            self.fg_outline.setVisible(False)
            self.plot.addItem(self.box_clip)
            self.plot.addItem(self.failures)
            self.plot.addItem(self.success_halo)
            self.plot.addItem(self.successes)
            self.plot.addItem(self.last_line)
            self.plot.addItem(self.next_line)
            for line in (self.next_line, self.last_line):
                line.setVisible(False)  # until a state gives them a place
            levels = LOG_LEVELS if self.log_scale else LINEAR_LEVELS
            span = levels[1] - levels[0]
            self.plot.setXRange(x_lo, x_hi, padding=0.02)
            self.plot.setYRange(levels[0] - 0.22 * span, levels[1] + 0.05 * span, padding=0)
            if fitness is not None:
                r = fitness.radius_sd * fitness.sd[0]
                m = fitness.mean[0]
                self.region.setRegion((max(m - r, x_lo), min(m + r, x_hi)))
        else:
            y_lo, y_hi = self._bounds[ax[1]]
            self.plot.setLabel("left", _label(self._names[ax[1]]))
            self.plot.addItem(self.image)
            # Applied after each setImage: the rect maps the image's pixels, so it needs them.
            self._rect = QRectF(x_lo, y_lo, x_hi - x_lo, y_hi - y_lo)
            self.box_clip.setRect(self._rect)
            self.fg_outline.setVisible(True)
            self.plot.addItem(self.box_clip)  # the Fitness outline and the holes', clipped
            self.plot.addItem(self.hole_centres)
            self.plot.addItem(self.failures)
            self.plot.addItem(self.success_halo)
            self.plot.addItem(self.successes)
            self.plot.addItem(self.last_marker)
            self.plot.addItem(self.next_marker)
            # A margin of background around the box: learners often work at its edge (the
            # fastest launch), and a marker there must be seen whole, apart from the frame.
            self.plot.setXRange(x_lo, x_hi, padding=0.015)
            self.plot.setYRange(y_lo, y_hi, padding=0.03)
            self._set_colour_bar()
            if self.colour_bar.scene() is None:
                self.plot_widget.addItem(self.colour_bar, row=1, col=1)
            path = QPainterPath()
            if fitness is not None:
                _add_fg_ellipse(path, fitness, ax)
            self.fg_outline.setPath(path)
            for marker in (self.next_marker, self.last_marker):
                marker.setVisible(False)
        self._wear_words = ""
        self._show_legend(self._dim)

    def _set_bar_map(self, cmap: pg.ColorMap) -> None:
        if cmap is not self._bar_cmap:  # each setColorMap builds a lookup table: 6 ms
            self._bar_cmap = cmap
            self.colour_bar.setColorMap(cmap)

    def _set_colour_bar(self) -> None:
        if self.is_hole_map:
            self._set_bar_map(self.hole_cmap)
            self.colour_bar.setLevels(HOLE_LEVELS)
            self.colour_bar.axis.setLabel(HOLE_MAP_LABEL + "  (0 = carved out)")
            return
        self._set_bar_map(self.cmap)
        if self.is_rank_scale:
            self.colour_bar.setLevels(RANK_LEVELS)
            self.colour_bar.axis.setLabel("density rank: share of the box less dense")
            return
        self.colour_bar.setLevels(LOG_LEVELS if self.log_scale else LINEAR_LEVELS)
        self.colour_bar.axis.setLabel(
            "log10 density / peak" if self.log_scale else "density / peak"
        )

    def _fill_legend(self, dim: int) -> None:
        """Fill the legend for a 1-D curve or a 2-D map (at construction: once each). Both
        have two rows, so the plot keeps its place when a run of the other dimension starts."""
        legend = self._legends[dim]
        # A legend entry needs a data item: proxies stand for what is drawn otherwise (the
        # shaded region, the lines, the ellipse).
        if dim == 1:
            head = [
                (self._curve_proxy, "MultiDonut density"),
                (self.hole_curve, HOLE_MAP_LABEL),
                (self._region_proxy, _FG_NAME),
            ]
            next_item, last_item = self._next_proxy, self._last_proxy
        else:
            head = [(self._fg_proxy, _FG_NAME)]
            next_item, last_item = self._next_sample, self._last_sample
        entries = [
            *head,
            (self._success_proxy, "success"),
            (self._failure_proxy, "failure"),
            (next_item, "next sample"),
            (last_item, "last commanded"),
            (self._shallow_proxy, "shallow hole (outline: width)"),
            (self._deep_proxy, "deep hole"),
            (self._adapt_proxy, "hole for wear (surprise miss)"),
        ]
        for item, name in entries:
            legend.addItem(item, name)
        # The legend does not change during a run: cached, it is blitted rather than
        # repainted (in Python) with every frame.
        for item in (legend, *legend.childItems()):
            item.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)

    def _fit_legend(self, columns: int) -> None:
        """Lay every legend out in ``columns`` columns and give the legend row the height of
        the tallest, so that a run of another dimension does not move the plot."""
        if columns == self._legend_columns:
            return
        self._legend_columns = columns
        for legend in self._legends.values():
            _lay_out_legend(legend, columns)
        height = max(legend.boundingRect().height() for legend in self._legends.values())
        self._legend_row.setMinimumHeight(height)
        self._legend_row.setMaximumHeight(height)

    def resizeEvent(self, event) -> None:  # Qt override
        super().resizeEvent(event)
        # As many columns as the width takes: on a 1024-pixel screen five ran off the right.
        room = self.width() - 16
        for columns in range(LEGEND_COLUMNS, 1, -1):
            self._fit_legend(columns)
            if max(lg.boundingRect().width() for lg in self._legends.values()) <= room:
                break

    def _show_legend(self, dim: int) -> None:
        self.legend = self._legends[dim]
        for key, legend in self._legends.items():
            legend.setVisible(key == dim)

    def set_log_scale(self, on: bool) -> None:
        self.log_scale = bool(on)

    def set_rank_scale(self, on: bool) -> None:
        """2-D: colour the map by rank (`density_rank`) or by the density over its peak
        (linear or log); takes effect from the next `show_state`."""
        self.is_rank_scale = bool(on)
        if self._dim == 2:
            self._set_colour_bar()

    @property
    def map_scale(self) -> str:
        """The 2-D map's scale: "rank", "log" or "linear"."""
        if self.is_rank_scale:
            return "rank"
        return "log" if self.log_scale else "linear"

    def set_hole_map(self, on: bool) -> None:
        """2-D: show the holes alone (their factor) instead of the distribution; takes effect
        from the next `show_state`."""
        self.is_hole_map = bool(on)
        if self._dim == 2:
            self._set_colour_bar()

    # ------------------------------------------------------------------ drawing
    def show_state(
        self,
        grid: DensityGrid | DensityFrame | None,
        holes: Sequence[Hole],
        trials: ViewTrials,
        next_point: Sequence[float] | None,
        last_point: Sequence[float] | None,
    ) -> None:
        """Redraw from a grid (or a `DensityFrame`: anything with ``values`` and
        ``x_centres``) and the learner's holes (user units; a `HoleTable` is drawn without
        a loop over its holes)."""
        self.n_redraws += 1
        ax = self._axes
        if grid is not None:
            # A frame brings both scalings ready-made (computed off the GUI thread).
            rel = getattr(grid, "relative_log" if self.log_scale else "relative_linear", None)
            if rel is None:
                rel = relative_density(np.asarray(grid.values), self.log_scale)
            self.shown_values = rel
            factor = _hole_factor(grid)
            if self._dim == 1:
                floor = (LOG_LEVELS if self.log_scale else LINEAR_LEVELS)[0]
                if self.curve.opts["fillLevel"] != floor:
                    self.curve.setFillLevel(floor)
                self.curve.setData(grid.x_centres, rel)
                if self.log_scale:
                    with np.errstate(divide="ignore"):
                        factor = np.clip(np.log10(factor), *LOG_LEVELS)
                # The holes change with failures, not with every frame: a curve handed the same
                # data is laid out again all the same.
                last = self._hole_curve_data
                if last is None or last.shape != factor.shape or not np.array_equal(last, factor):
                    self._hole_curve_data = factor
                    self.hole_curve.setData(grid.x_centres, factor)
            elif self.is_hole_map:
                self.shown_values = factor
                rgba = getattr(grid, "rgba_holes", None)
                if rgba is not None:
                    self.image.setLookupTable(None)
                    self.image.setImage(rgba, autoLevels=False, levels=None)
                else:
                    self.image.setColorMap(self.hole_cmap)
                    self.image.setImage(factor, levels=HOLE_LEVELS, autoLevels=False)
                self.image.setRect(_image_rect(grid, self._rect))
            else:
                scale = self.map_scale
                levels = {"rank": RANK_LEVELS, "log": LOG_LEVELS}.get(scale, LINEAR_LEVELS)
                is_frame = isinstance(grid, DensityFrame)
                if scale == "rank":
                    rel = grid.relative_rank if is_frame else None
                    if rel is None:  # a frame made for another scale, or a bare grid
                        rel = density_rank(np.asarray(grid.values))
                    self.shown_values = rel
                    rgba = grid.rgba_rank if is_frame else None
                else:
                    rgba = getattr(grid, "rgba_log" if scale == "log" else "rgba_linear", None)
                if rgba is not None:  # coloured off the GUI thread: a plain blit here
                    self.image.setLookupTable(None)
                    self.image.setImage(rgba, autoLevels=False, levels=None)
                else:
                    self.image.setColorMap(self.cmap)
                    self.image.setImage(rel, levels=levels, autoLevels=False)
                self.image.setRect(_image_rect(grid, self._rect))
        if grid is not None:
            self._show_wear_words(getattr(grid, "wear_moved", None), getattr(grid, "wear_axis", 0))
        # Only what changed is handed to pyqtgraph: each setData costs a re-layout.
        table = HoleTable.from_holes(holes, max(len(self._names), 1))
        n_holes = len(table)
        hole_key = (
            self._generation,
            n_holes,
            # The centre too: a wear tracker's frame moves every hole without adding one.
            None
            if n_holes == 0
            else (
                int(table.trial_indices[-1]),
                float(table.heights[-1]),
                tuple(table.centres[-1].tolist()),
            ),
        )
        if hole_key != self._hole_key:
            self._hole_key = hole_key
            self._draw_holes(table)
        pts = trials.points
        marker_key = (
            self._generation,
            pts.shape[0],
            None if next_point is None else tuple(next_point),
            None if last_point is None else tuple(last_point),
        )
        if marker_key == self._marker_key:
            return
        self._marker_key = marker_key
        ok = trials.outcomes.astype(bool)
        if self._dim == 1:
            y_mark = self._trial_row_y()
            self.successes.set_points(pts[ok, 0], np.full(int(ok.sum()), y_mark))
            self.success_halo.set_points(pts[ok, 0], np.full(int(ok.sum()), y_mark))
            self.failures.set_points(pts[~ok, 0], np.full(int((~ok).sum()), y_mark))
            for line, p in ((self.next_line, next_point), (self.last_line, last_point)):
                line.setVisible(p is not None)
                if p is not None:
                    line.setValue(float(p[0]))
        else:
            self.successes.set_points(pts[ok, ax[0]], pts[ok, ax[1]])
            self.success_halo.set_points(pts[ok, ax[0]], pts[ok, ax[1]])
            self.failures.set_points(pts[~ok, ax[0]], pts[~ok, ax[1]])
            for marker, p in ((self.next_marker, next_point), (self.last_marker, last_point)):
                marker.setVisible(p is not None)
                if p is not None:
                    marker.setPos(float(p[ax[0]]), float(p[ax[1]]))

    @property
    def wear_words(self) -> str:
        """What the axis under the plot says of the holes' move with the wear ("" if none)."""
        return self._wear_words

    def _show_wear_words(self, moved: float | None, axis: int) -> None:
        """Say why the holes are not on their failures when the learner tracks wear.

        With adapt to wear, holes live in the frame that moves with the wear tracker's
        estimate: each is drawn where its failure would fall on the robot now, that is moved
        by the estimated wear since its trial, while the trials are marked where they ran
        (issue 25: the 1-D holes sat about 100 ms right of their failures, unexplained).
        Said in the label of the axis along which they move; redrawn only when the rounded
        estimate changes (the axis is cached)."""
        if moved is None or axis not in self._axes or not self._names:
            words = ""
        else:
            name = self._names[axis]
            unit = "ms" if name == "delay_ms" else ""
            amount = f"{moved:+.0f} {unit}".rstrip() if unit else f"{moved:+.3g}"
            # The oldest holes moved furthest: the estimate covers all since the first trial.
            words = f"holes moved with the wear (up to {amount}), trials where they ran"
        if words == self._wear_words:
            return
        self._wear_words = words
        self.plot_widget.setToolTip(
            "With adapt to wear, each hole moves with the wear tracker's estimate of how far "
            "the robot's success region has moved since the hole's trial, so it sits where its "
            "failure would fall on the robot now; the trials are marked where they ran."
            if words
            else ""
        )
        position = "bottom" if axis == self._axes[0] else "left"
        label = _label(self._names[axis]) if self._names else " "
        self.plot.setLabel(position, f"{label}   · {words}" if words else label)

    def _axis_y(self) -> float:
        """1-D: the row under the curve where the holes sit (Fig 5)."""
        levels = LOG_LEVELS if self.log_scale else LINEAR_LEVELS
        return levels[0] - 0.08 * (levels[1] - levels[0])

    def _trial_row_y(self) -> float:
        """1-D: the row under the holes where the trials are marked."""
        levels = LOG_LEVELS if self.log_scale else LINEAR_LEVELS
        return levels[0] - 0.17 * (levels[1] - levels[0])

    def _draw_holes(self, holes: HoleTable) -> None:
        """Outlines of the newest holes and a marker at every centre, by depth class, each
        class one path built from arrays: no loop over the holes, whatever their number."""
        ax = self._axes
        n = len(holes)
        cx = holes.centres[:, ax[0]] if n else np.empty(0)
        sx = holes.sds[:, ax[0]] if n else np.empty(0)
        depth = np.minimum((holes.heights * N_DEPTH_CLASSES).astype(np.intp), N_DEPTH_CLASSES - 1)
        # Style index: the depth class, or N_DEPTH_CLASSES for an adaptation hole.
        style = np.where(holes.is_adaptation, N_DEPTH_CLASSES, depth)
        y_axis = self._axis_y()
        if self._dim == 1:
            cy = np.full(n, y_axis)
            sy = np.zeros(n)
        else:
            cy = holes.centres[:, ax[1]]
            sy = holes.sds[:, ax[1]]
        newest = slice(max(0, n - MAX_HOLE_OUTLINES), n)
        items = [*self.hole_items, self.adapt_item]
        span = LOG_LEVELS[1] - LOG_LEVELS[0] if self.log_scale else 1.0
        for k, item in enumerate(items):
            sel = np.flatnonzero(style[newest] == k) + newest.start
            # A new hole changes one or two classes (its own, and that of the hole whose
            # outline it replaces among the newest): the others keep their path, whose
            # building and layout were most of a frame's share of the holes.
            shape = np.stack([cx[sel], cy[sel], sx[sel], sy[sel], holes.heights[sel]])
            key = (self._generation, self._dim, span)
            last = self._class_shapes[k]
            if last is not None and last[0] == key and np.array_equal(last[1], shape):
                continue
            self._class_shapes[k] = (key, shape)
            if self._dim == 1:
                # Fig 5: the hole on the axis, its width a bar of ±1 SD, its depth the bar height.
                path = _bars_path(cx[sel], sx[sel], y_axis, 0.04 * holes.heights[sel] * span)
            else:
                dashed = k == N_DEPTH_CLASSES
                path = _ellipses_path(cx[sel], cy[sel], sx[sel], sy[sel], dashed=dashed)
            item.setPath(path)
        self.hole_centres.set_points(cx, cy, style)


class MarkerLayer(pg.GraphicsObject):
    """Markers of a few fixed styles at many points, drawn from numpy arrays with one call
    per style. A `ScatterPlotItem` spends microseconds per point in Python on each
    ``setData`` (20 ms for 10 000 holes, in every frame that adds one); here setting the
    points costs a few array copies and a paint one ``drawPixmapFragments`` per style.

    ``styles``: (symbol, size in pixels, pen, brush) per style, as `ScatterPlotItem` takes
    them; each point has a style index. ``getData()`` gives the points in the order set.

    With thousands of points (a long run's failures and holes, `CACHE_MIN_POINTS`), the
    markers are kept drawn in a pixmap of the device: a paint blits it, and points added at
    the end since the last paint are drawn into it (any other change, a resize or a zoom
    draws it anew). Markers drawn later then lie over earlier ones whatever their style.
    """

    #: Fewer points are drawn directly (the blit of a plot-sized pixmap costs about as much).
    CACHE_MIN_POINTS = 2000

    def __init__(self, styles: Sequence[tuple[str, float, QPen, QBrush]]) -> None:
        super().__init__()
        self._styles = list(styles)
        self._x = np.empty(0)
        self._y = np.empty(0)
        self._by_style: list[np.ndarray] = [np.empty(0, np.intp) for _ in self._styles]
        self._sprites: dict[float, list[QPixmap]] = {}
        self._fragments = PrimitiveArray(QPainter.PixmapFragment, 10)
        self._data_rect = QRectF()
        widest = max(size + pen.widthF() for _, size, pen, _ in self._styles)
        self._pad_px = 0.5 * widest + 1.0
        self._style = np.empty(0, np.intp)
        self._cache: QPixmap | None = None  # the markers drawn, in device pixels
        self._cache_key: tuple | None = None
        self._cached = 0  # points [0, _cached) are in the cache

    def set_points(self, x: np.ndarray, y: np.ndarray, style: np.ndarray | None = None) -> None:
        x = np.array(x, dtype=float).reshape(-1)
        y = np.array(y, dtype=float).reshape(-1)
        style_of = np.zeros(x.size, np.intp) if style is None else np.asarray(style, np.intp)
        style_of = style_of.reshape(-1)
        self._by_style = [np.flatnonzero(style_of == k) for k in range(len(self._styles))]
        n = min(self._cached, self._x.size)
        appended = (
            x.size >= n
            and np.array_equal(x[:n], self._x[:n])
            and np.array_equal(y[:n], self._y[:n])
            and np.array_equal(style_of[:n], self._style[:n])
        )
        if not appended:
            self._cache, self._cached = None, 0
        self.prepareGeometryChange()
        self._x, self._y, self._style = x, y, style_of
        finite = np.isfinite(x) & np.isfinite(y)
        if finite.any():
            x0, x1 = float(x[finite].min()), float(x[finite].max())
            y0, y1 = float(y[finite].min()), float(y[finite].max())
            self._data_rect = QRectF(x0, y0, x1 - x0, y1 - y0)
        else:
            self._data_rect = QRectF()
        self.update()

    def getData(self) -> tuple[np.ndarray, np.ndarray]:
        return self._x, self._y

    def boundingRect(self) -> QRectF:  # Qt override
        if self._x.size == 0:
            return QRectF()
        px, py = self.pixelVectors()
        pad_x = 0.0 if px is None else px.length() * self._pad_px
        pad_y = 0.0 if py is None else py.length() * self._pad_px
        return self._data_rect.adjusted(-pad_x, -pad_y, pad_x, pad_y)

    def viewTransformChanged(self) -> None:  # pyqtgraph override: the pixel pad changed
        self.prepareGeometryChange()
        super().viewTransformChanged()

    def _sprites_at(self, dpr: float) -> list[QPixmap]:
        sprites = self._sprites.get(dpr)
        if sprites is None:
            sprites = [
                QPixmap.fromImage(renderSymbol(symbol, size, pen, brush, dpr=dpr))
                for symbol, size, pen, brush in self._styles
            ]
            self._sprites[dpr] = sprites
        return sprites

    def paint(self, p, option, widget) -> None:  # Qt override
        n = self._x.size
        if n == 0:
            return
        dpr = widget.devicePixelRatioF() if widget is not None else 1.0
        tr = p.transform()
        if n < self.CACHE_MIN_POINTS:
            self._cache, self._cached = None, 0
            self._draw(p, tr, dpr, 0)
            return
        device = p.device()
        key = (tr.m11(), tr.m12(), tr.m21(), tr.m22(), tr.dx(), tr.dy(), dpr,
               device.width(), device.height())  # fmt: skip
        if self._cache is None or key != self._cache_key:
            self._cache = QPixmap(round(device.width() * dpr), round(device.height() * dpr))
            self._cache.setDevicePixelRatio(dpr)
            self._cache.fill(Qt.GlobalColor.transparent)
            self._cache_key, self._cached = key, 0
        if self._cached < n:
            painter = QPainter(self._cache)
            try:
                self._draw(painter, tr, dpr, self._cached)
            finally:
                painter.end()
            self._cached = n
        p.resetTransform()
        p.drawPixmap(0, 0, self._cache)

    def _draw(self, p: QPainter, tr: QTransform, dpr: float, first: int) -> None:
        """Draw the markers of points ``first`` on with ``p``, mapped to pixels by ``tr``."""
        sprites = self._sprites_at(dpr)
        # Points to pixels with the painter's transform, then sprites drawn unscaled there.
        pts = fn.transformCoordinates(tr, np.vstack([self._x, self._y]))
        pts = np.clip(pts, -(2.0**30), 2.0**30)  # Qt faults on coordinates far outside
        p.resetTransform()
        for idx_all, sprite in zip(self._by_style, sprites, strict=True):
            idx = idx_all[np.searchsorted(idx_all, first) :] if first else idx_all
            if idx.size == 0:
                continue
            self._fragments.resize(idx.size)
            frags = self._fragments.ndarray()
            frags[:, 0] = pts[0, idx]
            frags[:, 1] = pts[1, idx]
            frags[:, 2:6] = (0.0, 0.0, sprite.width(), sprite.height())
            frags[:, 6:10] = (1.0 / dpr, 1.0 / dpr, 0.0, 1.0)
            p.drawPixmapFragments(*self._fragments.drawargs(), sprite)


def _lay_out_legend(legend: pg.LegendItem, columns: int) -> None:
    """Entries row by row in ``columns`` columns. pyqtgraph's own ``setColumnCount`` places
    entries from the layout's old column count, which a grid layout never lowers: after a
    few resizes its legends came out wider with fewer columns, and ran off a narrow window."""
    legend.setColumnCount(columns)  # its count (read when an entry is added), then laid anew
    legend.rowCount = math.ceil(len(legend.items) / columns)
    layout = legend.layout
    for i in range(layout.count() - 1, -1, -1):
        layout.removeAt(i)
    widths = [0.0] * (2 * columns)
    heights = [0.0] * legend.rowCount
    for i, (sample, label) in enumerate(legend.items):
        row, col = divmod(i, columns)
        layout.addItem(sample, row, 2 * col, alignment=Qt.AlignmentFlag.AlignVCenter)
        layout.addItem(label, row, 2 * col + 1)
        for k, item in ((2 * col, sample), (2 * col + 1, label)):
            # Preferred sizes: ``width()`` (what pyqtgraph's updateSize sums) is the size the
            # last, wider layout stretched the item to.
            hint = item.effectiveSizeHint(Qt.SizeHint.PreferredSize)
            widths[k] = max(widths[k], hint.width() + 3.0)
            heights[row] = max(heights[row], hint.height())
    legend.setGeometry(0.0, 0.0, sum(widths), sum(heights))


def _ellipses_path(
    cx: np.ndarray, cy: np.ndarray, sx: np.ndarray, sy: np.ndarray, dashed: bool = False
) -> QPainterPath:
    """One path of axis-aligned ellipses (centres, semi-axes), as polygons, from arrays;
    ``dashed``: every other side only."""
    if cx.size == 0:
        return QPainterPath()
    t = np.linspace(0.0, 2.0 * math.pi, _ELLIPSE_SEGMENTS + 1)
    xs = cx[:, None] + sx[:, None] * np.cos(t)[None, :]
    ys = cy[:, None] + sy[:, None] * np.sin(t)[None, :]
    connect = np.ones(xs.shape, dtype=np.int32)
    if dashed:
        connect[:, 1::2] = 0
    connect[:, -1] = 0  # each ellipse its own subpath
    return pg.arrayToQPath(xs.ravel(), ys.ravel(), connect=connect.ravel())


def _bars_path(cx: np.ndarray, sx: np.ndarray, y: float, tick: np.ndarray) -> QPainterPath:
    """1-D holes on the axis: a bar of ±1 SD and an upright tick of the given half-heights."""
    if cx.size == 0:
        return QPainterPath()
    xs = np.column_stack([cx - sx, cx + sx, cx, cx]).ravel()
    ys = np.column_stack([np.full(cx.size, y), np.full(cx.size, y), y - tick, y + tick]).ravel()
    return pg.arrayToQPath(xs, ys, connect="pairs")


def _image_rect(grid: DensityGrid | DensityFrame, box: QRectF) -> QRectF:
    """Where the map's cells lie, from its cell centres: a learner that tracks wear moves
    them with its frame (by less than a cell); ``box`` for a map of one cell."""
    xs = np.asarray(grid.x_centres, dtype=float)
    ys = np.asarray(grid.y_centres, dtype=float)
    if xs.size < 2 or ys.size < 2:
        return box
    dx = (xs[-1] - xs[0]) / (xs.size - 1)
    dy = (ys[-1] - ys[0]) / (ys.size - 1)
    return QRectF(xs[0] - 0.5 * dx, ys[0] - 0.5 * dy, dx * xs.size, dy * ys.size)


def _hole_factor(grid: DensityGrid | DensityFrame) -> np.ndarray:
    """The holes alone, Π(1 − h·e) per cell, from a frame (made off the GUI thread) or a grid."""
    factor = getattr(grid, "hole_factor", None)
    if factor is None:
        factor = np.exp(np.asarray(grid.hole_log_factor))
    return factor


def _cosmetic(colour: QColor, width: float, style: Qt.PenStyle = Qt.PenStyle.SolidLine) -> QPen:
    pen = QPen(colour)
    pen.setWidthF(width)
    pen.setStyle(style)
    pen.setCosmetic(True)  # width in pixels whatever the data scale (ms vs 0..1)
    return pen


def _pixel_marker(
    symbol: str, size_px: float, pen: QPen, colour: QColor | None
) -> QGraphicsPathItem:
    """One marker of pyqtgraph's ``symbol`` shape, ``size_px`` across whatever the zoom."""
    item = QGraphicsPathItem(QTransform.fromScale(size_px, size_px).map(Symbols[symbol]))
    item.setPen(pen)
    item.setBrush(QBrush(colour) if colour is not None else QBrush(Qt.BrushStyle.NoBrush))
    item.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations)
    item.setVisible(False)
    return item


def _add_fg_ellipse(path: QPainterPath, fitness: FitnessGaussian, axes: tuple[int, ...]) -> None:
    """The Fitness Gaussian's threshold region on the two viewed axes (its marginal ellipse)."""
    idx = list(axes[:2])
    cov = fitness.cov[np.ix_(idx, idx)]
    mean = fitness.mean[idx]
    vals, vecs = np.linalg.eigh(cov)
    t = np.linspace(0.0, 2.0 * math.pi, 97)
    circle = np.stack([np.cos(t), np.sin(t)])
    pts = mean[:, None] + vecs @ (np.sqrt(np.maximum(vals, 0.0))[:, None] * circle)
    pts = mean[:, None] + fitness.radius_sd * (pts - mean[:, None])
    path.moveTo(float(pts[0, 0]), float(pts[1, 0]))
    for i in range(1, pts.shape[1]):
        path.lineTo(float(pts[0, i]), float(pts[1, i]))


def _label(name: str) -> str:
    return {
        "delay_ms": "ΔT (ms)",
        "speed": "launch speed v",
        "theta1_deg": "θ1 (°)",
        "theta2_deg": "θ2 (°)",
    }.get(name, name)
