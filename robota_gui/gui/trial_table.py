"""The trial table (index, v, ΔT, θ1, θ2, outcome colour-coded) and the session's v against ΔT
scatter with hits and misses, as in Fig 4 of "Learning from Failed Demonstrations in
Unreliable Systems" (successes blue, failures red)."""

from __future__ import annotations

from collections.abc import Sequence

import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTableWidget, QTableWidgetItem

from robota_gui.storage import TrialRecord

#: Row colours by outcome (light, so the text stays readable).
OUTCOME_COLOURS = {"hit": "#c9dcf5", "miss": "#f6cfcf", "aborted": "#e4e4e4"}
#: Scatter colours: the paper's Fig 4 draws successes blue and failures red.
HIT_BRUSH, MISS_BRUSH = "#1e63c6", "#d32f2f"

COLUMNS = ("#", "v", "ΔT ms", "θ1°", "θ2°", "outcome", "by", "note")


class TrialTable(QTableWidget):
    """Read-only table of a session's trials; `set_trials` rebuilds it when they change."""

    def __init__(self, parent=None) -> None:
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels(COLUMNS)
        self.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.verticalHeader().setVisible(False)
        header = self.horizontalHeader()
        for i in range(len(COLUMNS) - 1):
            header.setSectionResizeMode(i, QHeaderView.ResizeMode.ResizeToContents)
        header.setStretchLastSection(True)
        self.setAlternatingRowColors(False)
        self._trials: tuple[TrialRecord, ...] = ()

    @property
    def trials(self) -> tuple[TrialRecord, ...]:
        return self._trials

    def set_trials(self, trials: Sequence[TrialRecord]) -> None:
        trials = tuple(trials)
        if trials == self._trials:
            return
        was_at_end = self.rowCount() == 0 or self.verticalScrollBar().value() >= (
            self.verticalScrollBar().maximum() - 2
        )
        self._trials = trials
        self.setRowCount(len(trials))
        for row, t in enumerate(trials):
            outcome = t.outcome + (" (discarded)" if t.discarded else "")
            note = t.discard_reason if t.discarded else t.reason
            if not note and (t.extra or {}).get("is_late_strike"):
                note = "late strike: after the ball passed"
            cells = (
                str(t.trial_index),
                f"{t.speed:.3f}",
                f"{t.delay_ms:.1f}" if t.outcome != "aborted" or t.delay_ms else "–",
                f"{t.theta1_deg:.2f}",
                f"{t.theta2_deg:.2f}",
                outcome,
                t.outcome_source,
                note,
            )
            colour = QColor(OUTCOME_COLOURS.get(t.outcome, "#ffffff"))
            for col, text in enumerate(cells):
                item = QTableWidgetItem(text)
                if col < 5:
                    item.setTextAlignment(
                        Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter
                    )
                item.setBackground(colour)
                if t.discarded:
                    item.setForeground(QColor("#888888"))
                self.setItem(row, col, item)
        if was_at_end:
            self.scrollToBottom()

    def selected_trial(self) -> TrialRecord | None:
        rows = self.selectionModel().selectedRows()
        if not rows:
            return None
        row = rows[0].row()
        return self._trials[row] if 0 <= row < len(self._trials) else None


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
        kept = [t for t in trials if not t.discarded]
        hits = [t for t in kept if t.outcome == "hit"]
        misses = [t for t in kept if t.outcome == "miss"]
        self._hits.setData([t.speed for t in hits], [t.delay_ms for t in hits])
        self._misses.setData([t.speed for t in misses], [t.delay_ms for t in misses])
        self.n_hits, self.n_misses = len(hits), len(misses)
        top = max([1000.0] + [t.delay_ms * 1.1 for t in kept if t.outcome != "aborted"])
        self.getPlotItem().setYRange(0.0, top, padding=0.02)
