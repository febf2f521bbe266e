"""Closing the main window: the confirmation names what is running; a confirmed close mid-trial
saves the trial in flight with the true reason and closes the session cleanly; a cancelled
close keeps everything running."""

from __future__ import annotations

import time

import pytest
import session_play
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication, QMessageBox
from session_play import PadPlayer
from test_human_session import request

from robota_gui.gui.main_window import MainWindow
from robota_gui.storage import SessionStore

app_services = session_play.app_services
CLOSE_TITLE = "Quit Robota Workbench?"


@pytest.fixture
def window(qtbot, app_services):
    """The window of session_play, which asks before closing as the app's does."""
    w = MainWindow(app_services)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitUntil(lambda: w.watcher.snapshot().phase == "connected", timeout=5000)
    return w


def _answer_close_box(qtbot, button_text: str, seen: list[str]) -> None:
    """Press `button_text` in the close confirmation once it is up, keeping its text. If it
    never shows (or lacks the button), every box is rejected so the test fails, not hangs."""
    deadline = time.monotonic() + 20.0

    def answer() -> None:
        boxes = [
            w
            for w in QApplication.topLevelWidgets()
            if isinstance(w, QMessageBox) and w.isVisible() and w.windowTitle() == CLOSE_TITLE
        ]
        for box in boxes:
            for button in box.buttons():
                if button.text() == button_text:
                    seen.append(box.text() + "\n" + box.informativeText())
                    button.click()
                    return
        if time.monotonic() < deadline:
            QTimer.singleShot(10, answer)
            return
        for w in QApplication.topLevelWidgets():
            if isinstance(w, QMessageBox) and w.isVisible():
                w.reject()

    QTimer.singleShot(0, answer)


def _launch(qtbot, app_services) -> None:
    """A ball in flight, launched from the virtual pad: its input stays fresh whatever the
    GUI thread does (the keyboard's depends on the window's heartbeat, which a loaded machine
    can delay)."""
    player = PadPlayer(qtbot, app_services)
    player.plug()
    player.launch(0.5)
    qtbot.waitUntil(lambda: app_services.teleop.snapshot().state == "launched", timeout=5000)


def test_closing_mid_trial_asks_and_closes_the_session_cleanly(
    qtbot, tmp_path, window, app_services
):
    services = app_services
    writer = window.human_tab.start_new_session(request(strike_trigger="deflection"))
    assert writer is not None
    _launch(qtbot, app_services)
    seen: list[str] = []
    _answer_close_box(qtbot, "End session and quit", seen)
    assert window.close()
    services.close()
    assert seen and writer.session_id in seen[0] and "trial is in progress" in seen[0]
    store = SessionStore(tmp_path / "sessions")
    (summary,) = store.list()
    assert not summary.is_open  # closed cleanly, not left for recovery
    (trial,) = store.load(summary.session_id).trials
    assert trial.outcome == "aborted"
    assert "window was closed" in trial.reason


def test_a_cancelled_close_keeps_the_session_running(qtbot, tmp_path, window, app_services):
    services = app_services
    writer = window.human_tab.start_new_session(request(strike_trigger="button"))
    assert writer is not None
    qtbot.waitUntil(lambda: services.teleop.snapshot().state == "armed", timeout=3000)
    seen: list[str] = []
    _answer_close_box(qtbot, "Cancel", seen)
    assert not window.close()
    assert seen and "20 trial(s) of the quota are still to play" in seen[0]
    assert window.isVisible() and services.teleop.snapshot().is_session_active
    assert window.human_tab.writer is writer
    window.shutdown()
    services.close()


def test_keeping_the_session_for_later_leaves_it_to_resume(qtbot, tmp_path, window, app_services):
    services = app_services
    writer = window.human_tab.start_new_session(request(strike_trigger="button"))
    assert writer is not None
    qtbot.waitUntil(lambda: services.teleop.snapshot().state == "armed", timeout=3000)
    _answer_close_box(qtbot, "Quit, resume later", [])
    assert window.close()
    services.close()
    (summary,) = SessionStore(tmp_path / "sessions").list()
    assert summary.is_open and not summary.is_active


def test_closing_with_nothing_running_asks_nothing(qtbot, tmp_path, window, app_services):
    services = app_services
    assert window.running_work() == []
    assert window.close()  # a box would block here: nothing answers it
    services.close()
