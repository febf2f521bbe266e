"""What a tab's settings fields held when the window closed, as a JSON object, and how to show
it again: the next start opens with the operator's last experiment, seed and folder, not the
defaults. A value that no longer fits its field (a removed choice, a hand-edited file) is
skipped and the field keeps its default."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping

from PySide6.QtWidgets import QAbstractButton, QComboBox, QLineEdit, QSpinBox, QWidget

log = logging.getLogger(__name__)

Value = str | int | bool | None


def field_values(fields: Mapping[str, QWidget]) -> dict[str, Value]:
    values: dict[str, Value] = {}
    for name, w in fields.items():
        if isinstance(w, QComboBox):
            data = w.currentData()
            values[name] = data if isinstance(data, str | int) else w.currentText()
        elif isinstance(w, QSpinBox):
            values[name] = w.value()
        elif isinstance(w, QAbstractButton):
            values[name] = w.isChecked()
        elif isinstance(w, QLineEdit):
            values[name] = w.text()
    return values


def set_field_values(fields: Mapping[str, QWidget], values: Mapping[str, object]) -> None:
    for name, value in values.items():
        w = fields.get(name)
        if isinstance(w, QComboBox) and isinstance(value, str | int):
            i = w.findData(value)
            i = i if i >= 0 else w.findText(str(value))
            if i >= 0:
                w.setCurrentIndex(i)
        elif isinstance(w, QSpinBox) and type(value) is int:
            if w.minimum() <= value <= w.maximum():
                w.setValue(value)
        elif isinstance(w, QAbstractButton) and isinstance(value, bool):
            w.setChecked(value)
        elif isinstance(w, QLineEdit) and isinstance(value, str):
            w.setText(value)


def to_text(values: Mapping[str, Value]) -> str:
    return json.dumps(dict(values), sort_keys=True)


def from_text(text: str) -> dict[str, object]:
    """The object a `to_text` wrote; {} for anything else (logged, never raised)."""
    if not text:
        return {}
    try:
        values = json.loads(text)
    except ValueError:
        log.warning("remembered tab settings are not JSON; the defaults are used")
        return {}
    return values if isinstance(values, dict) else {}
