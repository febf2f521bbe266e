"""The app killed (SIGKILL) in the middle of a human session and started again: the unclosed
session is offered for resume, every trial committed before the kill is there, and play
continues with the next index. Also discard and re-record."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import session_play
from session_play import PadPlayer
from test_human_session import request

from robota_gui.gui.main_window import MainWindow
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import SessionStore

CHILD = Path(__file__).with_name("play_session_child.py")

# Shared fixtures (pytest finds fixtures by module attribute).
app_services = session_play.app_services
window = session_play.window


def test_killed_mid_session_then_resumed(qtbot, tmp_path, app_services):
    sessions = tmp_path / "sessions"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", SDL_VIDEODRIVER="dummy")
    child = subprocess.Popen(
        [sys.executable, str(CHILD), str(sessions), str(tmp_path / "child-profiles")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = child.stdout.readline().split()
        assert line[:1] == ["READY"], child.stderr.read()
        session_id = line[1]
        store = SessionStore(sessions)
        deadline = time.monotonic() + 30
        while len(store.load(session_id).trials) < 3:
            assert time.monotonic() < deadline, "the child played no trials"
            assert child.poll() is None, child.stderr.read()
            time.sleep(0.02)
        before = store.load(session_id).trials
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    after_kill = store.load(session_id)
    assert after_kill.is_open and not after_kill.is_active
    committed = [t.trial_uid for t in after_kill.trials]
    assert committed[: len(before)] == [t.trial_uid for t in before]

    w = MainWindow(app_services)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitUntil(lambda: w.resume_box is not None, timeout=3000)
    box = w.resume_box
    assert box.property("session_id") == session_id
    assert f"{len(committed)} saved trial" in box.text()
    next(b for b in box.buttons() if b.text() == "Resume").click()
    qtbot.waitUntil(lambda: w.human_tab.writer is not None, timeout=2000)
    tab = w.human_tab
    assert tab.writer.session_id == session_id
    assert tab.writer.next_trial_index == len(committed) + 1
    qtbot.waitUntil(
        lambda: len(app_services.teleop.snapshot().trials) == len(committed), timeout=2000
    )
    assert [t.trial_uid for t in app_services.teleop.snapshot().trials] == committed
    qtbot.waitUntil(lambda: w.watcher.snapshot().phase == "connected", timeout=5000)
    player = PadPlayer(qtbot, app_services)
    player.plug()
    row = player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    assert row.trial_index == len(committed) + 1
    w.shutdown(keep_session_open=True)  # the close confirmation's "Quit, resume later"
    reloaded = store.load(session_id)
    assert [t.trial_uid for t in reloaded.trials][: len(committed)] == committed
    assert reloaded.is_open  # left open to resume, not closed


def test_discard_and_rerecord_append_never_rewrite(qtbot, window, app_services):
    player = PadPlayer(qtbot, app_services)
    player.plug()
    tab = window.human_tab
    writer = tab.start_new_session(request(quota=2))
    log = writer.path / "trials.jsonl"
    player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    size_before = log.stat().st_size
    head = log.read_bytes()
    assert tab.discard_trial(1, "") != ""  # a reason is required
    assert "reason" in tab.last_problem
    assert tab.discard_trial(1, "volunteer sneezed") == ""
    assert log.read_bytes()[:size_before] == head  # appended only

    def shown_discarded() -> bool:
        return tab.table.rowCount() > 0 and "discarded" in tab.table.cell_text(0, 7)

    qtbot.waitUntil(shown_discarded, timeout=1000)
    assert app_services.teleop.snapshot().n_valid == 0  # the discarded trial is re-played
    player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    player.play(0.97, 200, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
    qtbot.waitUntil(lambda: tab.writer is None, timeout=5000)
    loaded = SessionStore(app_services.config.sessions.root_path).load(writer.session_id)
    assert len(loaded.trials) == 3
    assert loaded.trials[0].discarded and loaded.trials[0].discard_reason == "volunteer sneezed"
    assert not loaded.is_open
