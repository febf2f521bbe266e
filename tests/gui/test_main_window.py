"""The main window: tabs (placeholders for modules not there), settings remembered between runs,
the resume offer declined, a keyboard-only trial, and `robota-gui` with no arguments opening
connected to the built-in simulator."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel

from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.gui.main_window import OTHER_TABS, MainWindow, build_tab
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import SessionMeta, SessionStore
from robota_gui.teleop import angles_to_stick


def _services(tmp_path, **kwargs):
    config = Config(sessions=SessionsConfig(root=str(tmp_path / "sessions")))
    return build_services(config, profile_dir=tmp_path / "profiles", use_joystick=False, **kwargs)


def test_main_window_opens_with_tabs(qtbot, tmp_path):
    services = _services(tmp_path)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    window.show()
    titles = [window.tabs.tabText(i) for i in range(window.tabs.count())]
    assert titles == ["Human session", "Robot learns", "Data", "Experiments"]
    assert window.stop_control.button.text() == "STOP"
    window.shutdown()
    services.close()


def test_a_missing_tab_module_is_a_placeholder(qtbot, tmp_path):
    services = _services(tmp_path)
    widget = build_tab(services, "Nowhere", "robota_gui.gui.no_such_tab", "NoSuchTab")
    assert isinstance(widget, QLabel) and "not available" in widget.text()
    for title, module, cls in OTHER_TABS:
        assert module.startswith("robota_gui.gui.") and cls.endswith("Tab") and title
    services.close()


def test_settings_are_remembered(qtbot, tmp_path):
    ini = tmp_path / "settings.ini"
    services = _services(tmp_path, settings_path=ini)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    window.show()
    splitter = window.human_tab.splitter
    total = sum(splitter.sizes())
    splitter.setSizes([total // 4, total - total // 4])
    saved_split = splitter.saveState()
    window.tabs.setCurrentIndex(2)
    window.device_bar.port_combo.setEditText("socket://127.0.0.1:9")
    window.device_bar.connect_robot()  # refused (nothing listens): not remembered
    window.settings.operator = "xy"
    window.set_sessions_folder(str(tmp_path / "elsewhere"))
    window.shutdown()
    saved_geometry = window.saveGeometry()
    services.close()

    services2 = _services(tmp_path, settings_path=ini)
    window2 = MainWindow(services2, connect_on_start=False)
    qtbot.addWidget(window2)
    # The offscreen screen clamps window sizes, so the layout is checked as the saved bytes.
    assert window2.settings.geometry() == saved_geometry
    assert window2.settings.get("window/human_splitter") == saved_split
    assert window2.tabs.currentIndex() == 2
    assert window2.settings.last_port == ""  # only a port that connected is (test_device_bar)
    assert window2.settings.operator == "xy"
    assert window2.settings.sessions_folder == str(tmp_path / "elsewhere")
    window2.shutdown()
    services2.close()


def test_the_learn_and_experiments_fields_are_remembered(qtbot, tmp_path):
    ini = tmp_path / "settings.ini"
    services = _services(tmp_path, settings_path=ini)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    learn, experiments = window.tabs.widget(1), window.tabs.widget(3)
    learn.dims.setCurrentIndex(learn.dims.findData("delay,speed"))
    learn.seed.setValue(42)
    learn.adapt.setChecked(True)
    learn.wear_model.setCurrentIndex(learn.wear_model.count() - 1)
    wear = learn.wear_model.currentData()
    experiments.name_combo.setCurrentText("adaptation")
    experiments.runs_spin.setValue(7)
    experiments.out_edit.setText(str(tmp_path / "my-results"))
    window.shutdown()
    services.close()
    # A hand-edited value that no longer fits its field is skipped, the rest still recalled.
    text = ini.read_text().replace('\\"seed\\": 42', '\\"seed\\": \\"many\\"')
    ini.write_text(text)

    services2 = _services(tmp_path, settings_path=ini)
    window2 = MainWindow(services2, connect_on_start=False)
    qtbot.addWidget(window2)
    learn2, experiments2 = window2.tabs.widget(1), window2.tabs.widget(3)
    assert learn2.dims.currentData() == "delay,speed"
    assert learn2.adapt.isChecked() and learn2.wear_model.currentData() == wear
    assert learn2.seed.value() == 0  # "many" is no seed: the default stays
    assert experiments2.name_combo.currentText() == "adaptation"
    assert experiments2.runs_spin.value() == 7
    assert experiments2.out_edit.text() == str(tmp_path / "my-results")
    # The plot before a run follows the recalled space.
    assert "launch speed" in learn2.view.plot.getAxis("left").labelText
    window2.shutdown()
    services2.close()


def test_resume_offer_can_be_declined(qtbot, tmp_path):
    store = SessionStore(tmp_path / "sessions")
    writer = store.create(SessionMeta(session_id="old-S01-human", kind="human", subject_id="S01"))
    writer.release()  # left open, as after a crash
    services = _services(tmp_path)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    window.show()
    qtbot.waitUntil(lambda: window.resume_box is not None, timeout=2000)
    assert "old-S01-human" in window.resume_box.text()
    next(b for b in window.resume_box.buttons() if b.text() == "Not now").click()
    assert window.human_tab.writer is None
    assert store.load("old-S01-human").is_open
    window.shutdown()
    services.close()


def test_a_keyboard_only_trial(qtbot, tmp_path):
    """A new user with no pad: arrows aim, W/S speed, Space launches, Space again strikes."""
    config = Config(sessions=SessionsConfig(root=str(tmp_path / "sessions")))
    services = build_services(config, profile_dir=tmp_path / "profiles", use_joystick=False)
    window = MainWindow(services)
    qtbot.addWidget(window)
    window.show()
    window.activateWindow()
    qtbot.waitUntil(lambda: window.watcher.snapshot().phase == "connected", timeout=5000)
    teleop = services.teleop
    assert teleop.active_input is services.keyboard
    window.human_tab.start_practice()
    qtbot.waitUntil(lambda: teleop.snapshot().state == "armed", timeout=2000)
    assert teleop.snapshot().strike_trigger == "button"
    # The panel says once, naming the key, how to strike.
    tab = window.human_tab
    qtbot.waitUntil(lambda: "Space again" in tab.aim_label.text(), timeout=2000)
    said = tab.message_label.text() + tab.aim_label.text()
    assert said.count("to strike") == 1
    target = angles_to_stick(
        HITTING_THETA1_DEG, HITTING_THETA2_DEG, services.connection.robot.identity.limits
    )
    target_widget = window.human_tab
    for _ in range(9):
        qtbot.keyClick(target_widget, Qt.Key.Key_W)  # speed 0.5 -> 0.95
    qtbot.keyPress(target_widget, Qt.Key.Key_Up)
    qtbot.waitUntil(lambda: services.keyboard.latest().arm_y >= 1.0, timeout=3000)
    qtbot.keyRelease(target_widget, Qt.Key.Key_Up)
    qtbot.keyPress(target_widget, Qt.Key.Key_Right)
    qtbot.waitUntil(lambda: services.keyboard.latest().arm_x >= target[0] - 0.02, timeout=3000)
    qtbot.keyRelease(target_widget, Qt.Key.Key_Right)
    assert abs(services.keyboard.latest().speed - 0.95) < 0.005  # steps, plus a held instant
    qtbot.keyClick(target_widget, Qt.Key.Key_Space)
    qtbot.waitUntil(lambda: teleop.snapshot().state == "launched", timeout=2000)
    qtbot.keyClick(target_widget, Qt.Key.Key_Space)
    qtbot.waitUntil(lambda: len(teleop.snapshot().trials) == 1, timeout=5000)
    trial = teleop.snapshot().trials[0]
    assert trial.outcome in ("hit", "miss")
    assert abs(trial.speed - 0.95) < 0.005
    assert trial.theta2_deg == HITTING_THETA2_DEG
    assert trial.extra["practice"] is True and trial.trial_uid == ""
    sessions = tmp_path / "sessions"
    # Practice is never saved: no session folder (the window's claim file is not a session).
    assert not sessions.exists() or not any(p.is_dir() for p in sessions.iterdir())
    window.shutdown()
    services.close()


def test_no_arguments_opens_connected_to_the_simulator(tmp_path):
    """`robota-gui` itself (run_gui through the CLI) in a child process, with a home folder of
    its own so the operator's settings are never touched."""
    code = textwrap.dedent(
        """
        import sys
        from PySide6.QtWidgets import QApplication
        import time

        def fake_exec(self=None):
            app = QApplication.instance()
            deadline = time.monotonic() + 15
            while time.monotonic() < deadline:
                app.processEvents()
                windows = [w for w in app.topLevelWidgets() if hasattr(w, "watcher")]
                if windows and windows[0].watcher.snapshot().phase == "connected":
                    snap = windows[0].watcher.snapshot()
                    print("CONNECTED", snap.port, snap.identity.serial_number, flush=True)
                    windows[0].close()
                    return 0
                time.sleep(0.01)
            print("TIMEOUT", flush=True)
            return 1

        QApplication.exec = fake_exec
        from robota_gui.cli import main
        sys.exit(main([]))
        """
    )
    env = dict(
        os.environ,
        HOME=str(tmp_path),
        XDG_CONFIG_HOME=str(tmp_path / "config"),
        QT_QPA_PLATFORM="offscreen",
        SDL_VIDEODRIVER="dummy",
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "CONNECTED sim SIM-" in result.stdout, result.stdout + result.stderr
    assert result.returncode == 0
    assert (tmp_path / "config" / "robota-gui" / "robota-workbench.ini").exists()


def test_the_window_fits_a_1024_by_768_screen(qtbot, tmp_path):
    # 1024 x 768 less a taskbar and the window frame: the STOP button and the status bar must
    # be on the screen of a small lab laptop, whatever the status lines say.
    services = _services(tmp_path)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    window.show()
    long_words = "Keyboard: no keyboard heartbeat for 111 ms (window busy?) " * 3
    window.device_bar.input_words.setText(long_words)
    window.device_bar.robot_words.setText("Connected to " + "SIM-0001 " * 20)
    window.layout().activate()
    hint = window.minimumSizeHint()
    assert hint.width() <= 1004 and hint.height() <= 728, hint
    window.resize(hint)
    qtbot.waitUntil(lambda: window.width() <= 1004)
    words = window.device_bar.input_words
    assert words.is_elided() and words.toolTip().startswith("Keyboard: no keyboard heartbeat")
    stop = window.stop_control.button
    assert stop.mapTo(window, stop.rect().bottomRight()).x() <= window.width()
    window.shutdown()
    services.close()


def test_the_first_window_is_no_larger_than_the_screen(qtbot, tmp_path):
    services = _services(tmp_path)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    room = window.screen().availableGeometry()
    # The offscreen screen is 800 pixels wide, less than the window's minimum: then it opens at
    # its minimum, never at the 1320 x 860 a large screen gets.
    assert window.width() <= max(room.width(), window.minimumSizeHint().width())
    assert window.height() <= max(room.height(), window.minimumSizeHint().height())
    window.shutdown()
    services.close()
