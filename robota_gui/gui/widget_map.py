"""Where the window's controls are on screen, for a test that drives the real window.

With `ROBOTA_GUI_WIDGET_MAP=<file>` in the environment, the window writes a JSON list of the
visible controls of each of its visible windows (the main window, a modal dialog, a file
dialog) to that file, a few times a second when it changed. The real-window test
(tests/realwindow) clicks and types through the X server with xdotool, as a person does, and
reads this list to know where to click, as a person knows by looking. Off by default; it only
reads widgets, so what it drives is exactly what an operator sees.

Each entry: `kind` (button, check, field, combo, spin, tab, label, table), `text` (the
button's, tab's or label's words, a field's contents), `label` (a form row's label, a field's
placeholder), `name` (objectName), `window` (its window's title), `x`, `y`, `w`, `h` (global,
device-independent pixels), `enabled`, `checked`, `focus`.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, QPoint, QTimer
from PySide6.QtWidgets import (
    QAbstractButton,
    QAbstractSpinBox,
    QApplication,
    QCheckBox,
    QComboBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QPlainTextEdit,
    QRadioButton,
    QTabBar,
    QTableView,
    QWidget,
)

log = logging.getLogger(__name__)

#: The environment variable that names the file (unset: nothing is written).
WIDGET_MAP_ENV = "ROBOTA_GUI_WIDGET_MAP"
INTERVAL_MS = 300
_MAX_LABEL_CHARS = 300


def _form_labels(root: QWidget) -> dict[int, str]:
    """id(field) -> its QFormLayout row label, for every form under `root`."""
    labels: dict[int, str] = {}
    for layout in root.findChildren(QFormLayout):
        for row in range(layout.rowCount()):
            label = layout.itemAt(row, QFormLayout.ItemRole.LabelRole)
            field = layout.itemAt(row, QFormLayout.ItemRole.FieldRole)
            if label is None or field is None:
                continue
            label_widget, field_widget = label.widget(), field.widget()
            if isinstance(label_widget, QLabel) and field_widget is not None:
                labels[id(field_widget)] = label_widget.text().replace("&", "")
    return labels


def _entry(widget: QWidget, kind: str, text: str, window: str) -> dict[str, Any]:
    top_left = widget.mapToGlobal(QPoint(0, 0))
    return {
        "kind": kind,
        "text": text,
        "label": "",
        "name": widget.objectName(),
        "window": window,
        "x": top_left.x(),
        "y": top_left.y(),
        "w": widget.width(),
        "h": widget.height(),
        "enabled": widget.isEnabled(),
        "checked": None,
        "focus": widget.hasFocus(),
    }


def describe(root: QWidget) -> list[dict[str, Any]]:
    """The visible controls of the window `root`."""
    window = root.windowTitle()
    labels = _form_labels(root)
    out: list[dict[str, Any]] = []
    for widget in [root, *root.findChildren(QWidget)]:
        if not widget.isVisible() or widget.window() is not root:
            continue
        entry: dict[str, Any] | None = None
        if isinstance(widget, QAbstractButton):
            kind = "check" if isinstance(widget, (QCheckBox, QRadioButton)) else "button"
            entry = _entry(widget, kind, widget.text().replace("&", ""), window)
            if widget.isCheckable():
                entry["checked"] = widget.isChecked()
        elif isinstance(widget, QLineEdit):
            entry = _entry(widget, "field", widget.text(), window)
            entry["label"] = widget.placeholderText()
        elif isinstance(widget, QPlainTextEdit):
            entry = _entry(widget, "field", widget.toPlainText()[:_MAX_LABEL_CHARS], window)
        elif isinstance(widget, QComboBox):
            entry = _entry(widget, "combo", widget.currentText(), window)
        elif isinstance(widget, QAbstractSpinBox):
            entry = _entry(widget, "spin", widget.text(), window)
        elif isinstance(widget, QLabel) and widget.text():
            entry = _entry(widget, "label", widget.text()[:_MAX_LABEL_CHARS], window)
        elif isinstance(widget, QTableView):
            model = widget.model()
            entry = _entry(widget, "table", "", window)
            entry["rows"] = model.rowCount() if model is not None else 0
        elif isinstance(widget, QTabBar):
            for index in range(widget.count()):
                rect = widget.tabRect(index)
                top_left = widget.mapToGlobal(rect.topLeft())
                out.append(
                    {
                        "kind": "tab",
                        "text": widget.tabText(index).replace("&", ""),
                        "label": "",
                        "name": widget.objectName(),
                        "window": window,
                        "x": top_left.x(),
                        "y": top_left.y(),
                        "w": rect.width(),
                        "h": rect.height(),
                        "enabled": widget.isTabEnabled(index),
                        "checked": index == widget.currentIndex(),
                        "focus": False,
                    }
                )
        if entry is not None:
            if not entry["label"]:
                entry["label"] = labels.get(id(widget), "")
            out.append(entry)
    return out


class WidgetMap(QObject):
    """Writes `describe()` of every visible top-level window to `path` when it changed."""

    def __init__(self, path: Path, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.path = path
        self._last = ""
        self._timer = QTimer(self)
        self._timer.setInterval(INTERVAL_MS)
        self._timer.timeout.connect(self.write)
        self._timer.start()

    def write(self) -> None:
        windows = [w for w in QApplication.topLevelWidgets() if w.isVisible()]
        entries = [e for w in windows for e in describe(w)]
        text = json.dumps(entries, ensure_ascii=False)
        if text == self._last:
            return
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, self.path)  # a reader never sees half a file
        except OSError as exc:
            log.warning("widget map %s not written: %s", self.path, exc)
            return
        self._last = text


def install_from_environment(parent: QObject) -> WidgetMap | None:
    """A WidgetMap when `ROBOTA_GUI_WIDGET_MAP` names a file, else None."""
    value = os.environ.get(WIDGET_MAP_ENV, "")
    if not value:
        return None
    log.info("writing the window's widget map to %s (%s)", value, WIDGET_MAP_ENV)
    return WidgetMap(Path(value), parent)
