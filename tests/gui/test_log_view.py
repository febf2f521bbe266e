"""The log in the window: an error raised in another thread reaches the log file, the status
bar and the "Show log" view; the About box names the log file."""

from __future__ import annotations

import logging
import threading

from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.gui.main_window import MainWindow
from robota_gui.logging_setup import configure_logging


def test_an_error_in_another_thread_reaches_the_file_and_the_window(qtbot, tmp_path):
    log_file = tmp_path / "logs" / "robota-gui.log"
    assert configure_logging("info", log_file) == log_file
    assert log_file.exists()  # the file appears at start, before anything is logged
    config = Config(sessions=SessionsConfig(root=str(tmp_path / "sessions")))
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    window.show()
    try:

        def link_thread() -> None:
            raise RuntimeError("serial link lost: device unplugged")

        thread = threading.Thread(target=link_thread, name="robot-link")
        thread.start()
        thread.join(5)
        qtbot.waitUntil(
            lambda: "serial link lost" in window.statusBar().currentMessage(), timeout=5000
        )
        assert window.statusBar().currentMessage().startswith("Error: thread robot-link")
        for handler in logging.getLogger().handlers:
            handler.flush()
        text = log_file.read_text(encoding="utf-8")
        assert "ERROR   [robot-link] robota_gui.threads" in text
        assert "thread robot-link stopped on an error" in text
        assert "Traceback" in text and "device unplugged" in text

        view = window.show_log()
        assert "device unplugged" in view.text.toPlainText()
        logging.getLogger("robota_gui.robot.serial_robot").warning("telemetry gap of 80 ms")
        qtbot.waitUntil(lambda: "telemetry gap" in view.text.toPlainText(), timeout=5000)
        assert "serial link lost" in window.statusBar().currentMessage()  # a warning: no alarm
        view.grab().save(str(tmp_path / "log_view.png"))

        about = window.show_about()
        assert str(log_file) in window.about_text()
        about.grab().save(str(tmp_path / "about.png"))
        about.close()
    finally:
        window.shutdown()
        services.close()
        configure_logging("warning", tmp_path / "after.log")
    assert window.log_handler not in logging.getLogger().handlers
