"""The window's day in the log file (issue 25, item 1: after 20 minutes of sessions the log
was 0 bytes): the connect, a session's start, each trial, its end and the disconnect are
lines at INFO, with the control core in the window's process and in its own."""

from __future__ import annotations

import logging

import pytest
import session_play
from session_play import PadPlayer

from robota_gui.app import build_services
from robota_gui.logging_setup import configure_logging
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG


def _log_text(path) -> str:
    for handler in logging.getLogger().handlers:
        handler.flush()
    return path.read_text(encoding="utf-8") if path.exists() else ""


@pytest.mark.parametrize("separate_core", [False, True], ids=["inline-core", "core-process"])
def test_a_window_session_is_in_the_log(qtbot, tmp_path, separate_core):
    log_file = tmp_path / "log" / "robota-gui.log"
    # As `robota-gui` opens the window: warnings on stderr, the file at INFO.
    assert configure_logging("warning", log_file) == log_file
    services = build_services(
        session_play.make_config(tmp_path),
        profile_dir=tmp_path / "profiles",
        separate_core=separate_core,
    )
    window = None
    try:
        window = session_play.open_window(qtbot, services, timeout_ms=20000)
        player = PadPlayer(qtbot, services)
        player.plug()
        request = session_play.session_request(quota=3, notes="")
        writer = window.human_tab.start_new_session(request)
        assert writer is not None
        session_id = writer.session_id
        played = 0
        while services.teleop.snapshot().n_valid < 3 and played < 8:
            player.play(0.95, 220, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
            played += 1
        qtbot.waitUntil(lambda: window.human_tab.writer is None, timeout=10000)  # quota met
        qtbot.waitUntil(lambda: f"session {session_id} ended" in _log_text(log_file), timeout=10000)
        player.unplug()
    finally:
        if window is not None:
            window.shutdown()
        services.close()
    # The core process's lines come from another process: wait for them, never sleep.
    qtbot.waitUntil(lambda: "disconnected from sim" in _log_text(log_file), timeout=10000)
    text = _log_text(log_file)
    configure_logging("warning", tmp_path / "after.log")
    assert "INFO    " in text
    assert "robota_gui.robot.connection: connected to Robota SIM-" in text
    assert f"session {session_id} started: subject S07, operator ab, quota 3" in text
    saved = [line for line in text.splitlines() if f"session {session_id}: trial " in line]
    assert len(saved) == played, text
    assert all("saved, " in line for line in saved)
    assert f"session {session_id} ended (the quota is reached): closed" in text
    assert text.index("connected to") < text.index("started: subject") < text.index(saved[0])
