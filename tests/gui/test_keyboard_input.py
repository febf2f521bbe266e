"""KeyboardInput fed through KeyboardFilter by real Qt key events (pytest-qt)."""

from __future__ import annotations

import time

import pytest
from PySide6.QtCore import QEvent, Qt
from PySide6.QtGui import QKeyEvent
from PySide6.QtWidgets import QApplication, QLineEdit, QPushButton, QVBoxLayout, QWidget

from robota_gui.gui.keyboard_filter import KeyboardFilter, key_name
from robota_gui.inputs import KeyboardInput


@pytest.fixture
def rig(qtbot):
    window = QWidget()
    layout = QVBoxLayout(window)
    notes = QLineEdit()
    layout.addWidget(notes)
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)
    keyboard = KeyboardInput()
    keyboard.start()
    key_filter = KeyboardFilter(keyboard, parent=window)
    key_filter.install(window)
    window.setFocus()
    yield window, notes, keyboard, key_filter
    key_filter.uninstall()


def test_qt_key_names():
    assert key_name(Qt.Key.Key_Left) == "Left"
    assert key_name(Qt.Key.Key_Space) == "Space"
    assert key_name(Qt.Key.Key_W) == "W"
    assert key_name(Qt.Key.Key_PageDown) == "PageDown"


def test_arrow_keys_move_the_arm_and_hold(qtbot, rig):
    window, _notes, keyboard, _ = rig
    qtbot.keyPress(window, Qt.Key.Key_Right)
    assert keyboard.held_keys() == ("right",)
    qtbot.waitUntil(lambda: keyboard.latest().arm_x > 0.2, timeout=2000)
    qtbot.keyRelease(window, Qt.Key.Key_Right)
    assert keyboard.held_keys() == ()
    x = keyboard.latest().arm_x
    qtbot.keyClick(window, Qt.Key.Key_Down)
    sample = keyboard.latest()
    assert sample.arm_x == x and sample.arm_y == pytest.approx(-0.05, abs=2e-3)
    assert sample.is_motion_allowed


def test_space_escape_and_labels_become_events(qtbot, rig):
    window, _notes, keyboard, _ = rig
    qtbot.keyClick(window, Qt.Key.Key_W)
    qtbot.keyClick(window, Qt.Key.Key_PageUp)
    for key in (Qt.Key.Key_Space, Qt.Key.Key_H, Qt.Key.Key_M, Qt.Key.Key_Escape):
        qtbot.keyClick(window, key)
    events = keyboard.drain_events()
    assert [e.kind for e in events] == ["launch", "label_hit", "label_miss", "stop"]
    assert events[0].data["speed"] == pytest.approx(0.6, abs=2e-3)


def test_keys_typed_into_a_text_field_do_not_drive_the_robot(qtbot, rig):
    _window, notes, keyboard, key_filter = rig
    key_filter.install(notes)
    notes.setFocus()
    qtbot.waitUntil(lambda: QApplication.focusWidget() is notes, timeout=2000)
    qtbot.keyClicks(notes, "hm ")
    assert notes.text() == "hm "
    assert keyboard.drain_events() == []


def test_losing_the_window_releases_held_keys(qtbot, rig):
    window, _notes, keyboard, _ = rig
    qtbot.keyPress(window, Qt.Key.Key_Left)
    assert keyboard.held_keys() == ("left",)
    QApplication.sendEvent(window, QEvent(QEvent.Type.WindowDeactivate))
    assert keyboard.held_keys() == ()


def test_a_stalled_gui_thread_stops_motion(qtbot, rig):
    _window, _notes, keyboard, _ = rig
    qtbot.waitUntil(lambda: keyboard.latest().is_motion_allowed, timeout=2000)
    time.sleep(0.15)  # the stall under test: the GUI thread is busy, no heartbeat runs
    sample = keyboard.latest()
    assert not sample.is_motion_allowed and "heartbeat" in sample.reason
    qtbot.waitUntil(lambda: keyboard.latest().is_motion_allowed, timeout=2000)


def test_space_on_a_focused_button_launches_once_and_does_not_click(qtbot, qapp):
    window = QWidget()
    layout = QVBoxLayout(window)
    button = QPushButton("Launch")
    layout.addWidget(button)
    clicks: list[bool] = []
    button.clicked.connect(lambda: clicks.append(True))
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)
    keyboard = KeyboardInput()
    keyboard.start()
    key_filter = KeyboardFilter(keyboard, parent=window)
    key_filter.install(qapp)  # the whole application, as the main window does
    try:
        button.setFocus()
        qtbot.keyClick(button, Qt.Key.Key_Space)
        qtbot.keyClick(button, Qt.Key.Key_X)  # unbound keys still reach the widgets
        assert [e.kind for e in keyboard.drain_events()] == ["launch"]
        assert clicks == []
    finally:
        key_filter.uninstall()


def test_bound_keys_claim_the_shortcut_override_so_shortcuts_cannot_steal_them(qtbot, qapp):
    # Qt sends ShortcutOverride before a key press; an accepted one makes the key a plain
    # key press for the focused widget instead of triggering a window shortcut such as Esc.
    window = QWidget()
    qtbot.addWidget(window)
    keyboard = KeyboardInput()
    key_filter = KeyboardFilter(keyboard, parent=window)
    key_filter.install(qapp)
    try:
        for key, is_claimed in ((Qt.Key.Key_Escape, True), (Qt.Key.Key_X, False)):
            override = QKeyEvent(QEvent.Type.ShortcutOverride, key, Qt.KeyboardModifier.NoModifier)
            override.ignore()
            QApplication.sendEvent(window, override)
            assert override.isAccepted() is is_claimed
    finally:
        key_filter.uninstall()
