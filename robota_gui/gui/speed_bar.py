"""The launch-speed colour bar of the paper's Fig 1c: 0 is blue, 1 is red, with a marker."""

from __future__ import annotations

from PySide6.QtCore import QRectF, Qt
from PySide6.QtGui import QColor, QLinearGradient, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget


def speed_colour(speed: float) -> QColor:
    """Blue (0) through green and yellow to red (1), like a jet colour map."""
    s = min(max(speed, 0.0), 1.0)
    return QColor.fromHsvF((1.0 - s) * 240.0 / 360.0, 0.9, 0.95)


class SpeedBar(QWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._speed = 0.0
        self.setMinimumSize(60, 200)
        self.setSizePolicy(QSizePolicy.Policy.Fixed, QSizePolicy.Policy.Expanding)
        self.setToolTip("Launch speed v (0 = slow, blue; 1 = fast, red)")

    @property
    def speed(self) -> float:
        return self._speed

    def set_speed(self, speed: float) -> None:
        speed = min(max(float(speed), 0.0), 1.0)
        if abs(speed - self._speed) > 1e-4:
            self._speed = speed
            self.update()

    def paintEvent(self, event) -> None:  # Qt override
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        bar = QRectF(8, 22, 24, self.height() - 44)
        grad = QLinearGradient(bar.bottomLeft(), bar.topLeft())
        for i in range(11):
            grad.setColorAt(i / 10, speed_colour(i / 10))
        p.fillRect(bar, grad)
        # Keep the palette alive: windowText() refers into it (a temporary would dangle).
        palette = self.palette()
        text_colour = QColor(palette.windowText().color())
        p.setPen(QPen(text_colour, 1))
        p.drawRect(bar)
        y = bar.bottom() - self._speed * bar.height()
        p.setPen(QPen(Qt.GlobalColor.black, 3))
        p.drawLine(int(bar.left() - 5), int(y), int(bar.right() + 5), int(y))
        p.setPen(text_colour)
        p.drawText(QRectF(0, 2, self.width(), 18), Qt.AlignmentFlag.AlignCenter, "v")
        p.drawText(
            QRectF(0, self.height() - 20, self.width(), 18),
            Qt.AlignmentFlag.AlignCenter,
            f"{self._speed:.2f}",
        )
        p.end()
