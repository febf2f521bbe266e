"""The window says what is true (issue 25): a close with a ball in flight records the cause the
quit box states, even when the box holds the GUI thread; a read-only window never opens the
robot nor practises; the strike is not invited once only a miss is possible; the panel shows
the speed launched at; a deliberate Disconnect is not "the link is lost"; the buttons that
need a trial wait for one; session ids have the store's one style; the STOP and the device bar
keep their widths; the window opens on today's screen, not at yesterday's small size."""

from __future__ import annotations

import re
import time

import pytest
from PySide6.QtCore import QRect, QSize, Qt, QTimer
from PySide6.QtWidgets import QApplication, QMessageBox
from test_human_session import request
from test_main_window import _services

from robota_gui.gui.human_session_tab import BALL_PASSED_WORDS, SIMULATOR_HINT
from robota_gui.gui.main_window import MainWindow, placed_geometry
from robota_gui.gui.modal_heartbeat import ModalHeartbeat
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import SessionStore

CLOSE_TITLE = "Quit Robota Workbench?"


@pytest.fixture
def services(tmp_path):
    services = _services(tmp_path)  # the built-in simulator, the keyboard only
    yield services
    services.close()


@pytest.fixture
def window(qtbot, services):
    w = MainWindow(services)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitUntil(lambda: w.watcher.snapshot().phase == "connected", timeout=10000)
    w.is_close_asked = False  # pytest-qt closes it before this fixture's end
    yield w
    w.shutdown()


@pytest.fixture
def steady_keyboard(window):
    """The keyboard kept fresh whatever this busy machine does to the GUI thread: the tests
    that use it are about the panel's words, not the input's freshness (a stall would end
    their trial as the window's). Yields the heartbeat, beating."""
    with window.modal_heartbeat.active():
        yield window.modal_heartbeat


def _launch_on_the_keyboard(qtbot, window, services) -> None:
    teleop = services.teleop
    assert teleop.active_input is services.keyboard
    qtbot.waitUntil(lambda: teleop.snapshot().state == "armed", timeout=5000)
    services.keyboard.press("Space")
    services.keyboard.release("Space")
    qtbot.waitUntil(lambda: teleop.snapshot().state == "launched", timeout=5000)


def test_a_close_box_that_holds_the_gui_thread_records_the_cause_it_states(
    qtbot, tmp_path, window, services
):
    """The quit box says the trial in flight "will be saved as aborted (window closed)". A
    loaded machine holds the GUI thread while the box is up (here: until the ball has passed);
    the keyboard must keep its heartbeat meanwhile, or the trial is aborted as an input fault
    ("no keyboard heartbeat … the ball passed during the gap") before the box is answered."""
    writer = window.human_tab.start_new_session(request())
    assert writer is not None
    _launch_on_the_keyboard(qtbot, window, services)
    teleop = services.teleop
    seen: list[str] = []
    window.is_close_asked = True
    deadline = time.monotonic() + 20.0

    def answer() -> None:
        boxes = [
            w
            for w in QApplication.topLevelWidgets()
            if isinstance(w, QMessageBox) and w.isVisible() and w.windowTitle() == CLOSE_TITLE
        ]
        if not boxes:
            if time.monotonic() < deadline:
                QTimer.singleShot(10, answer)
            return
        box = boxes[0]
        seen.append(box.informativeText())
        # The GUI thread is held (a busy machine) until the robot says the ball passed.
        held_until = time.monotonic() + 8.0
        while not teleop.snapshot().is_ball_passed and time.monotonic() < held_until:
            if teleop.snapshot().state != "launched":
                break
            time.sleep(0.002)
        seen.append(f"state after the hold: {teleop.snapshot().state}")
        next(b for b in box.buttons() if b.text() == "End session and quit").click()

    QTimer.singleShot(0, answer)
    assert window.close()
    assert "saved as aborted (window closed)" in seen[0]
    assert seen[1] == "state after the hold: launched", seen
    loaded = SessionStore(tmp_path / "sessions").load(writer.session_id)
    assert not loaded.is_open
    (trial,) = loaded.trials
    assert trial.outcome == "aborted"
    assert trial.extra["abort_cause"] == "window_closed", trial.reason
    assert "input lost" not in trial.reason


def test_the_modal_heartbeat_beats_only_while_held():
    class Counting:
        n = 0

        def heartbeat(self) -> None:
            self.n += 1

    keyboard = Counting()
    guard = ModalHeartbeat(keyboard)
    assert not guard.is_beating
    with guard.active():
        start = keyboard.n
        deadline = time.monotonic() + 5.0
        while keyboard.n < start + 3 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert keyboard.n >= start + 3  # beats from its thread, the caller asleep
        assert guard.is_beating
    assert not guard.is_beating
    guard.renew(False)
    assert not guard.is_beating
    guard.close()


