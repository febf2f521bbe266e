"""`KeyboardFilter`: the thin Qt adapter that feeds QKeyEvents to a `KeyboardInput`.

Installed on a widget or on the QApplication; it never consumes events, skips keys typed into
text fields, releases every key when the window loses focus, and beats the keyboard's heartbeat.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, Qt, QTimer
from PySide6.QtGui import QKeyEvent, QKeySequence
from PySide6.QtWidgets import (
    QAbstractSpinBox,
    QApplication,
    QComboBox,
    QLineEdit,
    QPlainTextEdit,
    QTextEdit,
)

from robota_gui.inputs.keyboard_input import KeyboardInput

_KEY_NAMES = {
    Qt.Key.Key_Left: "Left",
    Qt.Key.Key_Right: "Right",
    Qt.Key.Key_Up: "Up",
    Qt.Key.Key_Down: "Down",
    Qt.Key.Key_Space: "Space",
    Qt.Key.Key_Escape: "Escape",
    Qt.Key.Key_PageUp: "PageUp",
    Qt.Key.Key_PageDown: "PageDown",
    Qt.Key.Key_Return: "Return",
    Qt.Key.Key_Enter: "Enter",
    Qt.Key.Key_Shift: "Shift",
    Qt.Key.Key_Control: "Control",
    Qt.Key.Key_Alt: "Alt",
    Qt.Key.Key_Tab: "Tab",
}
_TEXT_WIDGETS = (QLineEdit, QTextEdit, QPlainTextEdit, QAbstractSpinBox, QComboBox)


def key_name(key: int) -> str:
    """Qt key code -> the plain name `KeyboardInput` understands ("Left", "Space", "W")."""
    try:
        enum = Qt.Key(key)
    except ValueError:
        return ""
    if enum in _KEY_NAMES:
        return _KEY_NAMES[enum]
    if (
        Qt.Key.Key_A.value <= key <= Qt.Key.Key_Z.value
        or Qt.Key.Key_0.value <= key <= Qt.Key.Key_9.value
    ):
        return chr(key)
    return QKeySequence(key).toString()


class KeyboardFilter(QObject):
    """Feeds `keyboard` from Qt key events; call `install(target)` once."""

    def __init__(
        self, keyboard: KeyboardInput, parent: QObject | None = None, heartbeat_ms: int = 20
    ) -> None:
        super().__init__(parent)
        self.keyboard = keyboard
        self._targets: list[QObject] = []
        # The heartbeat proves the GUI thread is alive, so a held key's release is not stuck.
        self._timer = QTimer(self)
        self._timer.setInterval(heartbeat_ms)
        self._timer.timeout.connect(self._on_heartbeat)

    def install(self, target: QObject) -> None:
        target.installEventFilter(self)
        self._targets.append(target)
        app = QApplication.instance()
        if app is not None and target is not app:
            app.applicationStateChanged.connect(self._on_application_state)
        self.keyboard.heartbeat()
        self._timer.start()

    def uninstall(self) -> None:
        for target in self._targets:
            target.removeEventFilter(self)
        self._targets.clear()
        self._timer.stop()
        self.keyboard.release_all()

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        kind = event.type()
        if kind in (QEvent.Type.KeyPress, QEvent.Type.KeyRelease):
            assert isinstance(event, QKeyEvent)
            if event.isAutoRepeat() or self._is_typing():
                return False
            name = key_name(event.key())
            if name:
                if kind == QEvent.Type.KeyPress:
                    self.keyboard.press(name)
                else:
                    self.keyboard.release(name)
        elif kind in (QEvent.Type.WindowDeactivate, QEvent.Type.ApplicationDeactivate) or (
            # On a single widget, releases after a focus change would go elsewhere; on the
            # application, focus moving between its widgets loses nothing.
            kind == QEvent.Type.FocusOut and watched is not QApplication.instance()
        ):
            self.keyboard.release_all()
        return False  # never swallow: other widgets still see the keys

    @staticmethod
    def _is_typing() -> bool:
        return isinstance(QApplication.focusWidget(), _TEXT_WIDGETS)

    def _on_heartbeat(self) -> None:
        self.keyboard.heartbeat()

    def _on_application_state(self, state: Qt.ApplicationState) -> None:
        if state != Qt.ApplicationState.ApplicationActive:
            self.keyboard.release_all()
