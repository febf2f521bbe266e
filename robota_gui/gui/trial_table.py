"""The trial table (index, v, ΔT, θ1, θ2, outcome colour-coded) and the session's v against ΔT
scatter with hits and misses, as in Fig 4 of "Learning from Failed Demonstrations in
Unreliable Systems" (successes blue, failures red)."""

from __future__ import annotations

from collections.abc import Sequence

import pyqtgraph as pg
from PySide6.QtCore import QAbstractTableModel, QModelIndex, Qt
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTableView

from robota_gui.storage import TrialRecord
from robota_gui.storage.records import format_value, has_value

#: Row colours by outcome (light, so the text stays readable).
OUTCOME_COLOURS = {"hit": "#c9dcf5", "miss": "#f6cfcf", "aborted": "#e4e4e4"}
#: Scatter colours: the paper's Fig 4 draws successes blue and failures red.
HIT_BRUSH, MISS_BRUSH = "#1e63c6", "#d32f2f"

COLUMNS = ("#", "v", "ΔT ms", "θ1°", "θ2°", "outcome", "by", "note")
#: The widest text each column can hold (None: sized otherwise). Widths come from these, not
#: from the rows: Qt measures "resize to contents" columns when the model resets, not when
#: rows are inserted, so the first trials' cells were cut to "…".
_WIDEST_CELLS = (None, "0.000", "99999.9", "-180.00", "-180.00", "(aborted)", "operator",
                 None)  # fmt: skip
#: Room for a cell's margins and the grid line, in pixels.
_CELL_PADDING_PX = 14
_ROOT = QModelIndex()


def note_text(t: TrialRecord) -> str:
    """The note column's words: why a trial was discarded, aborted, or struck late."""
    note = f"discarded: {t.discard_reason}" if t.discarded else t.reason
    if not note and (t.extra or {}).get("is_late_strike"):
        note = "late strike: after the ball passed"
    return note


def _cells(t: TrialRecord) -> tuple[str, ...]:
    # A discarded trial's outcome is bracketed (and greyed); the note says why it was dropped.
    outcome = f"({t.outcome})" if t.discarded else t.outcome
    note = note_text(t)
    return (
        str(t.trial_index),
        # "–" where the event did not happen: no strike (ΔT, angles), no launch (speed).
        format_value(t.speed, ".3f"),
        format_value(t.delay_ms, ".1f"),
        format_value(t.theta1_deg, ".2f"),
        format_value(t.theta2_deg, ".2f"),
        outcome,
        t.outcome_source,
        note,
    )


_RIGHT = Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter
_BACKGROUNDS = {k: QColor(v) for k, v in OUTCOME_COLOURS.items()}
_WHITE, _GREY = QColor("#ffffff"), QColor("#888888")


