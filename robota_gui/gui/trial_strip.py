"""`TrialStrip`: one box per trial, green for a success and red for a failure (paper Figs 7 and
10), grey for an aborted trial, with Fig 7's blocks (before the first success, up to the 10th,
up to the 20th) bracketed underneath. Wraps into rows when the run gets long.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from PySide6.QtCore import QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QColor, QFontMetrics, QImage, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from robota_gui.learning import fig7_blocks

_GREEN = QColor(60, 190, 90)
_RED = QColor(215, 65, 55)
_GREY = QColor(140, 140, 140)
#: RGBA per cell code: 0 empty (transparent), 1 success, 2 failure, 3 aborted.
_PALETTE = np.array(
    [[0, 0, 0, 0], [60, 190, 90, 255], [215, 65, 55, 255], [140, 140, 140, 255]], dtype=np.uint8
)
_BLOCK_COLOURS = (QColor(215, 65, 55), QColor(230, 170, 40), QColor(60, 190, 90))
_BLOCK_NAMES = ("learning (no success yet)", "to 10 successes", "to 20 successes")
_SHORT_BLOCK_NAMES = ("learning", "to 10", "to 20")  # when the long one does not fit
#: Pixels under each row of a wrapped strip for its blocks' underlines.
_ROW_GAP = 4


class TrialStrip(QWidget):
    """Shows a sequence of outcomes: True (hit), False (miss), None (aborted).

    ``marks`` are trial indices (0-based) drawn with a dot, e.g. initial points.
    """

    def __init__(self, title: str = "", parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.title = title
        self._outcomes: tuple[bool | None, ...] = ()
        self._codes = np.zeros(0, dtype=np.uint8)  # _PALETTE index per trial
        self._image_key: tuple | None = None
        self._image_codes: np.ndarray | None = None
        self._image: QImage | None = None
        self._pixels: np.ndarray | None = None  # the QImage's memory: kept alive with it
        self._marks: frozenset[int] = frozenset()
        self._show_blocks = True
        self._highlight: int | None = None
        self.setMinimumHeight(64)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)

    @property
    def outcomes(self) -> tuple[bool | None, ...]:
        return self._outcomes

    def sizeHint(self) -> QSize:  # Qt override
        return QSize(600, 72)

    def set_outcomes(
        self,
        outcomes: Sequence[bool | None],
        marks: Sequence[int] = (),
        show_blocks: bool = True,
        highlight: int | None = None,
    ) -> None:
        new = tuple(outcomes)
        marks_f = frozenset(marks)
        if (new, marks_f, show_blocks, highlight) != (
            self._outcomes,
            self._marks,
            self._show_blocks,
            self._highlight,
        ):
            old = self._outcomes
            if len(new) >= len(old) and new[: len(old)] == old:  # a run growing: code the tail
                tail = _codes(new[len(old) :])
                self._codes = np.concatenate([self._codes, tail]) if old else tail
            elif new != old:
                self._codes = _codes(new)
            self._outcomes, self._marks = new, marks_f
            self._show_blocks, self._highlight = show_blocks, highlight
            self.update()

    def _layout(self) -> tuple[float, int, int, float]:
        """Box size, boxes per row, rows that fit, row pitch (a wrapped strip with blocks
        leaves `_ROW_GAP` under each row for their underlines)."""
        n = max(len(self._outcomes), 1)
        top = 16 if self.title else 2
        w = max(self.width() - 8, 10)
        h = max(self.height() - top - 18, 8)
        # Largest box (up to 18 px) such that all boxes fit in the rows available.
        size, gap = 18.0, 0.0
        while size > 2.0:
            per_row = max(int(w // size), 1)
            rows = math.ceil(n / per_row)
            # Tiny boxes get a thinner gap: the boxes are the data.
            gap = min(_ROW_GAP, max(2.0, size // 2)) if self._show_blocks and rows > 1 else 0.0
            if rows * (size + gap) - gap <= h:
                break
            size -= 1.0
        per_row = max(int(w // size), 1)
        pitch = size + gap
        return size, per_row, max(int((h + gap) // pitch), 1), pitch

    def block_segments(self) -> list[tuple[int, int, float, float, float]]:
        """Where the blocks are marked: (block, row, x0, x1, y) per row a block covers, in
        widget pixels (`_paint` draws these). Each segment spans exactly that block's boxes in
        that row, just under it: a wrapped strip no longer draws a first-row block under the
        last row's boxes."""
        if not self._outcomes or not self._show_blocks:
            return []
        top = 16.0 if self.title else 2.0
        size, per_row, max_rows, pitch = self._layout()
        first = max(0, len(self._outcomes) - per_row * max_rows)
        codes = self._codes
        index_of_told = np.flatnonzero(codes != 3)
        if index_of_told.size == 0:
            return []
        blocks = fig7_blocks(codes[index_of_told] == 1)
        sizes = (blocks.first.size, blocks.second.size, blocks.third.size)
        segments = []
        for k in range(3):
            if sizes[k] == 0:
                continue
            a = int(index_of_told[blocks.starts[k]]) - first
            b = int(index_of_told[blocks.starts[k] + sizes[k] - 1]) - first
            if b < 0:
                continue
            a = max(a, 0)
            ra, ca = divmod(a, per_row)
            rb, cb = divmod(b, per_row)
            for r in range(ra, rb + 1):
                c0 = ca if r == ra else 0
                c1 = cb if r == rb else per_row - 1
                y = top + r * pitch + size + 1
                segments.append((k, r, 4 + c0 * size, 4 + (c1 + 1) * size - 1, y))
        return segments

    def _boxes_image(self, first: int, size: float, per_row: int, rows_used: int) -> QImage:
        """The boxes at screen resolution, gaps included: one blit for thousands of trials
        (a fillRect or line per box or gap would cost milliseconds per frame)."""
        base = self.palette().base().color()
        key = (len(self._outcomes), first, size, per_row, rows_used, base.rgba())
        if self._image is not None and key == self._image_key and self._image_codes is self._codes:
            return self._image
        cells = np.zeros(rows_used * per_row, dtype=np.uint8)
        shown = self._codes[first:]
        cells[: shown.size] = shown
        palette = _PALETTE.copy()
        px = int(size)
        grid = cells.reshape(rows_used, per_row)
        pixels = np.repeat(np.repeat(grid, px, axis=0), px, axis=1)
        if px >= 6:  # a one-pixel gap, in the background colour, after each box
            gap = np.uint8(_PALETTE.shape[0])
            palette = np.vstack([palette, [[base.red(), base.green(), base.blue(), 255]]])
            pixels[px - 1 :: px, :] = gap
            pixels[:, px - 1 :: px] = gap
        rgba = np.ascontiguousarray(palette.astype(np.uint8)[pixels])
        h, w = rgba.shape[:2]
        self._pixels = rgba
        self._image = QImage(rgba.data, w, h, w * 4, QImage.Format.Format_RGBA8888)
        self._image_key, self._image_codes = key, self._codes
        return self._image

    def paintEvent(self, event) -> None:  # Qt override
        p = QPainter(self)
        try:
            self._paint(p)
        except Exception:  # an exception escaping paintEvent crashes PySide6
            pass
        finally:
            p.end()

    def _paint(self, p: QPainter) -> None:
        p.fillRect(self.rect(), self.palette().base())
        top = 2.0
        if self.title:
            p.setPen(self.palette().text().color())
            hits = int(np.count_nonzero(self._codes == 1))
            decided = hits + int(np.count_nonzero(self._codes == 2))
            p.drawText(4, 12, f"{self.title}: {hits} of {decided} successes")
            top = 16.0
        if not self._outcomes:
            return
        size, per_row, max_rows, pitch = self._layout()
        first = max(0, len(self._outcomes) - per_row * max_rows)  # oldest rows scroll off
        shown = self._outcomes[first:]
        rows_used = math.ceil(len(shown) / per_row)
        image = self._boxes_image(first, size, per_row, rows_used)
        px = int(size)
        for r in range(rows_used):  # one blit per row: rows may have a gap between them
            p.drawImage(QPointF(4, top + r * pitch), image, QRectF(0, r * px, image.width(), px))
        for i in self._marks:
            j = i - first
            if j < 0 or j >= len(shown) or size < 6:
                continue
            r, c = divmod(j, per_row)
            rect = QRectF(4 + c * size, top + r * pitch, size - 1, size - 1)
            p.setPen(Qt.PenStyle.NoPen)
            p.setBrush(QColor(255, 255, 255, 200))
            p.drawEllipse(rect.center(), size * 0.15, size * 0.15)
        if self._highlight is not None and 0 <= self._highlight - first < len(shown):
            r, c = divmod(self._highlight - first, per_row)
            rect = QRectF(4 + c * size, top + r * pitch, size - 1, size - 1)
            p.setPen(QPen(QColor(255, 255, 255), 2))
            p.setBrush(Qt.BrushStyle.NoBrush)
            p.drawRect(rect.adjusted(-1, -1, 1, 1))
        segments = self.block_segments()
        if not segments:
            return
        metrics = p.fontMetrics()
        if rows_used == 1:
            # One row: a bracket under each block, its name centred beneath.
            for k, _r, x0, x1, y in segments:
                y += 2
                p.setPen(QPen(_BLOCK_COLOURS[k], 2))
                p.drawLine(int(x0), int(y), int(x1), int(y))
                p.drawLine(int(x0), int(y - 3), int(x0), int(y))
                p.drawLine(int(x1), int(y - 3), int(x1), int(y))
                name = _block_label(metrics, k, int(x1 - x0))
                if name:
                    p.drawText(QRectF(x0, y + 1, x1 - x0, 12), Qt.AlignmentFlag.AlignCenter, name)
            return
        # Wrapped: each block underlined in every row it covers, and named once in a key
        # below (a name under the last row would sit under other trials' boxes).
        for k, _r, x0, x1, y in segments:
            p.setPen(QPen(_BLOCK_COLOURS[k], 2))
            p.drawLine(int(x0), int(y + 1), int(x1), int(y + 1))
        x = 4.0
        y_key = top + rows_used * pitch + 2
        for k in sorted({seg[0] for seg in segments}):
            name = _BLOCK_NAMES[k]
            width = metrics.horizontalAdvance(name)
            if x + 16 + width > self.width():
                name = _SHORT_BLOCK_NAMES[k]
                width = metrics.horizontalAdvance(name)
            p.setPen(QPen(_BLOCK_COLOURS[k], 3))
            p.drawLine(int(x), int(y_key + 6), int(x + 12), int(y_key + 6))
            p.setPen(self.palette().text().color())
            p.drawText(QRectF(x + 15, y_key, width + 4, 13), Qt.AlignmentFlag.AlignLeft, name)
            x += 15 + width + 14


def _block_label(metrics: QFontMetrics, k: int, width: int) -> str:
    """Block ``k``'s name as it fits under a bracket ``width`` pixels wide: the long name, the
    short one, or nothing (never a name cut off at the strip's edge)."""
    for name in (_BLOCK_NAMES[k], _SHORT_BLOCK_NAMES[k]):
        if metrics.horizontalAdvance(name) + 4 <= width:
            return name
    return ""


def _codes(outcomes: Sequence[bool | None]) -> np.ndarray:
    """Palette index per outcome: 1 success, 2 failure, 3 aborted."""
    return np.fromiter(
        (3 if o is None else (1 if o else 2) for o in outcomes), dtype=np.uint8, count=len(outcomes)
    )
