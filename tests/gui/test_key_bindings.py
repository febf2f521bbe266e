"""The keyboard bindings editor: a key pressed in it rebinds the action (and drives nothing
while it is open), saved bindings steer the keyboard input and are remembered across runs; the
trial panel names the strike key of the device in hand."""

from __future__ import annotations

from PySide6.QtCore import Qt
from test_main_window import _services

from robota_gui.gui.key_bindings_editor import bindings_from_text, bindings_to_text
from robota_gui.gui.main_window import MainWindow
from robota_gui.inputs.keyboard_input import KeyBindings


def test_rebinding_launch_in_the_window_is_used_and_remembered(qtbot, tmp_path):
    ini = tmp_path / "settings.ini"
    services = _services(tmp_path, settings_path=ini)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    window.show()
    keyboard = services.keyboard
    editor = window.device_bar.open_key_editor()
    qtbot.waitExposed(editor)
    editor.change_buttons["launch"].click()
    qtbot.keyClick(editor, Qt.Key.Key_L)
    assert keyboard.drain_events() == []  # keys typed into the editor launch nothing
    assert editor.bindings.launch == ("L",)
    editor.change_buttons["speed_up"].click()
    qtbot.keyClick(editor, Qt.Key.Key_Escape)  # cancels this change only
    assert editor.bindings.speed_up == ("W", "PageUp")
    editor.buttons.button(editor.buttons.StandardButton.Save).click()
    assert keyboard.bindings.launch == ("L",)
    qtbot.keyClick(window.human_tab, Qt.Key.Key_L)
    assert [e.kind for e in keyboard.drain_events()] == ["launch"]
    qtbot.keyClick(window.human_tab, Qt.Key.Key_Space)
    assert keyboard.drain_events() == []  # Space is no longer the launch key
    how = window.human_tab.how_to_strike(services.teleop.snapshot())
    assert how == "press L again to strike (the arrows only aim)"
    window.shutdown()
    services.close()

    services2 = _services(tmp_path, settings_path=ini)
    window2 = MainWindow(services2, connect_on_start=False)
    qtbot.addWidget(window2)
    assert services2.keyboard.bindings.launch == ("L",)
    window2.shutdown()
    services2.close()


def test_a_key_moves_from_the_action_that_had_it():
    from robota_gui.gui.key_bindings_editor import KeyBindingsEditor
    from robota_gui.inputs import KeyboardInput

    editor = KeyBindingsEditor(KeyboardInput())
    editor.start_binding("label_hit")
    assert editor.bind_key("M") == ""
    assert editor.bindings.label_hit == ("M",) and editor.bindings.label_miss == ()
    assert "Unbound now: Label miss" in editor.hint.text()
    editor.start_binding("launch")
    assert "cannot be bound" in editor.bind_key("Tab")
    assert editor.bindings.launch == ("Space",)
    editor.deleteLater()


def test_remembered_bindings_round_trip_and_damage_is_ignored():
    custom = KeyBindings(launch=("Return",), arm_left=("A",))
    assert bindings_from_text(bindings_to_text(custom)) == custom
    assert bindings_from_text("{not json") == KeyBindings()
    assert bindings_from_text('{"launch": []}') == KeyBindings()  # an empty binding is refused