class TrialModel(QAbstractTableModel):
    """The trials as a read-only table model: cells are formatted only when the view shows
    them, so a selection of 100 000 trials costs the window nothing until it scrolls there
    (a table of items took about 80 µs per trial to build on the GUI thread)."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.trials: tuple[TrialRecord, ...] = ()

    def set_trials(self, trials: tuple[TrialRecord, ...]) -> None:
        old = self.trials
        n_old, n_new = len(old), len(trials)
        if n_old < n_new and trials[:n_old] == old:
            # A session's new trials: only they are laid out (a reset re-measured every
            # column and cost the human-session window 17 ms per trial instead of 6).
            self.beginInsertRows(_ROOT, n_old, n_new - 1)
            self.trials = trials
            self.endInsertRows()
        elif n_old == n_new and n_new:
            changed = [i for i, (a, b) in enumerate(zip(old, trials, strict=True)) if a != b]
            self.trials = trials
            if changed:  # e.g. a trial discarded: repaint those rows
                self.dataChanged.emit(
                    self.index(changed[0], 0), self.index(changed[-1], len(COLUMNS) - 1)
                )
        else:
            self.beginResetModel()
            self.trials = trials
            self.endResetModel()

    def rowCount(self, parent: QModelIndex = _ROOT) -> int:
        return 0 if parent.isValid() else len(self.trials)

    def columnCount(self, parent: QModelIndex = _ROOT) -> int:
        return 0 if parent.isValid() else len(COLUMNS)

    def headerData(self, section: int, orientation, role: int = Qt.ItemDataRole.DisplayRole):
        if role == Qt.ItemDataRole.DisplayRole and orientation == Qt.Orientation.Horizontal:
            return COLUMNS[section] if 0 <= section < len(COLUMNS) else None
        return None

    def data(self, index: QModelIndex, role: int = Qt.ItemDataRole.DisplayRole):
        row, col = index.row(), index.column()
        if not (index.isValid() and 0 <= row < len(self.trials)):
            return None
        t = self.trials[row]
        if role == Qt.ItemDataRole.DisplayRole:
            return _cells(t)[col]
        if role == Qt.ItemDataRole.BackgroundRole:
            return _BACKGROUNDS.get(t.outcome, _WHITE)
        if role == Qt.ItemDataRole.ForegroundRole and t.discarded:
            return _GREY
        if role == Qt.ItemDataRole.TextAlignmentRole and col < 5:
            return _RIGHT
        if role == Qt.ItemDataRole.ToolTipRole:
            # The whole note on every cell of the row: a narrow view cuts the last column.
            return note_text(t) or None
        return None


class TrialTable(QTableView):
    """Read-only table of a session's trials; `set_trials` shows new ones (kept at the bottom
    while the operator has not scrolled up)."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.model_ = TrialModel(self)
        self.setModel(self.model_)
        self.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.verticalHeader().setVisible(False)
        # Fixed row heights: the view never measures the rows it does not show.
        self.verticalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Fixed)
        header = self.horizontalHeader()
        cell_metrics, header_metrics = self.fontMetrics(), header.fontMetrics()
        for i, widest in enumerate(_WIDEST_CELLS):
            if widest is None:
                continue
            width = max(
                cell_metrics.horizontalAdvance(widest),
                header_metrics.horizontalAdvance(COLUMNS[i]),
            )
            # Interactive: the operator may still widen or narrow a column.
            header.setSectionResizeMode(i, QHeaderView.ResizeMode.Interactive)
            self.setColumnWidth(i, width + _CELL_PADDING_PX)
        # The index column is sized for the largest index (set_trials): measured from the
        # rows on screen it would cut "100000" short further down.
        header.setSectionResizeMode(0, QHeaderView.ResizeMode.Fixed)
        self._size_index_column(0)
        header.setStretchLastSection(True)
        self.setAlternatingRowColors(False)

    @property
    def trials(self) -> tuple[TrialRecord, ...]:
        return self.model_.trials

    def rowCount(self) -> int:
        return self.model_.rowCount()

    def cell_text(self, row: int, column: int) -> str:
        return str(self.model_.data(self.model_.index(row, column)) or "")

    def cell_background(self, row: int, column: int) -> QColor:
        return self.model_.data(self.model_.index(row, column), Qt.ItemDataRole.BackgroundRole)

    def set_trials(self, trials: Sequence[TrialRecord]) -> None:
        trials = tuple(trials)
        if trials == self.model_.trials:
            return
        bar = self.verticalScrollBar()
        was_at_end = self.rowCount() == 0 or bar.value() >= bar.maximum() - 2
        self.model_.set_trials(trials)
        self._size_index_column(max((t.trial_index for t in trials), default=0))
        if was_at_end:
            self.scrollToBottom()

    def _size_index_column(self, largest: int) -> None:
        digits = max(len(str(largest)), len(COLUMNS[0]), 2)
        self.setColumnWidth(0, self.fontMetrics().horizontalAdvance("8" * digits) + 14)

    def selected_trial(self) -> TrialRecord | None:
        rows = self.selectionModel().selectedRows()
        if not rows:
            return None
        row = rows[0].row()
        trials = self.model_.trials
        return trials[row] if 0 <= row < len(trials) else None


class SessionScatter(pg.PlotWidget):
    """v (x) against ΔT (y) of the session's decided trials; discarded ones are left out."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent, background="w")
        self.setMinimumSize(260, 200)
        item = self.getPlotItem()
        item.setLabel("bottom", "launch speed v")
        item.setLabel("left", "ΔT (ms)")
        item.showGrid(x=True, y=True, alpha=0.25)
        item.setXRange(0.0, 1.0, padding=0.02)
        item.setYRange(0.0, 1000.0, padding=0.02)
        self.legend = item.addLegend(offset=(8, 8))
        self._hits = pg.ScatterPlotItem(
            size=9, brush=pg.mkBrush(HIT_BRUSH), pen=pg.mkPen("#0b3d91"), symbol="o", name="hit"
        )
        self._misses = pg.ScatterPlotItem(
            size=8, brush=pg.mkBrush(MISS_BRUSH), pen=pg.mkPen("#7f0000"), symbol="x", name="miss"
        )
        item.addItem(self._hits)
        item.addItem(self._misses)
        self._key: tuple[int, int] | None = None
        self.n_hits = 0
        self.n_misses = 0

    def set_trials(self, trials: Sequence[TrialRecord]) -> None:
        key = (len(trials), sum(1 for t in trials if t.discarded))
        if key == self._key:
            return
        self._key = key
        # A trial without a strike has no ΔT: it has no point here (it is in the table).
        kept = [t for t in trials if not t.discarded and has_value(t.delay_ms)]
        hits = [t for t in kept if t.outcome == "hit"]
        misses = [t for t in kept if t.outcome == "miss"]
        self._hits.setData([t.speed for t in hits], [t.delay_ms for t in hits])
        self._misses.setData([t.speed for t in misses], [t.delay_ms for t in misses])
        self.n_hits, self.n_misses = len(hits), len(misses)
        top = max([1000.0] + [t.delay_ms * 1.1 for t in kept if t.outcome != "aborted"])
        self.getPlotItem().setYRange(0.0, top, padding=0.02)