def test_a_read_only_window_never_opens_the_robot_nor_practises(qtbot, tmp_path):
    first_services = _services(tmp_path)
    first = MainWindow(first_services, connect_on_start=False)
    first.is_close_asked = False
    qtbot.addWidget(first)
    second_services = _services(tmp_path / "other-home")
    second_services.store = first_services.store  # the same sessions folder
    second = MainWindow(second_services)  # connect_on_start, as the app opens it
    second.is_close_asked = False
    qtbot.addWidget(second)
    assert second.read_only_reason
    assert second.watcher.snapshot().phase == "disconnected"
    assert second_services.connection.robot is None
    second.refresh()
    bar, tab = second.device_bar, second.human_tab
    assert not bar.connect_button.isEnabled() and not bar.port_combo.isEnabled()
    bar.connect_robot()
    assert second.watcher.snapshot().phase == "disconnected"
    assert not tab.practice_button.isEnabled()
    tab.start_practice()
    assert not second_services.teleop.snapshot().is_session_active
    assert "only views" in tab.last_problem
    second.shutdown()
    second_services.close()
    first.shutdown()
    first_services.close()


def test_the_trial_buttons_wait_for_a_trial_and_ids_have_one_style(qtbot, window, services):
    tab = window.human_tab
    writer = tab.start_new_session(request(subject_id="S31"))
    assert writer is not None
    # The store's style, as every command names sessions: "20261225T153000Z-human-S31".
    assert re.fullmatch(r"\d{8}T\d{6}Z-human-S31", writer.session_id), writer.session_id
    qtbot.waitUntil(lambda: services.teleop.snapshot().state == "armed", timeout=5000)
    window.refresh()
    assert not tab.discard_button.isEnabled() and not tab.rerecord_button.isEnabled()
    again = tab._unique_session_id("S31")
    assert again != writer.session_id or not services.store.exists(again)


def test_a_deliberate_disconnect_is_not_a_lost_link(qtbot, window, services):
    tab = window.human_tab
    assert tab.start_practice() is None
    qtbot.waitUntil(lambda: services.teleop.snapshot().state == "armed", timeout=5000)
    window.watcher.disconnect().result(timeout=10)
    qtbot.waitUntil(lambda: not services.teleop.snapshot().is_robot_connected, timeout=5000)
    qtbot.waitUntil(lambda: "link is lost" in services.teleop.snapshot().message, timeout=5000)
    window.refresh()
    assert "link is lost" not in tab.message_label.text()
    assert "disconnected" in tab.message_label.text()


def test_in_flight_the_panel_shows_the_speed_launched_at(qtbot, window, services, steady_keyboard):
    assert steady_keyboard.is_beating
    tab = window.human_tab
    tab.start_practice()
    _launch_on_the_keyboard(qtbot, window, services)
    window.refresh()
    launched = services.teleop.snapshot().speed
    for _ in range(3):
        services.keyboard.press("W")  # the next launch's speed, set during the flight
        services.keyboard.release("W")
    qtbot.waitUntil(lambda: services.teleop.snapshot().speed > launched + 0.1, timeout=3000)
    window.refresh()
    text = tab.speed_label.text()
    assert "launched at v = <b style='color:" in text
    assert f">{launched:.2f}</b>" in text.split("·")[0], text
    assert "next v" in text


def test_once_the_ball_passed_no_strike_is_invited_and_the_banner_fits(
    qtbot, window, services, steady_keyboard
):
    assert steady_keyboard.is_beating
    tab = window.human_tab
    tab.start_practice()
    qtbot.waitUntil(lambda: "simulated robot hits" in tab.hint_label.text(), timeout=5000)
    assert tab.hint_label.text() == SIMULATOR_HINT and tab.hint_label.isVisible()
    # The drawing shows the pose too: where the simulated robot hits.
    assert tab.robot_view.target == (round(HITTING_THETA1_DEG, 1), round(HITTING_THETA2_DEG, 1))
    _launch_on_the_keyboard(qtbot, window, services)

    def passed_or_ended() -> bool:
        window.refresh()
        return tab.state_label.text() == BALL_PASSED_WORDS or bool(
            services.teleop.snapshot().trials
        )

    qtbot.waitUntil(passed_or_ended, timeout=8000)
    assert tab.state_label.text() == BALL_PASSED_WORDS, services.teleop.snapshot().trials
    said = (tab.state_label.text() + tab.message_label.text() + tab.aim_label.text()).lower()
    assert "strike!" not in said and "to strike" not in said and "late miss" in said
    # The banner's text fits its label (a centred wider text is cut at both ends).
    label = tab.state_label
    label.setFixedWidth(220)  # a narrow panel
    window.refresh()
    font = label.font()
    px = int(re.search(r"font-size: (\d+)px", label.styleSheet()).group(1))
    font.setPixelSize(px)
    font.setBold(True)
    from PySide6.QtGui import QFontMetrics

    assert QFontMetrics(font).horizontalAdvance(label.text()) <= label.contentsRect().width()


