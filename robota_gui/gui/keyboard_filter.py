"""`KeyboardFilter`: the thin Qt adapter that feeds QKeyEvents to a `KeyboardInput`.

Installed on a widget or on the QApplication; it skips keys typed into text fields, releases
every key when the window loses focus, and beats the keyboard's heartbeat from the GUI thread.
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
    """Feeds `keyboard` from Qt key events; `install(target)` on a widget or the QApplication.

    With `is_consuming_bound_keys` (default) a bound key is taken away from the widgets, so
    Space does not also click a focused button and a window shortcut cannot steal Esc; keys
    typed into text fields are left alone either way.
    """

    def __init__(
        self,
        keyboard: KeyboardInput,
        parent: QObject | None = None,
        *,
        heartbeat_ms: int = 20,
        is_consuming_bound_keys: bool = True,
    ) -> None:
        super().__init__(parent)
        self.keyboard = keyboard
        self.is_consuming_bound_keys = is_consuming_bound_keys
        self._targets: list[QObject] = []
        self._is_watching_app_state = False
        #: While paused (the key bindings editor is open) keys go to the widgets, not the robot.
        self.is_paused = False
        # The heartbeat proves the GUI thread is alive, so a held key's release is not stuck.
        self._timer = QTimer(self)
        self._timer.setInterval(heartbeat_ms)
        self._timer.timeout.connect(self._on_heartbeat)

    def install(self, target: QObject) -> None:
        target.installEventFilter(self)
        self._targets.append(target)
        app = QApplication.instance()
        if app is not None and not self._is_watching_app_state:
            app.applicationStateChanged.connect(self._on_application_state)
            self._is_watching_app_state = True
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
        if kind in (QEvent.Type.KeyPress, QEvent.Type.KeyRelease, QEvent.Type.ShortcutOverride):
            assert isinstance(event, QKeyEvent)
            if self.is_paused or self._is_typing():
                return False
            name = key_name(event.key())
            is_bound = bool(name) and self.keyboard.bindings.action_for(name) is not None
            if not is_bound:
                return False
            if kind == QEvent.Type.ShortcutOverride:
                # Accepting it tells Qt this key is a plain key press here, not a shortcut.
                if self.is_consuming_bound_keys:
                    event.accept()
                    return True
                return False
            if not event.isAutoRepeat():
                if kind == QEvent.Type.KeyPress:
                    self.keyboard.press(name)
                else:
                    self.keyboard.release(name)
            return self.is_consuming_bound_keys
        if kind in (QEvent.Type.WindowDeactivate, QEvent.Type.ApplicationDeactivate) or (
            # Installed on one widget, a key released after its focus left goes elsewhere.
            kind == QEvent.Type.FocusOut and watched in self._targets
        ):
            self.keyboard.release_all()
        return False

    def set_paused(self, is_paused: bool) -> None:
        """Stop (or resume) feeding keys to the keyboard input; the heartbeat goes on, held
        keys are released."""
        self.is_paused = is_paused
        self.keyboard.release_all()

    @staticmethod
    def _is_typing() -> bool:
        return isinstance(QApplication.focusWidget(), _TEXT_WIDGETS)

    def _on_heartbeat(self) -> None:
        self.keyboard.heartbeat()

    def _on_application_state(self, state: Qt.ApplicationState) -> None:
        if state != Qt.ApplicationState.ApplicationActive:
            self.keyboard.release_all()
