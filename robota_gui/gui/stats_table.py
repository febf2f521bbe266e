"""`Table1View`: Table I of the paper for the selected trials (range, mean and SD over hits and
overall per parameter) beside the paper's values."""

from __future__ import annotations

import math
from collections.abc import Sequence

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTableWidget, QTableWidgetItem

from robota_gui.experiments.session_stats import PAPER_TABLE1, ParameterStats

COLUMNS = (
    "parameter", "range", "observed", "mean hits", "mean all", "SD hits", "SD all",
    "paper mean hits / all", "paper SD hits / all",
)  # fmt: skip


def _num(v: float, digits: int) -> str:
    return "–" if not math.isfinite(v) else f"{v:.{digits}f}"


def _range(lo: float, hi: float) -> str:
    return f"[{lo:g} to {'∞' if math.isinf(hi) else f'{hi:g}'}]"


class Table1View(QTableWidget):
    def __init__(self, parent=None) -> None:
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels(COLUMNS)
        self.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.verticalHeader().setVisible(False)
        self.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.stats: tuple[ParameterStats, ...] = ()

    def set_stats(self, stats: Sequence[ParameterStats]) -> None:
        self.stats = tuple(stats)
        self.setRowCount(len(self.stats))
        for row, s in enumerate(self.stats):
            digits = 1 if s.name == "delay_ms" else 3
            paper = PAPER_TABLE1.get(s.name)
            cells = [
                s.label,
                _range(s.range_min, s.range_max),
                f"{_num(s.observed_min, digits)} … {_num(s.observed_max, digits)}",
                _num(s.mean_hits, digits),
                _num(s.mean_all, digits),
                _num(s.sd_hits, digits),
                _num(s.sd_all, digits),
                "" if paper is None else f"{paper[0]:g} / {paper[1]:g}",
                "" if paper is None else f"{paper[2]:g} / {paper[3]:g}",
            ]
            for col, text in enumerate(cells):
                item = QTableWidgetItem(text)
                if col >= 2:
                    item.setTextAlignment(
                        Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter
                    )
                self.setItem(row, col, item)

    def cell_text(self, row: int, col: int) -> str:
        item = self.item(row, col)
        return "" if item is None else item.text()
