"""The device bar: ports listed with the simulator first and VID:PID, connecting and errors in
words, the joystick picker and the mapping editor's live view and press-to-bind (real SDL
virtual pad)."""

from __future__ import annotations

import session_play
from session_play import PadPlayer

from robota_gui.gui.device_bar import port_label
from robota_gui.gui.mapping_editor import MappingEditor
from robota_gui.robot.ports import PortInfo

# Shared fixtures (pytest finds fixtures by module attribute).
app_services = session_play.app_services
window = session_play.window


def test_port_labels_name_the_simulator_and_usb_ids():
    sim = PortInfo("sim", "Built-in", is_simulator=True)
    usb = PortInfo("/dev/ttyUSB0", "FT232R USB UART", vid_pid="0403:6001")
    assert "simulator" in port_label(sim).lower()
    assert port_label(usb) == "/dev/ttyUSB0 – FT232R USB UART [0403:6001]"


def test_simulator_first_then_a_bad_port_in_words_then_back(qtbot, window):
    bar = window.device_bar
    assert bar.port_combo.itemData(0) == "sim"
    assert window.watcher.snapshot().identity.serial_number.startswith("SIM")
    qtbot.waitUntil(
        lambda: "RTT" in bar.rtt_label.text() and "ms" in bar.rtt_label.text(), timeout=2000
    )
    qtbot.waitUntil(lambda: bar.hz_label.text() != "TEL 0 Hz", timeout=2000)
    bar.connect_button.click()  # disconnect
    qtbot.waitUntil(lambda: window.watcher.snapshot().phase == "disconnected", timeout=3000)
    qtbot.waitUntil(lambda: bar.connect_button.text() == "Connect", timeout=1000)
    bar.port_combo.setEditText("/dev/robota-does-not-exist")
    bar.connect_button.click()
    qtbot.waitUntil(lambda: window.watcher.snapshot().phase == "failed", timeout=3000)
    qtbot.waitUntil(lambda: bar.robot_error.isVisible(), timeout=1000)
    assert "There is no port /dev/robota-does-not-exist" in bar.robot_error.text()
    assert "Traceback" not in bar.robot_error.text()
    assert window.settings.last_port == "sim"  # a port that never connected is not remembered
    bar.port_combo.setCurrentIndex(0)
    bar.connect_button.click()
    qtbot.waitUntil(lambda: window.watcher.snapshot().phase == "connected", timeout=5000)
    assert window.settings.last_port == "sim"


def test_pad_picker_and_mapping_editor(qtbot, window, app_services):
    player = PadPlayer(qtbot, app_services)
    pad = player.plug()
    bar = window.device_bar
    qtbot.waitUntil(lambda: bar.input_combo.currentText().startswith("Joystick:"), timeout=2000)
    qtbot.waitUntil(lambda: "ready" in bar.input_words.text(), timeout=1000)
    # The operator picks the keyboard: it stays chosen although a pad is plugged in.
    combo = bar.input_combo
    index = next(i for i in range(combo.count()) if "Keyboard" in combo.itemText(i))
    bar.input_combo.activated.emit(index)
    qtbot.waitUntil(lambda: app_services.teleop.active_input is app_services.keyboard, timeout=1000)
    window.refresh()
    assert app_services.teleop.active_input is app_services.keyboard

    editor = MappingEditor(app_services.joystick, window)
    qtbot.addWidget(editor)
    editor.show()
    pad.set_axis(3, 0.8)
    qtbot.waitUntil(
        lambda: len(editor.axis_bars) > 3 and editor.axis_bars[3].value() == 80, timeout=2000
    )
    editor.start_binding("arm_x_axis")
    pad.set_axis(4, -0.9)
    qtbot.waitUntil(lambda: editor.binding is None, timeout=2000)
    assert editor.profile.arm_x_axis == 4
    editor.start_binding("launch_button")
    pad.set_button(7, True)
    qtbot.waitUntil(lambda: editor.binding is None, timeout=2000)
    pad.set_button(7, False)
    assert editor.profile.launch_button == 7
    assert editor.save()
    assert app_services.joystick.profile.arm_x_axis == 4
    assert app_services.profiles.load(editor.profile.guid).launch_button == 7
    assert editor.bind_buttons["arm_y_axis"].isEnabled()
    # Unplugged mid-binding: the wait ends with words, and nothing is left to bind with.
    editor.start_binding("arm_y_axis")
    player.unplug()
    qtbot.waitUntil(lambda: editor.binding is None, timeout=3000)
    assert "unplugged" in editor.status.text()
    assert not editor.bind_box.isEnabled() and not editor.calibrate_button.isEnabled()
    assert not editor.bind_buttons["arm_y_axis"].isEnabled()
    editor.close()
