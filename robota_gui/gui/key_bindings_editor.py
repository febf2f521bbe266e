"""`KeyBindingsEditor`: the keyboard's counterpart of the joystick mapping editor. Each action
lists its keys; "Change…" binds the next key pressed; saved bindings apply at once and are
remembered (`bindings_to_text` / `bindings_from_text` in the settings file)."""

from __future__ import annotations

import json
import logging
from dataclasses import fields, replace

from PySide6.QtCore import Qt
from PySide6.QtGui import QKeyEvent
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QGridLayout,
    QLabel,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from robota_gui.gui.keyboard_filter import key_name
from robota_gui.inputs.keyboard_input import KeyBindings, KeyboardInput

log = logging.getLogger(__name__)

#: The actions an operator may rebind, with their words on screen.
ACTION_WORDS = {
    "arm_left": "Aim left",
    "arm_right": "Aim right",
    "arm_up": "Aim up",
    "arm_down": "Aim down",
    "speed_up": "Launch speed up",
    "speed_down": "Launch speed down",
    "launch": "Launch (press again to strike)",
    "label_hit": "Label hit",
    "label_miss": "Label miss",
}
#: The settings key the bindings are remembered under.
SETTINGS_KEY = "keyboard/bindings"
#: Keys Qt keeps for itself or the window: never offered as a binding.
_REFUSED_KEYS = {"Tab", "Escape", "Shift", "Control", "Alt", ""}


def bindings_to_text(bindings: KeyBindings) -> str:
    """The rebindable actions' keys as JSON (the rest of `KeyBindings` keeps its defaults)."""
    return json.dumps({a: list(getattr(bindings, a)) for a in ACTION_WORDS}, sort_keys=True)


def bindings_from_text(text: str, base: KeyBindings | None = None) -> KeyBindings:
    """`base` (the defaults) with the actions remembered in `text`; a damaged text is logged
    and ignored, so the keyboard always works."""
    base = base or KeyBindings()
    if not text:
        return base
    try:
        data = json.loads(text)
        known = {f.name for f in fields(KeyBindings)}
        changes = {
            a: tuple(str(k) for k in keys)
            for a, keys in data.items()
            if a in ACTION_WORDS and a in known and isinstance(keys, list) and keys
        }
    except (ValueError, AttributeError, TypeError) as exc:
        log.warning("remembered key bindings ignored (%s): %r", exc, text[:200])
        return base
    return replace(base, **changes)


class KeyBindingsEditor(QDialog):
    """Rebind the keyboard: `start_binding(action)` then a key press (or `bind_key`) sets it;
    `save()` applies the bindings to `keyboard` and returns them."""

    def __init__(self, keyboard: KeyboardInput, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Keyboard keys")
        self.keyboard = keyboard
        self.bindings = keyboard.bindings
        self.waiting_for: str | None = None
        self.key_labels: dict[str, QLabel] = {}
        self.change_buttons: dict[str, QPushButton] = {}
        grid = QGridLayout()
        for row, (action, words) in enumerate(ACTION_WORDS.items()):
            grid.addWidget(QLabel(words), row, 0)
            label = QLabel()
            label.setMinimumWidth(140)
            self.key_labels[action] = label
            grid.addWidget(label, row, 1)
            button = QPushButton("Change…")
            button.setFocusPolicy(Qt.FocusPolicy.NoFocus)  # keys go to the dialog, not it
            button.clicked.connect(lambda _=False, a=action: self.start_binding(a))
            self.change_buttons[action] = button
            grid.addWidget(button, row, 2)
        self.hint = QLabel("Esc is always the STOP and cannot be rebound.")
        self.hint.setWordWrap(True)
        self.hint.setStyleSheet("color: #546e7a;")
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Save
            | QDialogButtonBox.StandardButton.Cancel
            | QDialogButtonBox.StandardButton.RestoreDefaults
        )
        self.buttons.accepted.connect(self._on_save)
        self.buttons.rejected.connect(self.reject)
        defaults = self.buttons.button(QDialogButtonBox.StandardButton.RestoreDefaults)
        defaults.clicked.connect(self.restore_defaults)
        for button in self.buttons.buttons():
            button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        layout = QVBoxLayout(self)
        layout.addLayout(grid)
        layout.addWidget(self.hint)
        layout.addWidget(self.buttons)
        self._show()

    def _show(self) -> None:
        for action, label in self.key_labels.items():
            keys = getattr(self.bindings, action)
            waiting = action == self.waiting_for
            label.setText("press a key…" if waiting else " or ".join(keys) or "–")
            label.setStyleSheet("color: #1565c0; font-weight: bold;" if waiting else "")

    def start_binding(self, action: str) -> None:
        self.waiting_for = action
        self.hint.setText(f"Press the key for “{ACTION_WORDS[action]}” (Esc cancels).")
        self._show()

    def bind_key(self, name: str) -> str:
        """Bind `name` to the action waiting for a key; returns '' or the problem in words. A
        key bound elsewhere is moved here (one key, one action)."""
        action = self.waiting_for
        if action is None:
            return "Press Change… first."
        if name in _REFUSED_KEYS:
            return f"{name or 'That key'} cannot be bound."
        if name.casefold() == "escape".casefold():
            return "Esc is the STOP."
        changes = {
            other: tuple(
                k for k in getattr(self.bindings, other) if k.casefold() != name.casefold()
            )
            for other in ACTION_WORDS
            if other != action
        }
        self.bindings = replace(self.bindings, **changes, **{action: (name,)})
        emptied = [ACTION_WORDS[a] for a in ACTION_WORDS if not getattr(self.bindings, a)]
        self.waiting_for = None
        self.hint.setText(
            f"{name} now does “{ACTION_WORDS[action]}”."
            + (f" Unbound now: {', '.join(emptied)}." if emptied else "")
        )
        self._show()
        return ""

    def keyPressEvent(self, event: QKeyEvent) -> None:  # Qt override
        if self.waiting_for is None:
            super().keyPressEvent(event)
            return
        name = key_name(event.key())
        if name == "Escape":
            self.waiting_for = None
            self.hint.setText("Not changed.")
            self._show()
            return
        problem = self.bind_key(name)
        if problem:
            self.hint.setText(problem)

    def restore_defaults(self) -> None:
        self.bindings = KeyBindings()
        self.waiting_for = None
        self._show()

    def save(self) -> KeyBindings:
        """Apply the bindings to the keyboard (the teleop loop reads them on the next key)."""
        self.keyboard.bindings = self.bindings
        return self.bindings

    def _on_save(self) -> None:
        self.save()
        self.accept()
