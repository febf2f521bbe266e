"""Faults in the middle of a human trial, in the real window: the pad unplugged, the robot link
cut, the robot's emergency stop; and the STOP from the button, Esc and the pad. Each time the
arm is stopped, the trial is saved as aborted with a reason, the window keeps refreshing, and
play continues after the reconnect or reset."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import session_play
from PySide6.QtCore import Qt
from session_play import STOP, PadPlayer
from test_human_session import request

from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import SessionStore

# Shared fixtures (pytest finds fixtures by module attribute).
app_services = session_play.app_services
window = session_play.window


def _rows(services, session_id):
    return SessionStore(services.config.sessions.root_path).load(session_id).trials


def _assert_responsive(qtbot, window) -> None:
    start = window.n_refreshes
    qtbot.waitUntil(lambda: window.n_refreshes >= start + 3, timeout=1000)


def _slow_robot(sim, **params) -> dict:
    """Set simulator physics parameters; returns the old values (to set them back)."""

    def swap(fw) -> dict:
        old = {k: getattr(fw.physics.params, k) for k in params}
        fw.physics.params = replace(fw.physics.params, **params)
        return old

    return sim.call(swap)


def test_pad_unplugged_mid_swing(qtbot, window, app_services):
    services, sim = app_services, app_services.connection.simulator
    player = PadPlayer(qtbot, services)
    player.plug()
    writer = window.human_tab.start_new_session(request(quota=3))
    # A 1.6 s swing and a ball released 1.5 s after the launch: on a busy machine the test
    # thread still unplugs the pad while the arm swings, before the ball can decide the trial.
    fresh = _slow_robot(sim, strike_speed_deg_per_s=50.0, launch_latency_ms=1500.0)
    player.launch(0.97)
    player.aim(HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    qtbot.waitUntil(lambda: player.snap.state == "striking", timeout=2000)
    player.unplug()
    qtbot.waitUntil(lambda: len(player.snap.trials) == 1, timeout=3000)
    row = _rows(services, writer.session_id)[0]
    assert row.outcome == "aborted"
    assert "unplugged" in row.reason or "input lost" in row.reason
    qtbot.waitUntil(lambda: sim.call(lambda fw: fw.strike_arm) != "striking", timeout=1000)
    assert sim.call(lambda fw: fw.theta2_deg) < HITTING_THETA2_DEG - 2  # halted mid-swing
    _slow_robot(sim, **fresh)
    _assert_responsive(qtbot, window)
    qtbot.waitUntil(lambda: services.teleop.active_input is services.keyboard, timeout=2000)
    assert "Keyboard" in window.device_bar.input_combo.currentText()
    # A pad plugged in again takes over and the session plays on.
    player.plug()
    row2 = player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    assert row2.trial_index == 2 and row2.outcome in ("hit", "miss")


def test_link_cut_mid_trial_then_reconnect(qtbot, window, app_services):
    services, sim = app_services, app_services.connection.simulator
    player = PadPlayer(qtbot, services)
    player.plug()
    writer = window.human_tab.start_new_session(request(quota=3))
    player.launch(0.97)
    sim.disconnect()
    qtbot.waitUntil(lambda: len(player.snap.trials) == 1, timeout=3000)
    row = _rows(services, writer.session_id)[0]
    assert row.outcome == "aborted" and "link" in row.reason
    qtbot.waitUntil(
        lambda: window.device_bar.robot_words.text().startswith("Link lost"), timeout=2000
    )
    assert window.watcher.snapshot().light == "red"
    _assert_responsive(qtbot, window)
    sim.restore()
    qtbot.waitUntil(lambda: window.watcher.snapshot().phase == "connected", timeout=5000)
    row2 = player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    assert row2.trial_index == 2 and row2.outcome in ("hit", "miss")


def test_robot_estop_mid_trial_latches_until_reset(qtbot, window, app_services):
    services, sim = app_services, app_services.connection.simulator
    player = PadPlayer(qtbot, services)
    player.plug()
    writer = window.human_tab.start_new_session(request(quota=3))
    player.launch(0.97)
    # The trial clock runs for the volunteer while the ball flies.
    qtbot.waitUntil(lambda: window.human_tab.countdown_label.text().startswith("+"), timeout=500)
    sim.press_estop_button()
    qtbot.waitUntil(lambda: len(player.snap.trials) == 1, timeout=3000)
    row = _rows(services, writer.session_id)[0]
    assert row.outcome == "aborted" and "emergency stop" in row.reason
    qtbot.waitUntil(lambda: window.stop_control.is_latched, timeout=1000)
    assert window.stop_control.button.text() == "STOPPED"
    assert window.stop_control.reset_button.isEnabled()
    window.refresh()
    assert window.human_tab.state_label.text() == "STOPPED"
    _assert_responsive(qtbot, window)
    window.stop_control.reset(confirm=False)
    qtbot.waitUntil(lambda: not window.stop_control.is_latched, timeout=2000)
    assert not sim.call(lambda fw: fw.is_estopped)
    row2 = player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    assert row2.outcome in ("hit", "miss")


def test_stop_button_esc_and_pad_button_all_send_the_estop(qtbot, window, app_services):
    services, sim = app_services, app_services.connection.simulator
    player = PadPlayer(qtbot, services)
    player.plug()

    def stopped_then_reset() -> None:
        qtbot.waitUntil(lambda: sim.call(lambda fw: fw.is_estopped), timeout=2000)
        qtbot.waitUntil(lambda: window.stop_control.is_latched, timeout=1000)
        window.stop_control.reset(confirm=False)
        qtbot.waitUntil(lambda: not sim.call(lambda fw: fw.is_estopped), timeout=2000)
        qtbot.waitUntil(lambda: not services.teleop.snapshot().is_stop_latched, timeout=2000)

    qtbot.mouseClick(window.stop_control.button, Qt.MouseButton.LeftButton)
    stopped_then_reset()
    window.activateWindow()
    qtbot.keyClick(window.human_tab, Qt.Key.Key_Escape)
    stopped_then_reset()
    # Esc typed while a text field has focus still stops (the shortcut path).
    window.device_bar.port_combo.setEnabled(True)
    window.device_bar.port_combo.lineEdit().setFocus()
    qtbot.keyClick(window.device_bar.port_combo.lineEdit(), Qt.Key.Key_Escape)
    stopped_then_reset()
    player.tap(STOP)
    stopped_then_reset()
    # The STOP works while another controller holds the robot.
    services.arbiter.acquire("Robot learns")
    try:
        window.stop_control.press("test")
        qtbot.waitUntil(lambda: sim.call(lambda fw: fw.is_estopped), timeout=2000)
    finally:
        services.arbiter.release("Robot learns")


def test_a_trial_stopped_before_its_strike_shows_no_delta_t_or_angle(
    qtbot, window, app_services, tmp_path
):
    """STOP while the ball flies, before any strike: the row has no ΔT and no angle (not 0.00,
    not the aim), on disk and in the window's table; the aim on screen is kept in `extra`."""
    services = app_services
    player = PadPlayer(qtbot, services)
    player.plug()
    writer = window.human_tab.start_new_session(request(quota=3))
    player.launch(0.97)
    qtbot.waitUntil(lambda: player.snap.state == "launched", timeout=2000)
    aim = (player.snap.aim_theta1_deg, player.snap.aim_theta2_deg)
    qtbot.mouseClick(window.stop_control.button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: len(player.snap.trials) == 1, timeout=3000)
    (row,) = _rows(services, writer.session_id)
    assert (row.outcome, row.extra["abort_cause"]) == ("aborted", "stop_pressed")
    assert row.speed == 0.97
    assert all(math.isnan(v) for v in (row.delay_ms, row.theta1_deg, row.theta2_deg))
    assert (row.extra["aim_theta1_deg"], row.extra["aim_theta2_deg"]) == pytest.approx(aim)
    window.refresh()
    table = window.human_tab.table
    assert [table.cell_text(0, c) for c in range(1, 5)] == ["0.970", "–", "–", "–"]
    # Why it stopped is read in full: the panel's words are never cut off.
    words = window.human_tab.message_label
    assert "STOP" in words.text()
    assert words.height() >= words.heightForWidth(words.width()), words.text()
    window.human_tab.grab().save(str(tmp_path / "human_session_stopped.png"))
    window.stop_control.reset(confirm=False)
    qtbot.waitUntil(lambda: not window.stop_control.is_latched, timeout=2000)
