"""`ElidedLabel`: a one-line status label that gives up width gracefully.

A status line such as "Keyboard: no keyboard heartbeat for 111 ms (window busy?)" would
otherwise set the window's minimum width, and on a 1280-pixel laptop screen push the STOP
button off the edge. This label asks for its full text's width but accepts far less: it then
ends the text with "…" and shows all of it in its tooltip.
"""

from __future__ import annotations

from PySide6.QtCore import QSize, Qt
from PySide6.QtGui import QPainter, QPaintEvent
from PySide6.QtWidgets import QLabel, QSizePolicy, QWidget


class ElidedLabel(QLabel):
    """A plain-text QLabel that elides on the right when narrower than its text."""

    def __init__(
        self, text: str = "", parent: QWidget | None = None, *, min_width: int = 90
    ) -> None:
        super().__init__(text, parent)
        self._min_width = min_width
        self.setTextFormat(Qt.TextFormat.PlainText)
        self.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Fixed)
        self._sync_tooltip()

    def setText(self, text: str) -> None:
        super().setText(text)
        self._sync_tooltip()

    def _sync_tooltip(self) -> None:
        # The full text is always one hover away, also when nothing is cut.
        self.setToolTip(self.text())

    def is_elided(self) -> bool:
        """Whether the text is cut at the label's present width."""
        return self.fontMetrics().horizontalAdvance(self.text()) > self.contentsRect().width()

    def minimumSizeHint(self) -> QSize:
        hint = super().minimumSizeHint()
        return QSize(min(hint.width(), self._min_width), hint.height())

    def paintEvent(self, event: QPaintEvent) -> None:
        painter = QPainter(self)
        rect = self.contentsRect()
        text = self.fontMetrics().elidedText(self.text(), Qt.TextElideMode.ElideRight, rect.width())
        painter.drawText(rect, int(self.alignment()), text)