def test_the_stop_and_the_device_bar_keep_their_widths_when_stop_latches(qtbot, window, services):
    window.resize(1004, 728)
    qtbot.waitUntil(lambda: window.width() == 1004)  # it fits: its minimum is narrower
    window.refresh()
    window.centralWidget().layout().activate()
    QApplication.processEvents()
    bar_width, stop_width = window.device_bar.width(), window.stop_control.button.width()
    window.stop_control.press("test")
    qtbot.waitUntil(lambda: services.teleop.snapshot().is_stop_latched, timeout=3000)
    window.refresh()
    window.centralWidget().layout().activate()
    QApplication.processEvents()
    assert window.stop_control.button.text() == "STOPPED"
    assert window.stop_control.button.width() == stop_width
    assert window.device_bar.width() == bar_width
    button = window.stop_control.button
    assert button.fontMetrics().horizontalAdvance("STOPPED") < button.contentsRect().width()
    window.stop_control.reset(confirm=False)


def test_at_1024_by_768_the_device_bar_texts_are_whole(qtbot, window, services):
    window.resize(1004, 728)  # 1024 x 768 less the frame and a taskbar
    qtbot.waitUntil(lambda: window.width() == 1004)
    window.refresh()
    window.centralWidget().layout().activate()
    QApplication.processEvents()
    bar = window.device_bar
    # A long input status (a busy machine) is elided; the pickers' choices stay whole.
    bar.input_words.setText("Keyboard: no keyboard heartbeat for 111 ms (window busy?)")
    window.centralWidget().layout().activate()
    QApplication.processEvents()
    assert not bar.robot_words.is_elided(), bar.robot_words.text()
    assert bar.robot_words.text() == "Connected: SIM-0001"
    assert "built-in simulator" in bar.robot_words.toolTip()
    for combo in (bar.port_combo, bar.input_combo):
        shown = combo.currentText()
        room = combo.width() - 30  # the arrow and the frame (the style's is 24)
        assert combo.fontMetrics().horizontalAdvance(shown) <= room, (
            shown,
            combo.width(),
            window.width(),
            bar.width(),
            bar.input_words.width(),
        )


def test_a_window_fitted_to_a_small_screen_grows_back_on_a_larger_one():
    small = QRect(0, 0, 1024, 768)
    large = QRect(0, 0, 1920, 1080)
    first = placed_geometry(None, None, small)
    assert first.size() == QSize(1004, 728)  # fitted to the small screen
    again = placed_geometry(first, small.size(), large)
    assert again.size() == QSize(1320, 860), again  # not reopened at 1004 x 728
    assert large.contains(again)
    # A size the operator chose on the large screen is kept there ...
    chosen = QRect(100, 80, 1100, 700)
    assert placed_geometry(chosen, large.size(), large) == chosen
    # ... and clamped, whole, on a smaller one, never off it.
    moved = placed_geometry(QRect(1500, 900, 1100, 700), large.size(), small)
    assert small.contains(moved) and moved.width() <= 1024


def test_the_notes_are_whole_beside_the_narrow_table(qtbot, window, services, steady_keyboard):
    assert steady_keyboard.is_beating
    tab = window.human_tab
    tab.start_practice()
    _launch_on_the_keyboard(qtbot, window, services)
    window.stop_control.press("the volunteer stepped back")
    qtbot.waitUntil(lambda: len(services.teleop.snapshot().trials) == 1, timeout=5000)
    window.refresh()
    trial = services.teleop.snapshot().trials[0]
    assert trial.reason and trial.reason in tab.note_label.text()
    tip = tab.table.model().data(tab.table.model().index(0, 0), Qt.ItemDataRole.ToolTipRole)
    assert tip == trial.reason
    window.stop_control.reset(confirm=False)


def test_the_window_reopens_at_full_size_on_a_larger_screen(qtbot, tmp_path, monkeypatch):
    ini = tmp_path / "settings.ini"
    small, large = QRect(0, 0, 1024, 768), QRect(0, 0, 1920, 1080)
    monkeypatch.setattr(MainWindow, "_screen_room", lambda self: small)
    services = _services(tmp_path, settings_path=ini)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    assert window.size() == QSize(1004, 728)  # fitted to the small screen
    window.shutdown()
    services.close()

    monkeypatch.setattr(MainWindow, "_screen_room", lambda self: large)
    services = _services(tmp_path, settings_path=ini)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    assert window.size() == QSize(1320, 860), window.size()
    assert large.contains(window.geometry())
    window.shutdown()
    services.close()
